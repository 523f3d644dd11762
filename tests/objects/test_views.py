"""Single-view observations: what one camera sees of an object, and point-cloud files (.npy, .ply, .pcd)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexgys.objects.asset import ObjectAsset
from dexgys.objects.views import PointsError, random_camera, read_points, single_view_points, single_view_sample


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box((0.10, 0.06, 0.04))
    return ObjectAsset("box", "box", mesh, ["body"], np.zeros(len(mesh.faces), dtype=np.int64))


@pytest.mark.parametrize("method", ["zbuffer", "rays"])
def test_camera_sees_only_the_near_side(box, method: str) -> None:
    lo, hi = box.mesh.bounds
    centre = 0.5 * (lo + hi)
    cam = centre + np.array([1.0, 0.0, 0.0])
    pts = single_view_points(box, cam, 500, seed=0, method=method)
    assert pts.shape == (500, 3)
    assert (pts[:, 0] > centre[0]).all()  # nothing of the far half of a box seen along -x
    again = single_view_points(box, cam, 500, seed=0, method=method)
    assert np.array_equal(pts, again)  # seeded


def test_depth_buffer_hides_what_is_behind(ref_objects_mug) -> None:
    """A mug seen from the side of its handle: the body's far wall is hidden by the body (rays agree)."""
    mug = ref_objects_mug
    lo, hi = mug.mesh.bounds
    centre = 0.5 * (lo + hi)
    cam = centre + np.array([0.0, -1.0, 0.2])
    z = single_view_sample(mug, cam, 2000, seed=1)[0]
    r = single_view_sample(mug, cam, 2000, seed=1, method="rays")[0]
    # Nearly nothing of the far side (y above the centre by a third of the depth) in either.
    far = centre[1] + (hi[1] - lo[1]) / 3
    assert (z[:, 1] > far).mean() < 0.05 and (r[:, 1] > far).mean() < 0.05


def test_random_cameras_are_seeded_and_above_the_floor(box) -> None:
    a = random_camera(box, np.random.default_rng(3))
    b = random_camera(box, np.random.default_rng(3))
    assert np.array_equal(a, b)
    centre = box.mesh.bounds.mean(0)
    d = (a - centre) / np.linalg.norm(a - centre)
    assert np.degrees(np.arcsin(d[2])) >= -20.0
    assert np.linalg.norm(a - centre) == pytest.approx(3.0 * box.bbox_diagonal)


@pytest.fixture(scope="module")
def ref_objects_mug():
    from dexgys.sim.reference import reference_objects

    return reference_objects()["R_mug"]


def _pcd(points: np.ndarray, kind: str) -> bytes:
    head = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {len(points)}\nHEIGHT 1\nPOINTS {len(points)}\nDATA {kind}\n"
    )
    if kind == "ascii":
        return (head + "\n".join(" ".join(f"{v:.7g}" for v in r) for r in points)).encode()
    return head.encode() + points.astype("<f4").tobytes()


def test_point_files_round_trip(tmp_path: Path) -> None:
    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (100, 3)).astype(np.float32)
    np.save(tmp_path / "a.npy", pts)
    trimesh.PointCloud(pts).export(tmp_path / "a.ply")
    (tmp_path / "a.pcd").write_bytes(_pcd(pts, "ascii"))
    (tmp_path / "b.pcd").write_bytes(_pcd(pts, "binary"))
    for name in ("a.npy", "a.ply", "a.pcd", "b.pcd"):
        assert np.allclose(read_points(tmp_path / name), pts, atol=1e-6), name


@pytest.mark.parametrize(
    "name, data, match",
    [
        ("x.txt", b"1 2 3", "expected a .npy, .ply or .pcd"),
        ("x.pcd", b"VERSION 0.7\nFIELDS x y\n", "header has no SIZE"),
        ("x.npy", b"not numpy", "cannot be read"),
    ],
)
def test_bad_point_files_are_named(tmp_path: Path, name: str, data: bytes, match: str) -> None:
    (tmp_path / name).write_bytes(data)
    with pytest.raises(PointsError, match=match):
        read_points(tmp_path / name)


def test_too_few_or_non_finite_points(tmp_path: Path) -> None:
    np.save(tmp_path / "few.npy", np.zeros((3, 3)))
    with pytest.raises(PointsError, match="3 points; expected 16"):
        read_points(tmp_path / "few.npy")
    bad = np.zeros((20, 3))
    bad[4, 1] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(PointsError, match="non-finite"):
        read_points(tmp_path / "nan.npy")
    np.save(tmp_path / "flat.npy", np.zeros((20, 2)))
    with pytest.raises(PointsError, match="N x 3"):
        read_points(tmp_path / "flat.npy")
