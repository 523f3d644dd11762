"""Fast hand SDF and finger/part distances against the hand model's own signed distance."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.synthesis.geometry import FingerSurfaces, RoundedBoxSDF


@pytest.mark.parametrize("name", ["human", "shadow", "allegro", "leap"])
def test_rounded_box_sdf_matches_hand_model(name):
    hand = load_hand(name)
    g = torch.Generator().manual_seed(1)
    pose = hand.random_pose(3, g)
    pts = pose[:, None, :3] + torch.randn(3, 300, 3, generator=g) * 0.06 + torch.tensor([0.0, 0.0, 0.08])
    ref = hand.signed_distance(pts, pose)
    pos, rot = hand.forward_kinematics(pose)
    sdf = RoundedBoxSDF(hand)
    assert torch.allclose(sdf.signed_distance(pts, pos, rot), ref, atol=5e-6)
    assert torch.allclose(sdf.geom_distances(pts, pos, rot).amin(-1), ref, atol=5e-6)
    cand = sdf.nearest_geoms(pts, pos, rot, 2)
    assert torch.allclose(sdf.signed_distance_candidates(pts, pos, rot, cand), ref, atol=5e-6)
    # Per geom as `geom_distances` (capsules then boxes, `order` naming each column's geom), every geom once.
    typed, order = sdf.typed_distances(pts, pos, rot)
    assert sorted(order.tolist()) == list(range(sdf.n_geoms))
    assert torch.allclose(typed, sdf.geom_distances(pts, pos, rot)[..., order], atol=5e-6)
    # The bound never exceeds the true distance to a geom.
    assert (sdf.bound_distance(pts, pos, rot) <= sdf.geom_distances(pts, pos, rot) + 1e-6).all()


def test_finger_distances_see_the_touching_finger():
    hand = load_hand("allegro")
    pose = hand.open_pose(1)
    tip = hand.fingertips(pose)[0]
    # A tiny "object": two parts, one cloud at the index tip and one 5 cm away.
    pts = torch.cat(
        [
            tip[1] + 0.001 * torch.randn(20, 3),
            tip[1] + torch.tensor([0.0, 0.0, 0.05])[None] + 0.001 * torch.randn(20, 3),
        ]
    )[None]
    parts = torch.cat([torch.zeros(20, dtype=torch.long), torch.ones(20, dtype=torch.long)])[None]
    fs = FingerSurfaces(hand)
    d = fs.part_distances(*hand.forward_kinematics(pose), pts, parts, 2)[0]
    index = hand.finger_names.index("index")
    assert float(d[index, 0]) < 0.003
    assert float(d[index, 1]) > 0.02
    assert (d >= 0).all()
