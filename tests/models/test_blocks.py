"""The pose decoder's blocks: the inference shortcuts give exactly what the full computation gives."""

from __future__ import annotations

import pytest
import torch

from dexgys.models.blocks import Attention, PoseDecoder, TimeResBlock, norm_groups, timestep_embedding


def _randn(*shape: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))


def test_one_token_self_attention_shortcut_is_exact() -> None:
    torch.manual_seed(0)
    attn = Attention(32, None, heads=4, dim_head=8)
    x = _randn(5, 1, 32)
    full = attn(x)  # gradients on: the full softmax attention
    assert full.requires_grad
    with torch.no_grad():
        short = attn(x)
        assert torch.equal(short, full.detach())
        assert torch.equal(short, attn.to_out(attn.to_v(x)))
        # Several tokens, or a context, still attend for real.
        xs = _randn(5, 3, 32, seed=1)
        assert not torch.allclose(attn(xs), attn.to_out(attn.to_v(xs)))


def test_training_uses_every_attention_parameter() -> None:
    # DDP needs a gradient for every parameter: no shortcut while gradients are taken.
    torch.manual_seed(0)
    attn = Attention(16, None, heads=2, dim_head=8)
    attn(_randn(3, 1, 16)).sum().backward()
    assert all(p.grad is not None for p in attn.parameters())


def _decoder() -> PoseDecoder:
    torch.manual_seed(0)
    return PoseDecoder(dim=10, context_dim=24, width=32, depth=2, heads=2, dim_head=16, dropout=0.0).eval()


def test_precomputed_time_terms_and_keys_give_the_same_output() -> None:
    dec = _decoder()
    x, ctx = _randn(6, 10), _randn(6, 7, 24, seed=1)
    pad = torch.zeros(6, 7, dtype=torch.bool)
    pad[:, 5:] = True
    t = torch.tensor([0, 3, 3, 99, 50, 7])
    with torch.no_grad():
        plain = dec(x, t, ctx, pad)
        table = dec.time_terms(torch.arange(100))
        assert len(table) == 2 and table[0].shape == (100, 32)
        fast = dec(x, None, ctx, pad, kv=dec.context_kv(ctx), terms=[term[t] for term in table])
        assert torch.equal(fast, plain)
        # The terms are what the time MLPs give for t (t is not used when they are passed).
        emb = dec.time_embed(timestep_embedding(t, dec.width).float())
        assert torch.allclose(table[1][t], dec.res_blocks[1].time_term(emb))


def test_time_inputs_are_checked() -> None:
    dec = _decoder()
    with pytest.raises(ValueError, match="pass t"):
        dec(_randn(2, 10), None, _randn(2, 3, 24))
    untimed = PoseDecoder(dim=10, context_dim=24, width=32, depth=1, heads=2, dim_head=16, time=False)
    with pytest.raises(ValueError, match="no time input"):
        untimed.time_terms(torch.arange(3))
    with pytest.raises(ValueError, match="no time input"):
        TimeResBlock(32, 0).time_term(_randn(2, 8))
    with pytest.raises(ValueError, match="time-conditioned"):
        TimeResBlock(32, 8)(_randn(2, 1, 32))


def test_norm_groups_keep_eight_channels_a_group() -> None:
    assert norm_groups(512) == 32 and norm_groups(64) == 8 and norm_groups(24) == 3 and norm_groups(4) == 1
