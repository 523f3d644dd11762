"""The DexGYSGrasp decoder (SceneDiffuser's "UNet" as the release uses it): a pose query token refined by
N blocks of [time-conditioned residual MLP, transformer block (self-attention, cross-attention to context
tokens, GEGLU feed-forward)].

The pose is one query token, as in the release: the 28 numbers are lifted to `width` together, and every
block attends from that single token to the context. Self-attention over one token is then a learned linear
map of it (softmax over one key is 1); it is kept so that a multi-token query (x of shape [B, L, D]) works
unchanged and the parameter layout matches the release.
"""

from __future__ import annotations

import math
from typing import cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding [B, dim] of (possibly fractional) timesteps t [B]: [cos(t f), sin(t f)]."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float64, device=t.device) / half)
    args = t.to(torch.float64)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


def norm_groups(width: int, groups: int = 32) -> int:
    """GroupNorm groups for `width` channels: the release's 32, but at least 8 channels a group.

    On a single token GroupNorm normalises each group of channels; with 2 channels a group (32 groups of a
    width-64 model) each pair collapses to about (-1, 1) and most of the signal is lost.
    """
    g = max(1, min(groups, width // 8))
    while width % g:
        g -= 1
    return g


class TokenGroupNorm(nn.GroupNorm):
    """GroupNorm over the channels of each token of [B, L, C] (the release's GroupNorm on [B, C, L])."""

    def forward(self, x: Tensor) -> Tensor:
        return super().forward(x.transpose(1, 2)).transpose(1, 2)


class TimeResBlock(nn.Module):
    """Residual MLP on each token, with an additive time embedding (none when emb_dim is 0)."""

    def __init__(self, width: int, emb_dim: int, dropout: float = 0.0, groups: int = 32) -> None:
        super().__init__()
        g = norm_groups(width, groups)
        self.in_layers = nn.Sequential(TokenGroupNorm(g, width), nn.SiLU(), nn.Linear(width, width))
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_dim, width)) if emb_dim else None
        self.out_layers = nn.Sequential(
            TokenGroupNorm(g, width), nn.SiLU(), nn.Dropout(dropout), nn.Linear(width, width)
        )

    def time_term(self, emb: Tensor) -> Tensor:
        """The additive time term [B, C] of a time embedding [B, emb_dim]."""
        if self.emb_layers is None:
            raise ValueError("this block has no time input")
        return self.emb_layers(emb)

    def forward(self, x: Tensor, emb: Tensor | None = None, term: Tensor | None = None) -> Tensor:
        """x [B, L, C], emb [B, emb_dim] (or its precomputed `time_term` [B, C]) or None -> [B, L, C]."""
        h = self.in_layers(x)
        if self.emb_layers is not None:
            if term is None:
                if emb is None:
                    raise ValueError("this block is time-conditioned: pass a time embedding")
                term = self.emb_layers(emb)
            h = h + term[:, None, :]
        return x + self.out_layers(h)


class Attention(nn.Module):
    """Multi-head (cross-)attention, bias-free projections as in the release; key padding mask True = ignore."""

    def __init__(
        self, query_dim: int, context_dim: int | None = None, heads: int = 8, dim_head: int = 64, dropout: float = 0.0
    ) -> None:
        super().__init__()
        inner = heads * dim_head
        context_dim = context_dim or query_dim
        self.heads, self.dim_head = heads, dim_head
        self.to_q = nn.Linear(query_dim, inner, bias=False)
        self.to_k = nn.Linear(context_dim, inner, bias=False)
        self.to_v = nn.Linear(context_dim, inner, bias=False)
        self.to_out = nn.Sequential(nn.Linear(inner, query_dim), nn.Dropout(dropout))

    def _heads(self, y: Tensor) -> Tensor:
        return y.reshape(y.shape[0], y.shape[1], self.heads, self.dim_head).transpose(1, 2)

    def project_context(self, context: Tensor) -> tuple[Tensor, Tensor]:
        """Keys and values [B, heads, Lk, dim_head] of a context, to reuse over calls with the same context."""
        return self._heads(self.to_k(context)), self._heads(self.to_v(context))

    def forward(
        self,
        x: Tensor,
        context: Tensor | None = None,
        pad_mask: Tensor | None = None,
        kv: tuple[Tensor, Tensor] | None = None,
    ) -> Tensor:
        """x [B, Lq, Cq], context [B, Lk, Ck] (default x) or its `project_context`, pad_mask [B, Lk] -> [B, Lq, Cq]."""
        b = x.shape[0]
        if context is None and kv is None and pad_mask is None and x.shape[1] == 1 and not torch.is_grad_enabled():
            # Self-attention of one token: softmax over one key is exactly 1, so the output is to_out(value);
            # the query and key projections are skipped. Inference only: in training every parameter takes
            # part, as DDP expects (its gradients there are zero anyway).
            return self.to_out(self.to_v(x))
        q = self._heads(self.to_q(x))
        k, v = kv if kv is not None else self.project_context(x if context is None else context)
        mask = None if pad_mask is None else ~pad_mask.to(torch.bool)[:, None, None, :]
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.to_out(out.transpose(1, 2).reshape(b, x.shape[1], -1))


class GEGLU(nn.Module):
    """x -> a * gelu(g) with [a, g] = Linear(x)."""

    def __init__(self, dim_in: int, dim_out: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dim_in, 2 * dim_out)

    def forward(self, x: Tensor) -> Tensor:
        a, g = self.proj(x).chunk(2, dim=-1)
        return a * F.gelu(g)


class FeedForward(nn.Module):
    """GEGLU feed-forward with `mult` x wider hidden layer and dropout."""

    def __init__(self, dim: int, mult: float = 2.0, dropout: float = 0.0) -> None:
        super().__init__()
        inner = int(dim * mult)
        self.net = nn.Sequential(GEGLU(dim, inner), nn.Dropout(dropout), nn.Linear(inner, dim))

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class TransformerBlock(nn.Module):
    """Pre-norm self-attention, cross-attention to the context, GEGLU feed-forward; each residual."""

    def __init__(
        self, dim: int, context_dim: int, heads: int, dim_head: int, dropout: float = 0.0, ff_mult: float = 2.0
    ) -> None:
        super().__init__()
        self.attn1 = Attention(dim, None, heads, dim_head, dropout)
        self.attn2 = Attention(dim, context_dim, heads, dim_head, dropout)
        self.ff = FeedForward(dim, ff_mult, dropout)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)

    def forward(
        self, x: Tensor, context: Tensor, pad_mask: Tensor | None = None, kv: tuple[Tensor, Tensor] | None = None
    ) -> Tensor:
        """x [B, L, dim], context [B, Lk, context_dim] (or its keys/values `kv`), pad_mask [B, Lk] (True = padding)."""
        x = x + self.attn1(self.norm1(x))
        x = x + self.attn2(self.norm2(x), context, pad_mask, kv)
        return x + self.ff(self.norm3(x))


class ContextTransformer(nn.Module):
    """GroupNorm, projection to heads*dim_head, one TransformerBlock, projection back; residual around all."""

    def __init__(
        self,
        width: int,
        context_dim: int,
        heads: int = 8,
        dim_head: int = 64,
        dropout: float = 0.0,
        ff_mult: float = 2.0,
        groups: int = 32,
    ) -> None:
        super().__init__()
        inner = heads * dim_head
        self.norm = TokenGroupNorm(norm_groups(width, groups), width, eps=1e-6)
        self.proj_in = nn.Linear(width, inner)
        self.block = TransformerBlock(inner, context_dim, heads, dim_head, dropout, ff_mult)
        self.proj_out = nn.Linear(inner, width)

    def forward(
        self, x: Tensor, context: Tensor, pad_mask: Tensor | None = None, kv: tuple[Tensor, Tensor] | None = None
    ) -> Tensor:
        """x [B, L, width] -> [B, L, width]."""
        return x + self.proj_out(self.block(self.proj_in(self.norm(x)), context, pad_mask, kv))


class PoseDecoder(nn.Module):
    """Pose x [B, D] (or tokens [B, L, D]) -> width -> depth x [TimeResBlock, ContextTransformer] -> D.

    With `time=True` (IDGC) a timestep t [B] conditions every residual block through a sinusoidal embedding
    and an MLP of width time_mult*width; with `time=False` (QGC) there is no time input at all.
    """

    def __init__(
        self,
        dim: int,
        context_dim: int,
        width: int = 512,
        depth: int = 4,
        heads: int = 8,
        dim_head: int = 64,
        dropout: float = 0.1,
        resblock_dropout: float = 0.0,
        ff_mult: float = 2.0,
        time: bool = True,
        time_mult: int = 2,
        groups: int = 32,
    ) -> None:
        super().__init__()
        self.dim, self.width, self.time = dim, width, time
        emb_dim = width * time_mult if time else 0
        self.time_embed = (
            nn.Sequential(nn.Linear(width, emb_dim), nn.SiLU(), nn.Linear(emb_dim, emb_dim)) if time else None
        )
        self.in_layer = nn.Linear(dim, width)
        self.res_blocks = nn.ModuleList(TimeResBlock(width, emb_dim, resblock_dropout, groups) for _ in range(depth))
        self.transformers = nn.ModuleList(
            ContextTransformer(width, context_dim, heads, dim_head, dropout, ff_mult, groups) for _ in range(depth)
        )
        self.out_layers = nn.Sequential(
            TokenGroupNorm(norm_groups(width, groups), width), nn.SiLU(), nn.Linear(width, dim)
        )

    @property
    def out_layer(self) -> nn.Linear:
        """The final Linear (QGC zero-initialises it)."""
        return cast(nn.Linear, self.out_layers[-1])

    def context_kv(self, context: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Every block's cross-attention keys and values of `context` [B, Lk, C]: a sampler computes them once
        per condition instead of once per denoising step."""
        return [cast(ContextTransformer, tr).block.attn2.project_context(context) for tr in self.transformers]

    def time_terms(self, t: Tensor, dtype: torch.dtype = torch.float32) -> list[Tensor]:
        """Every residual block's additive time term [B, width] for timesteps t [B]: a sampler computes them once
        for all its timesteps instead of running the time MLPs at every denoising step."""
        if self.time_embed is None:
            raise ValueError("this decoder has no time input")
        emb = self.time_embed(timestep_embedding(t, self.width).to(dtype))
        return [cast(TimeResBlock, res).time_term(emb) for res in self.res_blocks]

    def forward(
        self,
        x: Tensor,
        t: Tensor | None,
        context: Tensor,
        pad_mask: Tensor | None = None,
        kv: list[tuple[Tensor, Tensor]] | None = None,
        terms: list[Tensor] | None = None,
    ) -> Tensor:
        """x [B, D] or [B, L, D]; t [B] (long or float) or None; context [B, Lk, C] (or `kv` = context_kv(context));
        pad_mask [B, Lk]; `terms` = time_terms(t) when precomputed (t is then not used) -> like x."""
        single = x.ndim == 2
        h = self.in_layer(x[:, None] if single else x)
        emb = None
        if self.time_embed is not None and terms is None:
            if t is None:
                raise ValueError("this decoder is time-conditioned: pass t")
            emb = self.time_embed(timestep_embedding(t, self.width).to(h.dtype))
        for k, (res, tr) in enumerate(zip(self.res_blocks, self.transformers)):
            h = res(h, emb, None if terms is None else terms[k])
            h = tr(h, context, pad_mask, None if kv is None else kv[k])
        out = self.out_layers(h)
        return out[:, 0] if single else out
