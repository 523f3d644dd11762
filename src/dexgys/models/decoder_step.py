"""The pose decoder's inference pass for one pose token, as a sampler calls it a hundred times.

`PoseDecoder` works on tokens [B, L, C] so that training and a multi-token query share one code path. A
sampler's pose is one token, and on a CPU `nn.Linear` on [B, 1, C] costs far more than on [B, C] (the 3-D
input goes through `matmul`'s reshapes at every call, and the decoder's 42 small products a step are
dominated by such overhead). `DecoderStep` takes a decoder's weights once per `sample()` call and runs the
same operations, in the same order, on [B, C], without the module tree's call overhead: the result is the
decoder's own to the bit on the CPU (tested), in eval mode only (no dropout), without gradients.
"""

from __future__ import annotations

from typing import cast

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexgys.models.blocks import GEGLU, Attention, ContextTransformer, FeedForward, PoseDecoder, TimeResBlock


def _affine(lin: nn.Linear) -> tuple[Tensor, Tensor | None]:
    """A Linear's weight and bias, detached."""
    return lin.weight.detach(), None if lin.bias is None else lin.bias.detach()


def _apply(w: tuple[Tensor, Tensor | None], x: Tensor) -> Tensor:
    # F.linear on [B, C], not addmm with a pre-transposed weight: that is a little faster but not the same
    # bits (MKL takes another kernel for one row or a narrow output), and the sampler's output must not move.
    return F.linear(x, w[0], w[1])


class _Norm:
    """A GroupNorm or LayerNorm's parameters, applied to [B, C]."""

    def __init__(self, norm: nn.Module) -> None:
        self.group = isinstance(norm, nn.GroupNorm)
        self.shape: tuple[int, ...]
        if isinstance(norm, nn.GroupNorm):
            self.groups, self.shape = norm.num_groups, (norm.num_channels,)
        elif isinstance(norm, nn.LayerNorm):
            self.groups, self.shape = 0, tuple(norm.normalized_shape)
        else:  # the decoder's norms are all one of the two; nothing else has these parameters
            raise TypeError(f"expected a GroupNorm or LayerNorm, got {type(norm).__name__}")
        self.weight = None if norm.weight is None else norm.weight.detach()
        self.bias = None if norm.bias is None else norm.bias.detach()
        self.eps = norm.eps

    def __call__(self, x: Tensor) -> Tensor:
        if self.group:
            return F.group_norm(x, self.groups, self.weight, self.bias, self.eps)
        return F.layer_norm(x, self.shape, self.weight, self.bias, self.eps)


class _Res:
    def __init__(self, res: TimeResBlock) -> None:
        # TimeResBlock's layouts: in_layers (norm, SiLU, Linear), out_layers (norm, SiLU, Dropout, Linear).
        self.norm_in, self.lin_in = _Norm(res.in_layers[0]), _affine(cast(nn.Linear, res.in_layers[2]))
        self.norm_out, self.lin_out = _Norm(res.out_layers[0]), _affine(cast(nn.Linear, res.out_layers[3]))
        self.timed = res.emb_layers is not None

    def __call__(self, x: Tensor, term: Tensor | None) -> Tensor:
        h = _apply(self.lin_in, F.silu(self.norm_in(x)))
        if self.timed:
            if term is None:
                raise ValueError("this block is time-conditioned: pass its time term")
            h = h + term
        return x + _apply(self.lin_out, F.silu(self.norm_out(h)))


class _Cross:
    def __init__(self, attn: Attention) -> None:
        self.q, self.out = _affine(attn.to_q), _affine(cast(nn.Linear, attn.to_out[0]))  # to_out: Linear, Dropout
        self.heads, self.dim_head = attn.heads, attn.dim_head

    def __call__(self, x: Tensor, kv: tuple[Tensor, Tensor], mask: Tensor | None) -> Tensor:
        q = _apply(self.q, x).reshape(x.shape[0], self.heads, 1, self.dim_head)
        out = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=mask)
        return _apply(self.out, out.reshape(x.shape[0], -1))


class _FF:
    def __init__(self, ff: FeedForward) -> None:
        # FeedForward.net: GEGLU, Dropout, Linear.
        self.proj, self.out = _affine(cast(GEGLU, ff.net[0]).proj), _affine(cast(nn.Linear, ff.net[2]))

    def __call__(self, x: Tensor) -> Tensor:
        a, g = _apply(self.proj, x).chunk(2, dim=-1)
        return _apply(self.out, a * F.gelu(g))


class _Transformer:
    def __init__(self, tr: ContextTransformer) -> None:
        blk = tr.block
        self.norm, self.proj_in, self.proj_out = _Norm(tr.norm), _affine(tr.proj_in), _affine(tr.proj_out)
        self.norm1, self.norm2, self.norm3 = _Norm(blk.norm1), _Norm(blk.norm2), _Norm(blk.norm3)
        # Self-attention over the one token: softmax over one key is 1, the output is to_out(to_v(x)).
        self.self_v, self.self_out = _affine(blk.attn1.to_v), _affine(cast(nn.Linear, blk.attn1.to_out[0]))
        self.cross, self.ff = _Cross(blk.attn2), _FF(blk.ff)

    def __call__(self, x: Tensor, kv: tuple[Tensor, Tensor], mask: Tensor | None) -> Tensor:
        y = _apply(self.proj_in, self.norm(x))
        y = y + _apply(self.self_out, _apply(self.self_v, self.norm1(y)))
        y = y + self.cross(self.norm2(y), kv, mask)
        y = y + self.ff(self.norm3(y))
        return x + _apply(self.proj_out, y)


class DecoderStep:
    """`decoder(x, t, context, pad_mask, kv=kv, terms=terms)` for x [B, D]; built once per sampling call.

    Holds the decoder's own weight tensors (in-place updates are seen; a replaced parameter is not: build a
    new one then). The cross-attention keys and values `kv` are the decoder's `context_kv`.
    """

    def __init__(self, decoder: PoseDecoder) -> None:
        if decoder.training:
            raise ValueError("DecoderStep is for inference: put the decoder in eval mode (dropout) first")
        with torch.no_grad():
            self.inp = _affine(decoder.in_layer)
            self.res = [_Res(cast(TimeResBlock, r)) for r in decoder.res_blocks]
            self.transformers = [_Transformer(cast(ContextTransformer, tr)) for tr in decoder.transformers]
            # out_layers: norm, SiLU, Linear.
            self.out_norm, self.out = _Norm(decoder.out_layers[0]), _affine(cast(nn.Linear, decoder.out_layers[2]))
        self.timed = decoder.time_embed is not None

    def __call__(
        self,
        x: Tensor,
        kv: list[tuple[Tensor, Tensor]],
        pad_mask: Tensor | None = None,
        terms: list[Tensor] | None = None,
    ) -> Tensor:
        """x [B, D], every block's keys and values [B, heads, Lk, dim_head], pad_mask [B, Lk] (True = padding),
        the time terms [B, width] of each block (`PoseDecoder.time_terms` at t) when time-conditioned -> [B, D]."""
        if x.ndim != 2:
            raise ValueError(f"DecoderStep takes one pose token per row, x [B, D]; got {tuple(x.shape)}")
        if len(kv) != len(self.transformers):
            raise ValueError(f"kv must hold {len(self.transformers)} blocks' keys and values, got {len(kv)}")
        if self.timed and (terms is None or len(terms) != len(self.res)):
            raise ValueError(f"this decoder is time-conditioned: pass {len(self.res)} time terms")
        mask = None if pad_mask is None else ~pad_mask.to(torch.bool)[:, None, None, :]
        h = _apply(self.inp, x)
        for k, (res, tr) in enumerate(zip(self.res, self.transformers)):
            h = res(h, None if terms is None else terms[k])
            h = tr(h, kv[k], mask)
        return _apply(self.out, F.silu(self.out_norm(h)))
