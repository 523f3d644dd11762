import numpy as np
import pytest
import torch
import trimesh

from dexgys.objects import ObjectAsset, ObjectError, make_object


def test_sample_points_on_surface_with_parts():
    o = make_object("hammer", 1)
    p, n, ids = o.sample_points(2000, seed=3)
    assert p.shape == (2000, 3) and n.shape == (2000, 3) and ids.shape == (2000,)
    assert p.dtype == np.float32
    _, dist, tri = trimesh.proximity.closest_point(o.mesh, p[:300])
    assert dist.max() < 1e-6
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    assert set(np.unique(ids)) == set(range(len(o.part_names)))
    p2, _, ids2 = o.sample_points(2000, seed=3)
    assert np.array_equal(p, p2) and np.array_equal(ids, ids2)
    assert not np.array_equal(p, o.sample_points(2000, seed=4)[0])


def test_part_mesh_and_label_validation():
    o = make_object("knife", 0)
    sub = o.part_mesh("blade")
    assert len(sub.faces) == int((o.face_part_ids == o.part_names.index("blade")).sum())
    with pytest.raises(ObjectError, match="face_part_ids"):
        ObjectAsset("x", "knife", o.mesh, ["a"], np.zeros(3))
    with pytest.raises(ObjectError, match="index part_names"):
        ObjectAsset("x", "knife", o.mesh, ["a"], np.ones(len(o.mesh.faces)))


def test_release_drops_the_field_and_rebuilds_it_the_same():
    """Long jobs drop each object's SDF when done with it (the build holds every object of its plan)."""
    obj = make_object("mug", 0)
    pts = torch.tensor(obj.sample_points(64, seed=1)[0]) * 1.1
    before = obj.signed_distance(pts)[0]
    assert obj._sdf is not None
    obj.release()
    assert obj._sdf is None and obj._decomp is None
    assert torch.equal(obj.signed_distance(pts)[0], before)
