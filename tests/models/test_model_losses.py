"""DexGYSGrasp losses: values on known geometry, reductions, gradients that remove penetration."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.metrics.grasp import contact_map, hand_chamfer
from dexgys.models import losses
from dexgys.models.losses import (
    chamfer_loss,
    contact_map_loss,
    nearest_sq_distance,
    object_penetration,
    self_penetration,
)


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


def _slab(n: int = 200, z: float = 0.04) -> torch.Tensor:
    """Object points on a plane y = 0 through the middle of the open palm (palm is ~2.2 cm thick in y)."""
    g = torch.Generator().manual_seed(0)
    xz = torch.rand(n, 2, generator=g) * torch.tensor([0.06, 0.06]) + torch.tensor([-0.03, z - 0.03])
    return torch.stack([xz[:, 0], torch.zeros(n), xz[:, 1]], 1)[None]


def test_object_penetration_values(hand) -> None:
    pose = hand.open_pose(1)
    pts = _slab()
    d = hand.signed_distance(pts, pose)
    inside = (-d).clamp_min(0)
    assert inside.sum() > 0
    assert torch.allclose(object_penetration(hand, pose, pts), inside.sum(1))
    assert torch.allclose(object_penetration(hand, pose, pts, "mean"), inside.mean(1))
    away = pose.clone()
    away[:, 1] += 0.5
    assert object_penetration(hand, away, pts).item() == 0.0
    with pytest.raises(ValueError):
        object_penetration(hand, pose, pts, "max")


def test_penetration_loss_pushes_the_hand_out(hand) -> None:
    pose = hand.open_pose(2).requires_grad_(True)
    pts = _slab().expand(2, -1, -1)
    opt = torch.optim.Adam([pose], lr=2e-3)
    start = object_penetration(hand, pose, pts).sum().item()
    for _ in range(30):
        opt.zero_grad()
        object_penetration(hand, pose, pts).sum().backward()
        opt.step()
    assert object_penetration(hand, pose, pts).sum().item() < 0.2 * start


def test_self_penetration_counts_ordered_pairs(hand) -> None:
    pose = hand.random_pose(8, torch.Generator().manual_seed(1))
    metric = hand.self_penetration(pose)
    assert metric.sum() > 0
    assert torch.allclose(self_penetration(hand, pose), 2 * metric)
    assert torch.allclose(self_penetration(hand, pose, ordered_pairs=False), metric)


def test_chamfer_loss_is_the_summed_squared_chamfer(hand) -> None:
    pose = hand.random_pose(3, torch.Generator().manual_seed(2))
    a = hand.surface_points(pose, n=256)
    assert torch.allclose(chamfer_loss(a, a), torch.zeros(3), atol=1e-5)  # cdist's matmul path is not exact at 0
    shift = torch.tensor([0.0, 0.0, 0.01])
    c = chamfer_loss(a + shift, a)
    assert c.shape == (3,)
    assert (c <= 2 * 256 * 1e-4 + 1e-7).all() and (c > 0).all()  # at most every point 1 cm off


def test_contact_map_loss(hand) -> None:
    pose = hand.open_pose(2)
    pts = _slab().expand(2, -1, -1)
    h = hand.surface_points(pose, n=256)
    assert torch.allclose(contact_map_loss(pts, h, h), torch.zeros(2))
    far = h + torch.tensor([0.0, 0.03, 0.0])
    far.requires_grad_(True)
    mean = contact_map_loss(pts, far, h)
    total = contact_map_loss(pts, far, h, reduction="sum")
    assert torch.allclose(total, mean * pts.shape[1])
    assert (mean > 0.01).all()
    mean.sum().backward()
    assert far.grad.abs().sum() > 0


@pytest.mark.parametrize("chunk", [1 << 22, 500, 3])
def test_nearest_distance_matches_cdist(chunk: int, monkeypatch) -> None:
    """Same values as min over cdist and the same gradient, in every chunking branch."""
    monkeypatch.setattr(losses, "_NN_CHUNK", chunk)
    g = torch.Generator().manual_seed(3)
    a = torch.randn(3, 50, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    b = torch.randn(3, 40, 3, generator=g, dtype=torch.float64).requires_grad_(True)
    ours = nearest_sq_distance(a, b)
    ref = (torch.cdist(a, b) ** 2).amin(-1)
    assert torch.allclose(ours, ref, atol=1e-12)
    ga = torch.autograd.grad(ours.sum(), (a, b))
    gr = torch.autograd.grad(ref.sum(), (a, b))
    assert all(torch.allclose(x, y, atol=1e-9) for x, y in zip(ga, gr))


def test_losses_have_the_metrics_values(hand) -> None:
    pose = hand.random_pose(2, torch.Generator().manual_seed(4), dtype=torch.float64)
    a = hand.surface_points(pose, n=300)
    b = hand.surface_points(pose + 0.01, n=300)
    assert torch.allclose(chamfer_loss(a, b), hand_chamfer(a, b), rtol=1e-9)
    obj = _slab().double().expand(2, -1, -1)
    ref = ((contact_map(obj, a) - contact_map(obj, b)) ** 2).mean(-1)
    assert torch.allclose(contact_map_loss(obj, a, b), ref, rtol=1e-9)
