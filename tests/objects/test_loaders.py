import json

import numpy as np
import pytest
import trimesh

from dexgys.objects import ObjectError, load_object, make_object
from dexgys.objects.io import write_dataset
from dexgys.objects.loaders import load_mesh_file, load_oakink, oakink_ids, oakink_mesh_path


def test_oakink_fixture_roundtrip(tmp_path):
    assets = [make_object("mug", 3), make_object("scissors", 1)]
    write_dataset(assets, tmp_path)
    assert oakink_ids(tmp_path) == sorted(a.obj_id for a in assets)
    for a in assets:
        b = load_object(a.obj_id, root=tmp_path)
        assert b.obj_id == a.obj_id and b.name == a.name and b.category == a.category
        assert b.part_names == a.part_names
        assert np.array_equal(b.face_part_ids, a.face_part_ids)
        np.testing.assert_allclose(b.mesh.vertices, a.mesh.vertices, atol=1e-8)
        assert load_oakink(tmp_path, a.name).obj_id == a.obj_id  # by name too


def test_oakink_layout_rules(tmp_path):
    # DexGYSNet: virtual objects, several meshes -> the '*align*' one, bbox-centred, no scaling.
    (tmp_path / "metaV2").mkdir()
    (tmp_path / "metaV2" / "virtual_object_id.json").write_text(json.dumps({"s10101": {"name": "box_v"}}))
    folder = tmp_path / "OakInkVirtualObjectsV2" / "box_v" / "align_ds"
    folder.mkdir(parents=True)
    box = trimesh.creation.box((0.1, 0.05, 0.02))
    box.apply_translation((0.3, 0.0, 0.1))
    box.export(folder / "box_v_align.obj")
    trimesh.creation.box((1, 1, 1)).export(folder / "box_v_raw.ply")
    assert oakink_mesh_path(tmp_path, "s10101").name == "box_v_align.obj"
    o = load_object("s10101", root=tmp_path)
    np.testing.assert_allclose(o.mesh.bounds, [[-0.05, -0.025, -0.01], [0.05, 0.025, 0.01]], atol=1e-9)
    with pytest.raises(ObjectError, match="'nope' not in"):
        load_object("nope", root=tmp_path)
    with pytest.raises(ObjectError, match="not an OakInk shape folder"):
        load_oakink(folder, "s10101")


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb", ".off"])
def test_mesh_files_and_units(tmp_path, suffix):
    o = make_object("mug", 0)
    mm = trimesh.Trimesh(o.mesh.vertices * 1000.0, o.mesh.faces)
    path = tmp_path / f"mug{suffix}"
    mm.export(path)
    with pytest.raises(ObjectError, match="millimetres.*scale=0.001"):
        load_object(path, category="mug")
    b = load_object(path, category="mug", scale=0.001)
    assert abs(b.bbox_diagonal - o.bbox_diagonal) < 1e-6
    assert b.mesh.is_watertight and b.part_names == ["body"]


def test_part_side_file(tmp_path):
    o = make_object("knife", 2)
    path = tmp_path / "k.stl"
    o.mesh.export(path)
    side = tmp_path / "k_parts.json"
    side.write_text(json.dumps({"part_names": o.part_names, "face_part_ids": o.face_part_ids.tolist()}))
    b = load_object(path, category="knife")
    assert b.part_names == o.part_names and np.array_equal(b.face_part_ids, o.face_part_ids)
    side.write_text(json.dumps({"part_names": ["a"], "face_part_ids": [0, 0]}))
    with pytest.raises(ObjectError, match="face_part_ids.*2 entries"):
        load_object(path)
    side.write_text(json.dumps({"face_part_ids": [0]}))
    with pytest.raises(ObjectError, match="missing field 'part_names'"):
        load_object(path)


def test_bad_meshes(tmp_path):
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    empty = tmp_path / "empty.off"
    empty.write_text("OFF\n0 0 0\n")
    with pytest.raises(ObjectError, match="empty"):
        load_mesh_file(empty)
    v = box.vertices.copy()
    v[0, 0] = np.nan
    with pytest.raises(ObjectError, match="non-finite"):
        from dexgys.objects.loaders import validate_mesh

        validate_mesh(trimesh.Trimesh(v, box.faces, process=False), "nan.obj")
    # An open mesh whose hole can't be patched into a closed surface is refused.
    sheet = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0.02]], [[0, 1, 2], [1, 3, 2]])
    sheet.export(tmp_path / "sheet.obj")
    with pytest.raises(ObjectError, match="not closed"):
        load_mesh_file(tmp_path / "sheet.obj")
    # Documented repairs: degenerate faces dropped, a single missing triangle filled.
    faces = np.concatenate([box.faces[1:], [[0, 0, 1]]])
    m = trimesh.Trimesh(box.vertices, faces, process=False)
    m.export(tmp_path / "holey.obj")
    o = load_mesh_file(tmp_path / "holey.obj")
    assert o.mesh.is_watertight and abs(o.mesh.volume - 1e-3) < 1e-9
    with pytest.raises(ObjectError, match="unsupported mesh type"):
        (tmp_path / "x.txt").write_text("hi")
        load_mesh_file(tmp_path / "x.txt")
    with pytest.raises(ObjectError, match="neither"):
        load_object("not_a_thing_42x")


def test_closed_mesh_with_near_duplicate_vertices_loads_unchanged(tmp_path):
    """A watertight mesh whose distinct vertices lie closer than trimesh's merge tolerance stays closed."""
    from dexgys.objects import load_object, make_object
    from dexgys.objects.io import write_dataset

    objs = [make_object("bottle", 2), make_object("bottle", 0)]  # near-duplicate vertices; sliver faces
    write_dataset(objs, tmp_path)
    for obj in objs:
        back = load_object(obj.obj_id, root=tmp_path)
        assert back.mesh.is_watertight and len(back.mesh.faces) == len(obj.mesh.faces)
