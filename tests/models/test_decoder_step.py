"""The decoder's one-token inference pass gives the decoder's own output, bit for bit."""

from __future__ import annotations

import pytest
import torch

from dexgys.models.blocks import PoseDecoder
from dexgys.models.decoder_step import DecoderStep


def _randn(*shape: int, seed: int = 0, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=dtype)


def _decoder(time: bool = True, dtype: torch.dtype = torch.float32) -> PoseDecoder:
    torch.manual_seed(0)
    dec = PoseDecoder(dim=10, context_dim=24, width=32, depth=2, heads=2, dim_head=16, dropout=0.1, time=time)
    for p in dec.parameters():  # non-zero biases and norm affines, so that every term is exercised
        p.data.add_(0.1 * torch.randn(p.shape))
    return dec.to(dtype).eval()


@pytest.mark.parametrize("batch", [1, 6, 64])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_time_conditioned_step_is_the_decoder_bit_for_bit(batch: int, dtype: torch.dtype) -> None:
    dec = _decoder(dtype=dtype)
    x, ctx = _randn(batch, 10, dtype=dtype), _randn(batch, 7, 24, seed=1, dtype=dtype)
    pad = torch.zeros(batch, 7, dtype=torch.bool)
    pad[:, 5:] = True
    pad[0, 2:] = True
    t = torch.arange(batch) % 100
    with torch.no_grad():
        terms = [term[t] for term in dec.time_terms(torch.arange(100), dtype)]
        kv = dec.context_kv(ctx)
        # What the sampler called before: the decoder with the same precomputed keys and time terms.
        want = dec(x, None, ctx, pad, kv=kv, terms=terms)
        got = DecoderStep(dec)(x, kv, pad, terms)
        # The time MLP on B rows instead of all 100 timesteps rounds differently: close, not equal.
        assert torch.allclose(got, dec(x, t, ctx, pad), atol=1e-5)
    assert got.dtype == dtype and got.shape == (batch, 10)
    assert torch.equal(got, want)


def test_untimed_step_without_padding_is_the_decoder() -> None:
    dec = _decoder(time=False)
    x, ctx = _randn(5, 10), _randn(5, 9, 24, seed=2)
    with torch.inference_mode():
        assert torch.equal(DecoderStep(dec)(x, dec.context_kv(ctx)), dec(x, None, ctx))


def test_step_follows_the_decoders_weights_in_place() -> None:
    # It holds the decoder's own tensors, not copies: an in-place update (an optimiser step) is seen.
    dec = _decoder()
    step = DecoderStep(dec)
    x, ctx = _randn(3, 10), _randn(3, 4, 24, seed=3)
    with torch.no_grad():
        terms = [term[:3] for term in dec.time_terms(torch.arange(100))]
        kv = dec.context_kv(ctx)
        before = step(x, kv, None, terms)
        dec.in_layer.bias.add_(1.0)
        assert not torch.equal(step(x, kv, None, terms), before)
        assert torch.equal(step(x, kv, None, terms), dec(x, None, ctx, kv=kv, terms=terms))


def test_step_checks_its_inputs() -> None:
    dec = _decoder()
    with pytest.raises(ValueError, match="eval mode"):
        DecoderStep(dec.train())
    dec.eval()
    step = DecoderStep(dec)
    ctx = _randn(2, 4, 24)
    kv = dec.context_kv(ctx)
    terms = [term[:2] for term in dec.time_terms(torch.arange(100))]
    with pytest.raises(ValueError, match=r"x \[B, D\]"):
        step(_randn(2, 1, 10), kv, None, terms)
    with pytest.raises(ValueError, match="2 blocks"):
        step(_randn(2, 10), kv[:1], None, terms)
    with pytest.raises(ValueError, match="time terms"):
        step(_randn(2, 10), kv, None, None)
