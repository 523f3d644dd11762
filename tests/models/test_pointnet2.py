"""PointNet++ set abstraction: FPS and ball query against brute force, encoder shapes, gradients, invariances."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexgys.models import pointnet2 as pn
from dexgys.models.pointnet2 import (
    LIGHT_QGC,
    PRESETS,
    PointNet2Encoder,
    SAConfig,
    SetAbstraction,
    ball_query,
    encoder_preset,
    farthest_point_sample,
    group,
)


def brute_fps(x: np.ndarray, m: int, start: int = 0) -> list[int]:
    """Greedy max-min selection from its definition: a full distance matrix, min over the chosen set."""
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    chosen = [start]
    while len(chosen) < m:
        gap = d[:, chosen].min(axis=1)
        gap[chosen] = -np.inf
        chosen.append(int(np.argmax(gap)))  # first maximum: the lowest index wins ties
    return chosen


def brute_ball(x: np.ndarray, c: np.ndarray, r: float, k: int) -> np.ndarray:
    """Per centre: in-ball indices in index order, first k, padded with the first; empty ball -> nearest point."""
    out = np.empty((len(c), k), dtype=np.int64)
    for i, ci in enumerate(c):
        d = np.sqrt(((x - ci) ** 2).sum(-1))
        inside = [j for j in range(len(x)) if d[j] < r][:k]
        if not inside:
            inside = [int(np.argmin(d))]
        out[i] = inside + [inside[0]] * (k - len(inside))
    return out


def cloud(b: int, n: int, seed: int = 0, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Uniform points in a 0.2 m cube about the origin, object-sized."""
    g = torch.Generator().manual_seed(seed)
    return ((torch.rand(b, n, 3, generator=g) - 0.5) * 0.2).to(dtype)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fps_matches_brute_force(seed: int) -> None:
    x = cloud(3, 60, seed)
    start = torch.tensor([0, 17, 59])
    got = farthest_point_sample(x, 25, start)
    for b in range(3):
        assert got[b].tolist() == brute_fps(x[b].numpy(), 25, int(start[b]))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fps_numpy_and_torch_loops_pick_the_same_points(dtype: torch.dtype, monkeypatch: pytest.MonkeyPatch) -> None:
    # CPU tensors take the numpy loop, other devices the torch one: a model must sample the same centres on both.
    x = cloud(4, 700, seed=5, dtype=dtype)
    x[:, 350:] = x[:, :350]  # duplicates: ties at distance 0
    x[1] = 0.0  # a cloud of one repeated point
    start = torch.tensor([0, 3, 699, 123])
    fast = farthest_point_sample(x, 300, start)
    monkeypatch.setattr(pn, "_NUMPY_DTYPES", ())
    slow = farthest_point_sample(x, 300, start)
    assert torch.equal(fast, slow)
    assert fast.dtype == torch.long and fast.device == x.device
    assert torch.equal(farthest_point_sample(x, 25, start), slow[:, :25])  # a prefix of a longer FPS


@pytest.mark.parametrize("seed", [0, 1])
def test_fps_torch_loop_matches_brute_force(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pn, "_NUMPY_DTYPES", ())
    x = cloud(2, 50, seed)
    got = farthest_point_sample(x, 20, torch.tensor([4, 49]))
    for b in range(2):
        assert got[b].tolist() == brute_fps(x[b].numpy(), 20, [4, 49][b])


def test_fps_is_maximally_spread() -> None:
    # Exact greedy FPS: no point is farther from the picks than the closest two picks are from each other.
    x = cloud(2, 1500, seed=3, dtype=torch.float32)
    idx = farthest_point_sample(x, 48)
    for b in range(2):
        p = x[b, idx[b]]
        pair = torch.cdist(p, p) + torch.eye(48) * 1e9
        cover = torch.cdist(x[b], p).min(dim=1).values.max()
        assert pair.min() >= cover - 1e-7


def test_fps_selects_points_at_the_origin() -> None:
    x = torch.full((1, 10, 3), 0.1) + torch.linspace(0, 0.01, 10)[None, :, None]
    x[0, 7] = 0.0  # exactly the origin, and the farthest point from point 0
    assert farthest_point_sample(x, 2)[0].tolist() == [0, 7]
    assert farthest_point_sample(x, 3, torch.tensor([7]))[0, 0].item() == 7
    zeros = torch.zeros(2, 5, 3)
    for b in range(2):
        assert sorted(farthest_point_sample(zeros, 5)[b].tolist()) == [0, 1, 2, 3, 4]


def test_fps_distinct_with_duplicates_and_cyclic_beyond_n() -> None:
    x = cloud(2, 8, seed=4)
    x[:, 4:] = x[:, :4]  # every point twice
    full = farthest_point_sample(x, 8)
    assert all(sorted(row.tolist()) == list(range(8)) for row in full)
    long = farthest_point_sample(x, 19)
    assert long.shape == (2, 19)
    assert torch.equal(long, full.repeat(1, 3)[:, :19])


def test_fps_rejects_bad_arguments() -> None:
    x = cloud(2, 8)
    with pytest.raises(ValueError, match="m must be"):
        farthest_point_sample(x, 0)
    with pytest.raises(ValueError, match="start"):
        farthest_point_sample(x, 3, torch.tensor([0, 8]))
    with pytest.raises(ValueError, match=r"\[B, N, 3\]"):
        farthest_point_sample(x[..., :2], 3)


def test_ball_query_matches_brute_force() -> None:
    x = cloud(2, 200, seed=5)
    g = torch.Generator().manual_seed(6)
    off = (torch.rand(2, 10, 3, generator=g, dtype=torch.float64) - 0.5) * 0.25
    far = torch.full((2, 1, 3), 5.0, dtype=torch.float64)  # no point within the radius: nearest point
    centres = torch.cat([x[:, :20], off, far], dim=1)
    for r, k in [(0.03, 8), (0.06, 16), (0.2, 250)]:
        got = ball_query(r, k, x, centres)
        for b in range(2):
            np.testing.assert_array_equal(got[b].numpy(), brute_ball(x[b].numpy(), centres[b].numpy(), r, k))


def test_ball_query_blocks_do_not_change_the_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    x = cloud(3, 300, seed=7)
    c = group(x, farthest_point_sample(x, 40))
    whole = ball_query(0.04, 12, x, c)
    monkeypatch.setattr(pn, "_BALL_CHUNK", 7)  # one centre per block
    assert torch.equal(ball_query(0.04, 12, x, c), whole)


def test_ball_query_centre_finds_itself_far_from_origin() -> None:
    # float32 at 100 m: |c|^2 + |p|^2 - 2 c.p would lose the 1 mm ball to cancellation without recentring.
    x = cloud(2, 500, seed=8, dtype=torch.float32) + 100.0
    idx = farthest_point_sample(x, 64)
    nbr = ball_query(1e-3, 4, x, group(x, idx))
    assert (nbr == idx[..., None]).any(dim=-1).all()


def test_group_gathers_and_backpropagates() -> None:
    v = torch.randn(2, 5, 3, dtype=torch.float64, requires_grad=True)
    idx = torch.tensor([[[0, 4], [4, 4]], [[1, 2], [3, 0]]])
    out = group(v, idx)
    assert out.shape == (2, 2, 2, 3)
    assert torch.equal(out[1, 1, 0], v[1, 3])
    out.sum().backward()
    assert v.grad[0, 4].tolist() == [3.0, 3.0, 3.0] and v.grad[0, 1].abs().sum() == 0


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_encoder_shapes_for_every_preset(name: str) -> None:
    enc = PointNet2Encoder(encoder_preset(name)).eval()
    x = cloud(1, 4096, seed=9, dtype=torch.float32)
    with torch.no_grad():
        centres, feats = enc(x)
    tokens = {"official_object": 64, "official_qgc": 16, "light_object": 32, "light_qgc": 16}[name]
    assert enc.num_tokens == tokens and enc.out_channels == 512
    assert centres.shape == (1, tokens, 3) and feats.shape == (1, tokens, 512)
    assert feats.dtype == torch.float32 and torch.isfinite(feats).all()
    # Token centres are input points.
    assert (centres[0][:, None, :] == x[0][None, :, :]).all(dim=-1).any(dim=-1).all()


def test_official_preset_sizes_follow_the_release() -> None:
    obj = encoder_preset("official_object")
    assert [(c.npoint, c.radius, c.nsample, c.mlp) for c in obj] == [
        (1024, 0.02, 64, (64, 128)),
        (256, 0.05, 32, (256, 256)),
        (64, 0.1, 16, (512, 512)),
    ]
    qgc = encoder_preset("official_qgc")
    assert [(c.npoint, c.radius, c.nsample) for c in qgc] == [(1024, 0.02, 64), (128, 0.04, 16), (16, 0.08, 4)]


def test_unknown_preset_names_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"'nope'.*light_object"):
        encoder_preset("nope")


def test_gradients_reach_points_features_and_weights() -> None:
    torch.manual_seed(0)
    enc = PointNet2Encoder(LIGHT_QGC, in_channels=4)
    x = cloud(2, 512, seed=10, dtype=torch.float32).requires_grad_()
    f = torch.randn(2, 512, 4, requires_grad=True)
    _, h = enc(x, f)
    (h * torch.randn_like(h)).sum().backward()
    assert x.grad.abs().sum() > 0 and f.grad.abs().sum() > 0
    for name, p in enc.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_gradcheck_small_layer() -> None:
    torch.manual_seed(0)
    layer = SetAbstraction(SAConfig(3, 0.08, 4, (6, 5)), in_channels=1).double()
    x = cloud(1, 10, seed=11).requires_grad_()
    f = torch.randn(1, 10, 1, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: layer(a, b)[1], (x, f), eps=1e-7, atol=1e-5)


def test_deterministic_batch_independent_and_mode_free() -> None:
    torch.manual_seed(0)
    enc = PointNet2Encoder(LIGHT_QGC)
    torch.manual_seed(0)
    twin = PointNet2Encoder(LIGHT_QGC)
    x = cloud(3, 300, seed=12, dtype=torch.float32)
    with torch.no_grad():
        a = enc(x)[1]
        assert torch.equal(a, enc(x)[1]) and torch.equal(a, twin(x)[1])
        torch.testing.assert_close(enc(x[1:2])[1], a[1:2])  # GroupNorm: no batch statistics
        torch.testing.assert_close(enc.eval()(x)[1], a)  # nor running statistics


def test_translation_invariant_features_float64() -> None:
    torch.manual_seed(0)
    enc = PointNet2Encoder(LIGHT_QGC).double()
    x = cloud(2, 300, seed=13)
    shift = torch.tensor([0.3, -1.2, 0.05], dtype=torch.float64)
    with torch.no_grad():
        c0, h0 = enc(x)
        c1, h1 = enc(x + shift)
    assert h0.dtype == torch.float64
    torch.testing.assert_close(c1, c0 + shift)
    torch.testing.assert_close(h1, h0)


def test_batch_norm_variant_runs_and_inputs_are_checked() -> None:
    enc = PointNet2Encoder(LIGHT_QGC, in_channels=2, norm="batch")
    x = cloud(2, 300, dtype=torch.float32)
    assert enc(x, torch.randn(2, 300, 2))[1].shape == (2, 16, 512)
    with pytest.raises(ValueError, match="features"):
        enc(x)
    with pytest.raises(ValueError, match="features"):
        enc(x, torch.randn(2, 300, 3))
    with pytest.raises(ValueError, match="norm"):
        PointNet2Encoder(LIGHT_QGC, norm="layer")


def test_sa_config_validates_and_freezes() -> None:
    cfg = SAConfig(8, 0.1, 4, [16, 32])  # type: ignore[arg-type]
    assert cfg.mlp == (16, 32) and hash(cfg)
    for bad in [(0, 0.1, 4, (8,)), (8, 0.0, 4, (8,)), (8, 0.1, 0, (8,)), (8, 0.1, 4, ())]:
        with pytest.raises(ValueError):
            SAConfig(*bad)
