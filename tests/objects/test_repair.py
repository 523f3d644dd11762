"""Real meshes get in (issue 28): open pieces are closed and joined, the repair and the size are reported, the up
axis is turned, dense meshes are simplified, and the unit check's hint comes from the category's size range."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexgys.cli.main import main
from dexgys.objects import ObjectError, load_object
from dexgys.objects.loaders import load_mesh_file, validate_mesh


def open_cylinder(r: float = 0.03, h: float = 0.1) -> trimesh.Trimesh:
    """A can with no lid and no bottom: the side wall only."""
    c = trimesh.creation.cylinder(radius=r, height=h, sections=32)
    return trimesh.Trimesh(c.vertices, c.faces[np.abs(c.face_normals[:, 2]) < 0.5], process=False)


def open_tube_handle(big: float = 0.03, small: float = 0.006, n: int = 24, m: int = 12) -> trimesh.Trimesh:
    """Half a torus, open at both ends: a handle modelled as a bent tube."""
    us, vs = np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, m, endpoint=False)
    v = np.array(
        [
            [(big + small * np.cos(b)) * np.cos(a), (big + small * np.cos(b)) * np.sin(a), small * np.sin(b)]
            for a in us
            for b in vs
        ]
    )
    f = []
    for i in range(n - 1):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            f += [[a, b, b + m], [a, b + m, a + m]]
    return trimesh.Trimesh(v, np.array(f), process=False)


def mug_in_open_pieces() -> trimesh.Trimesh:
    """An STL-style mug: an open body and an open handle tube that pierces it, every face with its own vertices."""
    handle = open_tube_handle()
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.04, 0.0, 0.0])
    both = trimesh.util.concatenate([open_cylinder(0.04, 0.1), handle])
    tri = both.triangles.reshape(-1, 3)
    return trimesh.Trimesh(tri, np.arange(len(tri)).reshape(-1, 3), process=False)


def polygon_area(r: float, sides: int) -> float:
    """Area of the regular polygon of `sides` inscribed in a circle of radius r (the meshes' cross-sections)."""
    return 0.5 * sides * r * r * np.sin(2 * np.pi / sides)


@pytest.mark.parametrize(
    "name, make, suffix, volume, pieces",
    [
        ("can", open_cylinder, ".obj", polygon_area(0.03, 32) * 0.1, 1),
        ("handle", open_tube_handle, ".obj", polygon_area(0.006, 12) * np.pi * 0.03, 1),
        ("mug", mug_in_open_pieces, ".stl", None, 2),
    ],
)
def test_open_meshes_load_with_repair_auto(tmp_path, name, make, suffix, volume, pieces):
    path = tmp_path / f"{name}{suffix}"
    make().export(path)
    with pytest.raises(ObjectError, match="not closed.*--repair auto"):
        load_mesh_file(path, repair="none")
    asset = load_mesh_file(path, repair="auto")
    assert asset.mesh.is_watertight and asset.mesh.is_winding_consistent and asset.mesh.volume > 0
    assert len(asset.mesh.split()) == 1  # one solid, the pieces joined
    if volume is not None:  # the holes were capped, not the shape changed: the solid's own volume
        assert asset.mesh.volume == pytest.approx(volume, rel=0.01)
    else:  # the union is more than either piece and less than both apart
        assert 0.04**2 * np.pi * 0.1 < asset.mesh.volume < 0.04**2 * np.pi * 0.1 + 2e-5
    line = asset.repair_line()
    assert line.startswith("repair: filled") and "pymeshfix" in line and f"in {pieces} open piece" in line
    assert ("joined 2 pieces into one solid" in line) == (pieces == 2)


@pytest.mark.parametrize(
    "name, make, suffix, size, repair",
    [
        (
            "can",
            open_cylinder,
            ".obj",
            "6.0 x 6.0 x 10.0 cm (x y z, z up), diagonal 13.1 cm",
            "repair: filled 2 holes in 1 open piece",
        ),
        (
            "handle",
            open_tube_handle,
            ".obj",
            "7.2 x 3.6 x 1.2 cm (x y z, z up), diagonal 8.1 cm",
            "repair: filled 2 holes in 1 open piece",
        ),
        # 4 cm radius body (8 cm) plus the handle's reach (3.6 cm) across x, the body's 8 cm across y, 10 cm tall.
        (
            "mug",
            mug_in_open_pieces,
            ".stl",
            "11.6 x 8.0 x 10.0 cm (x y z, z up), diagonal 17.3 cm",
            "repair: filled 4 holes in 2 open pieces (96 new faces, pymeshfix); joined 2 pieces into one solid (manifold3d)",
        ),
    ],
)
def test_cli_prints_size_and_repair(tmp_path, capsys, name, make, suffix, size, repair):
    path = tmp_path / f"{name}{suffix}"
    make().export(path)
    png = tmp_path / f"{name}.png"
    assert main(["objects", "show", str(path), "--out", str(png), "--width", "64", "--height", "48"]) == 0
    out = capsys.readouterr().out
    assert f"{name} (unknown): {size}" in out and repair in out
    assert png.is_file()
    assert main(["objects", "show", str(path), "--repair", "none", "--out", str(tmp_path / "n.png")]) == 2
    assert "not closed" in capsys.readouterr().err and not (tmp_path / "n.png").exists()


def test_repair_hull(tmp_path):
    path = tmp_path / "mug.stl"
    mug_in_open_pieces().export(path)
    hull = load_mesh_file(path, repair="hull")
    assert hull.mesh.is_watertight and hull.repair_line().startswith("repair: replaced by its convex hull")
    assert hull.mesh.volume > load_mesh_file(path).mesh.volume  # the hull fills the space inside the handle


def test_sheet_is_refused_even_with_auto(tmp_path):
    sheet = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0.02]], [[0, 1, 2], [1, 3, 2]])
    sheet.export(tmp_path / "sheet.obj")
    with pytest.raises(ObjectError, match="sheet, not the skin of a solid.*--repair hull"):
        load_mesh_file(tmp_path / "sheet.obj")


def test_closed_mesh_needs_no_repair_and_none_refuses_an_inversion(tmp_path):
    box = trimesh.creation.box((0.08, 0.06, 0.1))
    box.export(tmp_path / "box.obj")
    assert load_mesh_file(tmp_path / "box.obj", repair="none").repair_line() == "repair: none needed"
    inside_out = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    inside_out.export(tmp_path / "inv.obj")
    assert "inverted inside-out mesh" in load_mesh_file(tmp_path / "inv.obj").repair_line()
    with pytest.raises(ObjectError, match="needs repairs.*inverted"):
        load_mesh_file(tmp_path / "inv.obj", repair="none")


def test_up_axis_turns_the_file_to_z_up(tmp_path):
    box = trimesh.creation.box((0.02, 0.12, 0.05))  # tall along y, as a Y-up file has it
    box.export(tmp_path / "yup.obj")
    assert load_mesh_file(tmp_path / "yup.obj").extents == pytest.approx((0.02, 0.12, 0.05))
    turned = load_mesh_file(tmp_path / "yup.obj", up="y")
    assert turned.extents == pytest.approx((0.02, 0.05, 0.12))
    assert turned.mesh.volume > 0 and turned.repairs[0] == "turned y up to z up"
    assert load_mesh_file(tmp_path / "yup.obj", up="x").extents == pytest.approx((0.05, 0.12, 0.02))
    with pytest.raises(ObjectError, match="up must be one of"):
        load_mesh_file(tmp_path / "yup.obj", up="w")


def test_dense_mesh_is_simplified_to_the_budget():
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.05)  # 81920 faces
    mesh, _, repairs = validate_mesh(sphere, "sphere", max_faces=20_000)
    assert len(mesh.faces) <= 20_000 and mesh.is_watertight
    assert repairs and repairs[-1].startswith("simplified from 81920 to ")
    assert mesh.volume == pytest.approx(sphere.volume, rel=0.01)


def test_oakink_object_keeps_its_file_frame_when_simplified(tmp_path):
    """An OakInk object is centred on its file's own box, before simplification moves any vertex."""
    from dexgys.objects.loaders import FACE_BUDGET

    sphere = trimesh.creation.icosphere(subdivisions=7, radius=0.05)  # 327680 faces, over the budget
    sphere.apply_translation([0.2, 0.0, 0.0])
    (tmp_path / "metaV2").mkdir()
    (tmp_path / "metaV2" / "object_id.json").write_text('{"S1": {"name": "ball"}}')
    folder = tmp_path / "OakInkObjectsV2" / "ball" / "align_ds"
    folder.mkdir(parents=True)
    sphere.export(folder / "ball.obj")
    ball = load_object("S1", root=tmp_path)
    assert len(ball.mesh.faces) <= FACE_BUDGET and "simplified from 327680" in ball.repair_line()
    lo, hi = sphere.bounds
    np.testing.assert_allclose(ball.mesh.vertices.mean(0), sphere.vertices.mean(0) - (lo + hi) / 2, atol=2e-4)


@pytest.mark.parametrize(
    "extents, category, unit, scale",
    [
        ((9.0, 9.0, 11.0), "mug", "centimetres", "0.01"),
        ((30.0, 3.0, 10.0), "hammer", "centimetres", "0.01"),  # mm (0.032 m) fits the broad range, cm is nearer
        ((0.8, 0.8, 0.75), None, "decimetres", "0.1"),  # a 1.36 m "object" is a toy in dm
        ((80.0, 80.0, 100.0), None, "millimetres", "0.001"),
        ((3.5, 3.5, 4.5), "cup", "inches", "0.0254"),
    ],
)
def test_unit_hint_comes_from_the_category_size(tmp_path, extents, category, unit, scale):
    trimesh.creation.box(extents).export(tmp_path / "x.obj")
    with pytest.raises(ObjectError, match=f"made in {unit}: pass scale={scale} ") as err:
        load_object(tmp_path / "x.obj", category=category)
    assert (f"implausible for a {category}" if category else "hand-graspable") in str(err.value)
    fixed = load_object(tmp_path / "x.obj", category=category, scale=float(scale))
    assert fixed.bbox_diagonal == pytest.approx(float(np.linalg.norm(extents)) * float(scale))


def test_procedural_objects_refuse_mesh_options():
    with pytest.raises(ObjectError, match="scale apply to mesh files only|scale and up apply"):
        load_object("mug_0003", scale=0.5)
    with pytest.raises(ObjectError, match="repair apply to mesh files only"):
        load_object("mug_0003", repair="hull")
