"""float64 gradcheck through kinematics, surface points and signed distance."""

import pytest
import torch

from dexgys.hands import load_hand


@pytest.mark.parametrize("name", ["shadow", "leap", "human"])
def test_gradcheck(name):
    hand = load_hand(name, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    pose = hand.random_pose(2, generator=g).requires_grad_(True)

    def fk(p):
        pos, rot = hand.forward_kinematics(p)
        return pos, rot

    assert torch.autograd.gradcheck(fk, (pose,), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda p: hand.surface_points(p, n=64), (pose,), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda p: hand.fingertips(p), (pose,), eps=1e-6, atol=1e-6)
    # Query points near the hand, avoiding the measure-zero kinks of a union of primitives.
    pts = hand.surface_points(pose.detach(), n=24) + 0.004 * torch.randn(2, 24, 3, generator=g, dtype=torch.float64)
    pts.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p, x: hand.signed_distance(x, p), (pose, pts), eps=1e-7, atol=1e-5)


def test_self_penetration_gradient():
    hand = load_hand("shadow", dtype=torch.float64)
    pose = hand.open_pose()
    pose[0, 6 + 0] = -0.3
    pose[0, 6 + 4] = 0.3
    pose.requires_grad_(True)
    assert torch.autograd.gradcheck(hand.self_penetration, (pose,), eps=1e-7, atol=1e-6)


@pytest.mark.parametrize("name", ["shadow", "allegro"])
def test_point_layouts_are_the_rows_of_their_point_sets(name):
    hand = load_hand(name)
    pose = hand.random_pose(3, generator=torch.Generator().manual_seed(1))
    pos, rot = hand.forward_kinematics(pose)
    for layout, points in (
        (hand.anchor_layout, hand.contact_anchors),
        (hand.fingertip_layout, hand.fingertips),
        (hand.penetration_layout, hand.penetration_keypoints),
    ):
        assert layout.links.dtype == torch.long and layout.offsets.shape == (len(layout.links), 3)
        assert torch.equal(hand.transform_points(*layout, pos, rot), points(pose))
    k = len(hand.penetration_layout.links)
    mask = hand.penetration_pair_mask
    assert mask.shape == (k, k) and not mask.tril().any()
    # The one self-penetration formula, from keypoints moved by any means.
    kp = hand.penetration_keypoints(pose)
    assert torch.equal(hand.self_penetration_from_points(kp), hand.self_penetration(pose))
    assert set(hand.surface_meshes) <= set(range(len(hand.link_names)))
