"""Points fixed in the links of a hand, moved to the world as one dense matrix product."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor


class PointLayout(NamedTuple):
    """Points fixed in hand links: link indices [N] (long) and offsets in each link's frame [N, 3] (float64).

    What `HandModel` exposes of its point sets (contact anchors, self-penetration keypoints, fingertips) for
    callers that move them with link frames they already have (`HandModel.transform_points`, `LinkPoints`).
    """

    links: Tensor
    offsets: Tensor


class LinkPoints:
    """N points, each fixed in one of L links; `transform` maps them to the world for a batch of link frames.

    All points go through one GEMM: [3B, 4L] (each link's [R | t] side by side) @ [4L, N] (each point's
    homogeneous coordinates in its link's rows). For hands (L ~ 20) this beats gathering a 3x3 matrix per
    point by several times, forward and backward.
    """

    def __init__(self, link: Tensor, local: Tensor, n_links: int) -> None:
        n = local.shape[0]
        self.link = link
        self.local = local
        self.n_links = n_links
        block = torch.zeros(4 * n_links, n, dtype=local.dtype, device=local.device)
        cols = torch.arange(n, device=local.device)
        for k in range(3):
            block[link * 4 + k, cols] = local[:, k]
        block[link * 4 + 3, cols] = 1.0
        self._block = block
        self._cast: dict[torch.dtype, Tensor] = {}

    def __len__(self) -> int:
        return self.local.shape[0]

    def _block_as(self, dtype: torch.dtype) -> Tensor:
        if dtype not in self._cast:
            self._cast[dtype] = self._block.to(dtype)
        return self._cast[dtype]

    def transform(self, pos: Tensor, rot: Tensor) -> Tensor:
        """World points [B, N, 3] for link positions [B, L, 3] and rotations [B, L, 3, 3]."""
        b = pos.shape[0]
        m = torch.cat([rot, pos[..., None]], dim=-1)  # [B, L, 3, 4]
        m = m.transpose(1, 2).reshape(b * 3, 4 * self.n_links)
        out = m @ self._block_as(pos.dtype)  # [3B, N]
        return out.reshape(b, 3, -1).transpose(1, 2)

    def rotate(self, rot: Tensor, vectors: Tensor) -> Tensor:
        """Rotate per-point link-frame vectors [N, 3] (e.g. normals) to the world: [B, N, 3]."""
        return (rot[:, self.link] @ vectors.to(rot.dtype)[None, :, :, None]).squeeze(-1)
