"""PointNet++ set abstraction (single-scale grouping) in plain, batched PyTorch: no compiled extensions.

Shapes are channels-last at every public boundary: points [B, N, 3] (m), features [B, N, C].
Sampling and grouping indices are computed without gradient; gradients reach the input points through the
gathered coordinates (centres and neighbours) and reach the features through the gathered features.
Every tensor follows the input's device and dtype.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
from torch import Tensor, nn

NORMS = ("group", "batch")

# Pairs (centre, point) per distance block of the ball query: 2**20 floats (4 MiB) stay in a CPU's cache; a GPU
# wants fewer, larger launches (2**24 pairs: 64 MiB). Either bounds memory whatever B * M * N is.
_BALL_CHUNK = 1 << 20
_BALL_CHUNK_GPU = 1 << 24
# CPU tensors of these dtypes run the FPS loop in numpy (`_fps_numpy`), the rest in torch.
_NUMPY_DTYPES = (torch.float32, torch.float64)


@dataclass(frozen=True)
class SAConfig:
    """One SA layer: `npoint` FPS centres, balls of `radius` (m) holding `nsample` neighbours, MLP widths."""

    npoint: int
    radius: float
    nsample: int
    mlp: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "mlp", tuple(int(w) for w in self.mlp))
        if self.npoint < 1 or self.nsample < 1:
            raise ValueError(f"SAConfig: npoint and nsample must be >= 1, got {self.npoint}, {self.nsample}")
        if not self.radius > 0:
            raise ValueError(f"SAConfig: radius must be > 0 m, got {self.radius}")
        if not self.mlp or min(self.mlp) < 1:
            raise ValueError(f"SAConfig: mlp needs at least one positive width, got {self.mlp}")


# DexGYSGrasp's released configs (NOTES §3; config/idgc.yaml, config/qgc.yaml): `mlp_list: [0, 64, 128]` there
# lists the input width first (0 features + 3 relative coordinates), so each layer has two Conv-Norm-ReLU blocks.
OFFICIAL_OBJECT = (
    SAConfig(1024, 0.02, 64, (64, 128)),
    SAConfig(256, 0.05, 32, (256, 256)),
    SAConfig(64, 0.1, 16, (512, 512)),
)
"""IDGC object encoder of the release: 4096 points -> 64 tokens of 512."""

OFFICIAL_QGC = (
    SAConfig(1024, 0.02, 64, (64, 128)),
    SAConfig(128, 0.04, 16, (256, 256)),
    SAConfig(16, 0.08, 4, (512, 512)),
)
"""QGC object and hand encoders of the release: -> 16 tokens of 512."""

LIGHT_OBJECT = (
    SAConfig(512, 0.03, 16, (32, 64)),
    SAConfig(128, 0.06, 16, (128, 128)),
    SAConfig(32, 0.12, 16, (256, 512)),
)
"""CPU object encoder: 4096 points -> 32 tokens of 512.

Batch 16 x 4096 points, forward+backward: 0.69 s of CPU time on one thread (FPS ~20%, ball query ~15%, MLPs the
rest); OFFICIAL_OBJECT takes 7.2 s there. Measured on the shared 2-core machine under load 4-5, where a second
thread did not help; on an idle machine 2 threads should bring the wall time to about 0.4-0.5 s.
"""

LIGHT_QGC = (
    SAConfig(256, 0.03, 16, (32, 64)),
    SAConfig(64, 0.06, 16, (128, 128)),
    SAConfig(16, 0.12, 8, (256, 512)),
)
"""CPU QGC encoder (object or hand cloud): -> 16 tokens of 512; 0.29 s of CPU time for LIGHT_OBJECT's measurement."""

PRESETS: dict[str, tuple[SAConfig, ...]] = {
    "official_object": OFFICIAL_OBJECT,
    "official_qgc": OFFICIAL_QGC,
    "light_object": LIGHT_OBJECT,
    "light_qgc": LIGHT_QGC,
}


def encoder_preset(name: str) -> tuple[SAConfig, ...]:
    """The SA layer configs of a named preset (one of PRESETS)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown PointNet++ preset {name!r}; valid: {', '.join(PRESETS)}") from None


def _check_cloud(x: Tensor, name: str) -> None:
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"{name} must be [B, N, 3], got {tuple(x.shape)}")
    if x.shape[1] == 0:
        raise ValueError(f"{name} has no points")


def farthest_point_sample(xyz: Tensor, m: int, start: Tensor | None = None) -> Tensor:
    """Indices [B, m] of iterative farthest point sampling on xyz [B, N, 3], starting at `start` [B] (default 0).

    Each step takes the point farthest (Euclidean) from those already taken; ties go to the lowest index.
    Points at or near the origin are ordinary points (the CUDA kernel of the release skipped them).
    Indices are distinct while m <= N, even with duplicate points. For m > N the N indices of the full
    FPS order are repeated cyclically: out[:, i] = out[:, i % N].
    """
    _check_cloud(xyz, "xyz")
    if m < 1:
        raise ValueError(f"farthest_point_sample: m must be >= 1, got {m}")
    b, n, _ = xyz.shape
    if start is None:
        far = torch.zeros(b, 1, dtype=torch.long, device=xyz.device)
    else:
        if start.shape != (b,):
            raise ValueError(f"start must be [B] = [{b}], got {tuple(start.shape)}")
        if bool((start < 0).any() or (start >= n).any()):
            raise ValueError(f"start indices must lie in [0, {n})")
        far = start.to(device=xyz.device, dtype=torch.long).reshape(b, 1)
    k = min(m, n)
    with torch.no_grad():
        if xyz.device.type == "cpu" and xyz.dtype in _NUMPY_DTYPES:
            out = torch.from_numpy(_fps_numpy(xyz.detach().numpy(), far[:, 0].numpy(), k))
        else:
            out = _fps_torch(xyz.detach(), far, k)
    if m > n:
        out = out.repeat(1, -(-m // n))[:, :m]
    return out


def _fps_torch(xyz: Tensor, far: Tensor, k: int) -> Tensor:
    """The FPS loop in torch (any device): xyz [B, N, 3], first picks far [B, 1] -> [B, k]."""
    b, n, _ = xyz.shape
    pts = xyz.transpose(1, 2).contiguous()  # [B, 3, N]: contiguous rows per coordinate run ~4x faster
    dist = torch.full((b, n), math.inf, dtype=xyz.dtype, device=xyz.device)
    # The loop is launch-bound: reused buffers and one cat at the end save ~30% over fresh tensors per step.
    diff = torch.empty_like(pts)
    d = torch.empty_like(dist)
    picks = []
    for _ in range(k):
        picks.append(far)
        torch.sub(pts, torch.gather(pts, 2, far[:, None, :].expand(b, 3, 1)), out=diff)
        torch.sum(diff.mul_(diff), 1, out=d)
        torch.minimum(dist, d, out=dist)
        # Taken points sit below every untaken one, duplicates at distance 0 included: indices stay distinct.
        dist.scatter_(1, far, -1.0)
        far = dist.argmax(1, keepdim=True)
    return torch.cat(picks, dim=1)


def _fps_numpy(xyz: np.ndarray, far: np.ndarray, k: int) -> np.ndarray:
    """`_fps_torch` in numpy, for CPU tensors: the same operations in the same order, so the same indices.

    The loop is hundreds of tiny steps; numpy's per-call overhead is a few times smaller than torch's
    dispatch, which halves FPS time on a CPU (FPS is about a fifth of a PointNet++ encoder's time).
    """
    b, n, _ = xyz.shape
    pts = np.ascontiguousarray(xyz.transpose(0, 2, 1))
    dist = np.full((b, n), np.inf, dtype=pts.dtype)
    diff, d = np.empty_like(pts), np.empty_like(dist)
    out = np.empty((b, k), dtype=np.int64)
    rows = np.arange(b)
    far = far.astype(np.int64, copy=True)
    for i in range(k):
        out[:, i] = far
        np.subtract(pts, pts[rows, :, far][:, :, None], out=diff)
        np.multiply(diff, diff, out=diff)
        np.sum(diff, axis=1, out=d)
        np.minimum(dist, d, out=dist)
        dist[rows, far] = -1.0
        far = dist.argmax(1)
    return out


def _distance_blocks(xyz: Tensor, centres: Tensor) -> Iterator[tuple[slice, Tensor]]:
    """Squared distances [B, rows, N] between blocks of centres and all points, without gradient."""
    b, n, _ = xyz.shape
    # Shifting to the cloud's mean keeps |c|^2 + |p|^2 - 2 c.p free of cancellation for clouds far from the origin.
    origin = xyz.mean(1, keepdim=True)
    p = xyz - origin
    c = centres - origin
    pp = p.square().sum(-1)[:, None, :]
    pt = p.transpose(1, 2)
    budget = _BALL_CHUNK if xyz.device.type == "cpu" else _BALL_CHUNK_GPU
    rows = max(1, budget // (b * n))
    for s in range(0, c.shape[1], rows):
        cc = c[:, s : s + rows]
        d2 = torch.baddbmm(pp, cc, pt, alpha=-2.0).add_(cc.square().sum(-1, keepdim=True))
        yield slice(s, s + rows), d2


def ball_query(radius: float, nsample: int, xyz: Tensor, centres: Tensor) -> Tensor:
    """Neighbour indices [B, M, nsample]: per centre, the first `nsample` points of xyz within `radius` (m).

    "First" is in index order and "within" is strict (d < radius), as in PointNet++; a ball with fewer points is
    padded with its first index, so a centre that is one of the points always finds itself. A ball with no
    point at all (a centre away from the cloud) gets the nearest point in every slot.
    Distances are computed in blocks of centres, so memory stays bounded for any B * M * N.
    """
    _check_cloud(xyz, "xyz")
    if centres.ndim != 3 or centres.shape[-1] != 3 or centres.shape[0] != xyz.shape[0]:
        raise ValueError(f"centres must be [B, M, 3] with B = {xyz.shape[0]}, got {tuple(centres.shape)}")
    if nsample < 1:
        raise ValueError(f"ball_query: nsample must be >= 1, got {nsample}")
    b, n, _ = xyz.shape
    k = min(nsample, n)
    out = torch.full((b, centres.shape[1], nsample), n, dtype=torch.long, device=xyz.device)
    with torch.no_grad():
        xyz, centres = xyz.detach(), centres.to(xyz).detach()
        order = torch.arange(n, dtype=torch.int32, device=xyz.device)
        r2 = float(radius) ** 2
        for rows, d2 in _distance_blocks(xyz, centres):
            key = torch.where(d2 < r2, order, n)  # out-of-ball points sort after every in-ball index
            out[:, rows, :k] = key.topk(k, dim=-1, largest=False, sorted=True).values
        empty = out[..., 0] == n
        if bool(empty.any()):
            for rows, d2 in _distance_blocks(xyz, centres):
                sel = empty[:, rows]
                if bool(sel.any()):
                    nearest = d2.argmin(-1, keepdim=True)
                    out[:, rows, :1] = torch.where(sel[..., None], nearest, out[:, rows, :1])
        out = torch.where(out == n, out[..., :1], out)
    return out


def group(values: Tensor, idx: Tensor) -> Tensor:
    """Gather per-point values [B, N, *C] at indices idx [B, *S] (into N): -> [B, *S, *C], differentiable in values."""
    if values.shape[0] != idx.shape[0]:
        raise ValueError(f"group: batch sizes differ, values {tuple(values.shape)} vs idx {tuple(idx.shape)}")
    b, n = values.shape[:2]
    offset = torch.arange(b, device=idx.device)[:, None] * n
    flat = (idx.reshape(b, -1) + offset).reshape(-1)
    rows = values.reshape(b * n, -1).index_select(0, flat)
    return rows.reshape(*idx.shape, *values.shape[2:])


def _num_groups(channels: int) -> int:
    # The usual 32 groups, or the largest power of two dividing a narrower width.
    return math.gcd(32, channels)


def _norm(kind: str, channels: int) -> nn.Module:
    if kind == "group":
        return nn.GroupNorm(_num_groups(channels), channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    raise ValueError(f"unknown norm {kind!r}; valid: {', '.join(NORMS)}")


class SetAbstraction(nn.Module):
    """PointNet++ SA layer: FPS centres, ball-query neighbours, shared MLP on [relative xyz, features], max-pool.

    Each MLP block is a 1x1 Conv2d, a norm and a ReLU. `norm="group"` (default) is GroupNorm with statistics per
    cloud (a group of channels over all centres and neighbours): unlike BatchNorm (`norm="batch"`, the release's
    choice) it computes the same function in training and eval mode, does not depend on what else is in the
    batch and works at batch size 1; unlike LayerNorm over each neighbour's channels it keeps the relative
    scale of neighbours, which LayerNorm would largely normalise away in the first layer (3 coordinates in).
    Relative coordinates are divided by the radius when `normalize_xyz` (the release does).
    """

    def __init__(self, config: SAConfig, in_channels: int = 0, norm: str = "group", normalize_xyz: bool = True):
        super().__init__()
        if in_channels < 0:
            raise ValueError(f"in_channels must be >= 0, got {in_channels}")
        self.config = config
        self.in_channels = in_channels
        self.normalize_xyz = normalize_xyz
        layers: list[nn.Module] = []
        width = in_channels + 3
        for out in config.mlp:
            # No conv bias: the norm's shift replaces it.
            layers += [nn.Conv2d(width, out, 1, bias=False), _norm(norm, out), nn.ReLU(inplace=True)]
            width = out
        # max_k relu(h) = relu(max_k h): the last ReLU runs after pooling, on a tensor nsample times smaller.
        self.mlp = nn.Sequential(*layers[:-1])

    @property
    def out_channels(self) -> int:
        """Width of the output features."""
        return self.config.mlp[-1]

    def forward(self, xyz: Tensor, features: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """xyz [B, N, 3], features [B, N, in_channels] -> centres [B, npoint, 3], features [B, npoint, out_channels]."""
        _check_cloud(xyz, "xyz")
        self._check_features(xyz, features)
        cfg = self.config
        idx = farthest_point_sample(xyz, cfg.npoint)
        centres = group(xyz, idx)
        nbr = ball_query(cfg.radius, cfg.nsample, xyz, centres)
        rel = group(xyz, nbr) - centres[:, :, None, :]
        if self.normalize_xyz:
            rel = rel / cfg.radius
        x = rel if features is None else torch.cat([rel, group(features.to(rel), nbr)], dim=-1)
        # Contiguous [B, C, M, K]: on a CPU, 1x1 convs, norms and ReLUs run ~25% faster (forward+backward) than on
        # the channels_last view of [B, M, K, C], whose backward converts layouts again and again.
        y = self.mlp(x.permute(0, 3, 1, 2).contiguous())
        # max() with indices backpropagates by index; amax's backward builds a dense tie mask (~30% slower here).
        pooled = torch.relu(y.max(dim=-1).values)
        return centres, pooled.transpose(1, 2).contiguous()

    def _check_features(self, xyz: Tensor, features: Tensor | None) -> None:
        if features is None:
            if self.in_channels:
                raise ValueError(f"SetAbstraction expects features [B, N, {self.in_channels}], got None")
            return
        if features.shape != (*xyz.shape[:2], self.in_channels):
            raise ValueError(
                f"features must be [B, N, {self.in_channels}] = {(*xyz.shape[:2], self.in_channels)}, "
                f"got {tuple(features.shape)}"
            )


class PointNet2Encoder(nn.Module):
    """Stacked SA layers: a point cloud (and optional per-point features) -> tokens (centres, features) of the last."""

    def __init__(
        self, configs: Sequence[SAConfig], in_channels: int = 0, norm: str = "group", normalize_xyz: bool = True
    ):
        super().__init__()
        self.configs = tuple(configs)
        if not self.configs:
            raise ValueError("PointNet2Encoder needs at least one SAConfig")
        self.in_channels = in_channels
        layers = []
        width = in_channels
        for cfg in self.configs:
            layers.append(SetAbstraction(cfg, width, norm, normalize_xyz))
            width = cfg.mlp[-1]
        self.layers = nn.ModuleList(layers)

    @property
    def out_channels(self) -> int:
        """Width of the token features."""
        return self.configs[-1].mlp[-1]

    @property
    def num_tokens(self) -> int:
        """Number of tokens (centres of the last layer)."""
        return self.configs[-1].npoint

    def forward(self, points: Tensor, features: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """points [B, N, 3] (m), features [B, N, C] -> token centres [B, M, 3], token features [B, M, out_channels]."""
        xyz, feats = points, features
        for layer in self.layers:
            xyz, feats = layer(xyz, feats)
        # There is at least one layer (__init__), and a SetAbstraction always returns features.
        return xyz, cast(Tensor, feats)
