"""PoseCodec: round trips, ranges, the release's Euler convention, gradients."""

from __future__ import annotations

import math

import pytest
import torch

from dexgys.geometry import axis_angle_to_matrix, euler_to_matrix
from dexgys.hands import load_hand
from dexgys.models.pose import PoseCodec


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


def _poses(hand, n: int = 64, dtype=torch.float32) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    return hand.random_pose(n, g, dtype=dtype)


@pytest.mark.parametrize("rotation", ["euler", "rot6d"])
def test_round_trip(hand, rotation: str) -> None:
    codec = PoseCodec(hand, rotation)
    pose = _poses(hand, dtype=torch.float64)
    x = codec.encode(pose)
    assert x.shape == (64, codec.dim) and codec.dim == 3 + 22 + (3 if rotation == "euler" else 6)
    back = codec.decode(x)
    assert torch.allclose(back[:, :3], pose[:, :3], atol=1e-9)
    assert torch.allclose(back[:, 6:], pose[:, 6:], atol=1e-9)
    assert torch.allclose(axis_angle_to_matrix(back[:, 3:6]), axis_angle_to_matrix(pose[:, 3:6]), atol=1e-9)
    assert torch.allclose(codec.encode(back), x, atol=1e-9)


def test_ranges_and_layout(hand) -> None:
    codec = PoseCodec(hand, "euler")
    pose = _poses(hand, 256)
    x = codec.encode(pose)
    assert x.abs().max() <= 1.0 + 1e-5
    s = codec.slices()
    lo, hi = hand.joint_limits
    at_lo = codec.encode(torch.cat([pose[:1, :6], lo[None]], 1))
    at_hi = codec.encode(torch.cat([pose[:1, :6], hi[None]], 1))
    assert torch.allclose(at_lo[0, s["joints"]], -torch.ones(22)) and torch.allclose(
        at_hi[0, s["joints"]], torch.ones(22)
    )
    assert torch.allclose(x[:, s["translation"]], pose[:, :3] / 0.22)


def test_euler_is_the_releases_flipped_zyx(hand) -> None:
    """x, y, z angles with R = Rz(z) Ry(y) Rx(x), divided by pi."""
    codec = PoseCodec(hand, "euler")
    ang = torch.tensor([[0.3, -0.4, 1.1]], dtype=torch.float64)
    rz, ry, rx = (
        euler_to_matrix(torch.tensor([[a, 0.0, 0.0]], dtype=torch.float64), c)
        for a, c in [(1.1, "ZYX"), (-0.4, "YXZ"), (0.3, "XYZ")]
    )
    r = rz @ ry @ rx
    from dexgys.geometry import matrix_to_axis_angle

    pose = torch.cat(
        [torch.zeros(1, 3, dtype=torch.float64), matrix_to_axis_angle(r), hand.open_pose(1, torch.float64)[:, 6:]], 1
    )
    rot = codec.encode(pose)[:, codec.slices()["rotation"]]
    assert torch.allclose(rot * math.pi, ang, atol=1e-9)


@pytest.mark.parametrize("rotation", ["euler", "rot6d"])
def test_differentiable_both_ways(hand, rotation: str) -> None:
    codec = PoseCodec(hand, rotation)
    pose = _poses(hand, 8, torch.float64).requires_grad_(True)
    codec.encode(pose).square().sum().backward()
    assert torch.isfinite(pose.grad).all() and pose.grad.abs().sum() > 0
    x = codec.encode(pose.detach()).requires_grad_(True)
    codec.decode(x).square().sum().backward()
    assert torch.isfinite(x.grad).all() and x.grad[:, codec.slices()["rotation"]].abs().sum() > 0


def test_rot6d_decodes_unnormalised_vectors(hand) -> None:
    codec = PoseCodec(hand, "rot6d")
    pose = _poses(hand, 4)
    x = codec.encode(pose)
    x[:, codec.slices()["rotation"]] *= 1.7  # Gram-Schmidt ignores the scale of the columns
    assert torch.allclose(axis_angle_to_matrix(codec.decode(x)[:, 3:6]), axis_angle_to_matrix(pose[:, 3:6]), atol=1e-5)


def test_bad_arguments(hand) -> None:
    with pytest.raises(ValueError):
        PoseCodec(hand, "quaternion")
    with pytest.raises(ValueError):
        PoseCodec(hand).encode(torch.zeros(2, 27))
