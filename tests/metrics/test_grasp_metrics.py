"""Hand-object metrics on geometry with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from dexgys.hands import load_hand
from dexgys.metrics import (
    contact_distance,
    contact_map,
    diversity_std,
    grasp_q1,
    hand_chamfer,
    hand_object_contacts,
    max_penetration,
    self_penetration,
)
from dexgys.objects import ObjectAsset


def _box_object(lo: list[float], hi: list[float]) -> ObjectAsset:
    lo_a, hi_a = np.array(lo), np.array(hi)
    mesh = trimesh.creation.box(extents=hi_a - lo_a)
    mesh.apply_translation((lo_a + hi_a) / 2)
    return ObjectAsset(
        obj_id="box",
        category="box",
        mesh=mesh,
        part_names=["body"],
        face_part_ids=np.zeros(len(mesh.faces), dtype=np.int64),
    )


@pytest.fixture(scope="module")
def shadow():
    return load_hand("shadow", dtype=torch.float64)


@pytest.mark.parametrize("depth", [0.002, 0.006])
def test_max_penetration_of_a_slab_in_the_palm(shadow, depth: float) -> None:
    # The open Shadow palm box spans |y| <= 11.1 mm, x in [-21, 43] mm, z in [-11, 87] mm (root frame), the
    # thumb lies beyond x = 20 mm;
    # a slab whose top face sits `depth` above the palm's front face (y = -11.1 mm) inside that footprint.
    top = -0.0111 + depth
    obj = _box_object([-0.012, top - 0.03, 0.005], [0.012, top, 0.07])
    pose = shadow.open_pose(2)
    pose[1, :3] = torch.tensor([0.0, 0.05, 0.0], dtype=torch.float64)  # second hand lifted clear
    pen = max_penetration(shadow, pose, obj, n_points=8000)
    assert pen[0].item() == pytest.approx(depth, abs=2e-4)
    assert pen[1].item() == 0.0


def test_contacts_and_q1_of_a_palm_touch(shadow) -> None:
    obj = _box_object([-0.012, -0.0111 - 0.03 - 0.004, 0.005], [0.035, -0.0111 - 0.004, 0.07])
    pose = shadow.open_pose(1)
    p, n, mask = hand_object_contacts(shadow, pose, obj)
    palm = shadow.link_names.index("robot0:palm")
    assert bool(mask[0, palm])
    # The contact lies on the object's top face and its normal is that face's outward normal.
    assert p[0, palm, 1].item() == pytest.approx(-0.0151, abs=5e-4)
    torch.testing.assert_close(n[0, palm], torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), atol=1e-3, rtol=0)
    # A flat palm contact alone is not force closure.
    assert grasp_q1(shadow, pose, obj).item() == pytest.approx(0.0, abs=1e-9)


def test_grasp_q1_zero_beyond_penetration_threshold(shadow) -> None:
    obj = _box_object([-0.012, -0.0111 - 0.03, 0.005], [0.035, -0.0111 + 0.008, 0.07])
    pose = shadow.open_pose(1)
    assert grasp_q1(shadow, pose, obj, penetration=torch.tensor([0.006])).item() == 0.0


def test_self_penetration_is_the_hand_energy(shadow) -> None:
    pose = shadow.random_pose(3, torch.Generator().manual_seed(0))
    torch.testing.assert_close(self_penetration(shadow, pose), shadow.self_penetration(pose))


def test_contact_map_formula() -> None:
    obj_pts = torch.tensor([[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.1, 0.0, 0.0]]])
    hand_pts = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]]])
    c = contact_map(obj_pts, hand_pts)
    d = torch.tensor([0.0, 0.01, 0.1])
    torch.testing.assert_close(c[0], 1 - 2 * (torch.sigmoid(60 * d) - 0.5))
    assert c[0, 0].item() == pytest.approx(1.0)
    assert c[0, 2].item() < 0.01


def test_chamfer_brute_force() -> None:
    g = torch.Generator().manual_seed(3)
    a = torch.rand(2, 50, 3, generator=g, dtype=torch.float64)
    b = torch.rand(2, 40, 3, generator=g, dtype=torch.float64)
    want = []
    for i in range(2):
        s = 0.0
        for x in a[i]:
            s += min(float(((x - y) ** 2).sum()) for y in b[i])
        for y in b[i]:
            s += min(float(((x - y) ** 2).sum()) for x in a[i])
        want.append(s)
    torch.testing.assert_close(hand_chamfer(a, b), torch.tensor(want, dtype=torch.float64))
    assert hand_chamfer(a, a).abs().max().item() < 1e-12
    with pytest.raises(ValueError):
        hand_chamfer(a, b, reduction="max")


def test_contact_distance() -> None:
    a = torch.tensor([[1.0, 0.5, 0.0]])
    b = torch.tensor([[0.0, 0.5, 0.5]])
    assert contact_distance(a, b).item() == pytest.approx(1.25)
    assert contact_distance(a, b, reduction="mean").item() == pytest.approx(1.25 / 3)


def test_diversity_units() -> None:
    poses = torch.zeros(2, 6 + 4, dtype=torch.float64)
    poses[1, 0] = 0.02  # 2 cm apart in x: std 1 cm in x, 0 in y, z
    poses[1, 6] = math.radians(30.0)  # one joint 30 degrees apart: std 15 degrees
    poses[1, 3] = math.radians(10.0)  # rotation about x by 10 degrees: Euler X differs by 10
    out = diversity_std(poses)
    assert out["translation_cm"].item() == pytest.approx(1.0 / 3.0)
    assert out["joints_deg"].item() == pytest.approx(15.0 / 4.0)
    assert out["rotation_deg"].item() == pytest.approx(5.0 / 3.0, abs=1e-6)
    same = diversity_std(torch.zeros(3, 8, 10))
    assert all(v.shape == (3,) and v.abs().max() == 0 for v in same.values())
