import os

import numpy as np
import pytest

from dexgys.objects import ObjectError, categories, make_object
from dexgys.objects.generator import category_table, object_id, parse_object_id

DEXGYS_NAMES = {
    "mug",
    "cup",
    "bottle",
    "lotion_pump",
    "trigger_sprayer",
    "knife",
    "hammer",
    "screwdriver",
    "fryingpan",
    "wineglass",
    "power_drill",
    "game_controller",
    "pincer",
    "flashlight",
    "teapot",
    "scissors",
    "headphones",
    "bowl",
}


def _check_instance(cat: str, seed: int) -> np.ndarray:
    o = make_object(cat, seed)
    assert o.mesh.is_watertight and o.mesh.is_volume, (cat, seed)
    owned = np.unique(o.face_part_ids)
    assert len(o.part_names) >= 2 and len(owned) == len(o.part_names), (cat, seed, o.part_names)
    lo, hi = category_table()[cat]["diagonal"]
    assert lo <= o.bbox_diagonal <= hi, (cat, seed, o.bbox_diagonal)
    np.testing.assert_allclose(o.mesh.bounds.sum(0), 0.0, atol=1e-9)
    return np.sort(o.mesh.extents)


def test_categories_cover_dexgys_names():
    assert len(categories()) >= 14
    assert DEXGYS_NAMES <= set(categories())
    for c in categories():
        spec = category_table()[c]
        assert set(spec["parts"]) and spec["diagonal"][0] < spec["diagonal"][1]
        for lo, hi in spec["params"].values():
            assert lo <= hi


@pytest.mark.parametrize("cat", categories())
def test_few_seeds_valid_and_distinct(cat):
    ext = [_check_instance(cat, s) for s in range(3)]
    for i in range(3):
        for j in range(i):
            assert not np.allclose(ext[i], ext[j], atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("cat", categories())
def test_seed_sweep(cat):
    n = int(os.environ.get("DEXGYS_OBJECT_SEEDS", "50"))
    shapes = [make_object(cat, s) for s in range(n)]
    sigs = set()
    for s, o in enumerate(shapes):
        _check_instance(cat, s)
        sigs.add((len(o.mesh.vertices), round(float(o.mesh.volume), 12), round(o.bbox_diagonal, 9)))
    assert len(sigs) == n


def test_deterministic_and_parts_match_wording():
    a, b = make_object("teapot", 7), make_object("teapot", 7)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert np.array_equal(a.face_part_ids, b.face_part_ids)
    assert set(a.part_names) == {"body", "lid", "knob", "spout", "handle"}
    assert make_object("lotion_pump", 0).part_labels["pump_head"] == "pump head"


def test_parts_are_where_expected():
    # The mug's handle sticks out sideways: its faces lie beyond the body's radius.
    o = make_object("mug", 2)
    h = o.part_names.index("handle")
    handle_x = o.mesh.triangles_center[o.face_part_ids == h][:, 0]
    body_x = o.mesh.triangles_center[o.face_part_ids != h][:, 0]
    assert handle_x.max() > body_x.max() + 0.01


def test_ids_roundtrip_and_errors():
    assert object_id("mug", 3) == "P000003"
    assert parse_object_id("P000003") == ("mug", 3)
    assert parse_object_id("bowl_0012") == ("bowl", 12)
    assert make_object("bowl", 12).obj_id == object_id("bowl", 12)
    with pytest.raises(ObjectError, match="unknown category 'spoon'"):
        make_object("spoon", 0)
    with pytest.raises(ObjectError, match="seed"):
        make_object("mug", -1)
