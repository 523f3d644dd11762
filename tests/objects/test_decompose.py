import numpy as np
import torch

from dexgys.objects import make_object
from dexgys.objects.categories import BUILDERS
from dexgys.objects.generator import sample_params


def _inside_hull(m, p):
    return bool(np.all(m.face_normals @ p - (m.face_normals * m.triangles_center).sum(1) <= 0))


def test_mug_handle_keeps_its_hole(tmp_path):
    o = make_object("mug", 0)
    prm = sample_params("mug", 0)
    raw, _, _ = BUILDERS["mug"](prm).to_mesh()
    off = raw.bounds.mean(0)
    r, w = prm["radius"], prm["wall"]
    r_at = r + (r * prm["top_scale"] - r) * prm["handle_center"]
    inner = r_at - w + prm["handle_reach"] - prm["handle_thickness"]
    hole = np.array([(r_at + inner) / 2, 0.0, prm["height"] * prm["handle_center"]]) - off
    assert o.signed_distance(torch.tensor(hole, dtype=torch.float32)[None])[0][0] > 0.003
    hulls = o.convex_parts(cache_dir=tmp_path)
    assert len(hulls) >= 3
    assert all(h.is_convex or h.is_watertight for h in hulls)
    assert not any(_inside_hull(h.convex_hull, hole) for h in hulls)
    assert sum(h.volume for h in hulls) > 0.8 * o.mesh.volume
    # Second call (fresh asset) comes from the cache with identical pieces.
    again = make_object("mug", 0).convex_parts(cache_dir=tmp_path)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(hulls, again))


def test_written_and_reloaded_object_gets_the_same_pieces(tmp_path):
    from dexgys.objects import load_object
    from dexgys.objects.io import write_dataset
    from dexgys.objects.meshfile import as_written

    o = make_object("bottle", 3)
    write_dataset([o], tmp_path / "objs")
    back = load_object(o.obj_id, root=tmp_path / "objs")
    # Generated vertices are already the written values: the round trip changes nothing.
    assert np.array_equal(o.mesh.vertices, np.asarray(back.mesh.vertices))
    assert np.array_equal(as_written(o.mesh.vertices), o.mesh.vertices)
    a = o.convex_parts(cache_dir=tmp_path / "a")
    b = back.convex_parts(cache_dir=tmp_path / "b")  # separate caches: both computed, not shared
    assert len(a) == len(b) and all(np.array_equal(x.vertices, y.vertices) for x, y in zip(a, b))
