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
    pts = (hand.surface_points(pose.detach(), n=24) + 0.004 * torch.randn(2, 24, 3, generator=g, dtype=torch.float64))
    pts.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p, x: hand.signed_distance(x, p), (pose, pts), eps=1e-7, atol=1e-5)


def test_self_penetration_gradient():
    hand = load_hand("shadow", dtype=torch.float64)
    pose = hand.open_pose()
    pose[0, 6 + 0] = -0.3
    pose[0, 6 + 4] = 0.3
    pose.requires_grad_(True)
    assert torch.autograd.gradcheck(hand.self_penetration, (pose,), eps=1e-7, atol=1e-6)
