"""IDGC: loss terms and gradients, seeded sampling, checkpoints, float64, and overfitting four grasps."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.models.idgc import IDGC, Condition, IDGCConfig, idgc_preset
from dexgys.objects import make_object

SMALL = dict(width=64, depth=1, heads=2, dim_head=32, dropout=0.0, object_encoder="light_qgc", hand_points=128)
SENTENCES = [
    "hold the mug by its handle with the whole hand",
    "pinch the rim of the mug with thumb and index finger",
    "grip the knife handle firmly",
    "press the index finger on the back of the blade",
]


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


@pytest.fixture(scope="module")
def clouds() -> list[torch.Tensor]:
    return [torch.as_tensor(make_object(c, 0).sample_points(512, seed=0)[0]) for c in ("mug", "knife")]


def _grasps(hand, n: int = 4) -> torch.Tensor:
    """n seeded grasps free of self-penetration (half-closed random fingers, random root)."""
    cand = hand.random_pose(64, torch.Generator().manual_seed(0))
    cand[:, 6:] *= 0.5
    free = cand[hand.self_penetration(cand) == 0]
    assert len(free) >= n
    return free[:n]


def _batch(hand, clouds, b: int = 4) -> dict:
    return {
        "points": torch.stack([clouds[i * 2 // b] for i in range(b)]),
        "guidance": SENTENCES[:b],
        "pose": _grasps(hand, b),
    }


def _model(hand, seed: int = 0, **kw) -> IDGC:
    torch.manual_seed(seed)
    return IDGC(IDGCConfig(**{**SMALL, **kw}), hand)


def test_condition_and_denoise_shapes(hand, clouds) -> None:
    model = _model(hand)
    b = _batch(hand, clouds, 2)
    cond = model.encode_condition(b["points"], b["guidance"])
    m = model.object_encoder.num_tokens
    assert cond.object_tokens.shape == (2, m, model.object_encoder.out_channels)
    assert cond.tokens.shape[1] == m + cond.text_tokens.shape[1]
    assert not cond.pad_mask[:, :m].any() and cond.pad_mask[:, m:].any()  # the shorter sentence is padded
    rep = cond.repeat(3)
    assert isinstance(rep, Condition) and rep.tokens.shape[0] == 6 and torch.equal(rep.tokens[3], cond.tokens[1])
    x = torch.randn(2, model.codec.dim)
    assert model.denoise(x, torch.tensor([3, 70]), cond).shape == x.shape
    with pytest.raises(ValueError):
        model.encode_condition(b["points"], b["guidance"][:1])


def test_loss_backward_reaches_every_parameter(hand, clouds) -> None:
    model = _model(hand)
    out = model.loss(_batch(hand, clouds, 2), torch.Generator().manual_seed(0))
    assert set(out) == {"loss", "para", "chamfer", "self_pen"}
    cfg = model.cfg
    assert torch.allclose(
        out["loss"], cfg.w_para * out["para"] + cfg.w_chamfer * out["chamfer"] + cfg.w_self_pen * out["self_pen"]
    )
    out["loss"].backward()
    params = dict(model.named_parameters())
    assert not any("backbone" in k for k in params)  # the frozen text transformer is not ours to train
    for name, p in params.items():
        assert p.grad is not None, name
        # Self-attention over the single pose token: softmax over one key is 1, so its q/k get no gradient
        # (as in the release) but rounding noise; every other parameter must get a real one.
        if ".attn1.to_q." in name or ".attn1.to_k." in name:
            assert p.grad.abs().max() < 1e-6, name
        else:
            assert p.grad.abs().max() > 1e-6, name


def test_loss_is_seeded_and_object_penetration_is_optional(hand, clouds) -> None:
    model = _model(hand)
    b = _batch(hand, clouds, 2)
    a = model.loss(b, torch.Generator().manual_seed(1))["loss"]
    assert torch.equal(a, model.loss(b, torch.Generator().manual_seed(1))["loss"])
    assert not torch.equal(a, model.loss(b, torch.Generator().manual_seed(2))["loss"])
    pen = _model(hand, w_obj_pen=100.0).loss(b, torch.Generator().manual_seed(1))
    assert "obj_pen" in pen and pen["obj_pen"] >= 0


def test_sampling_shapes_seeds_and_mode(hand, clouds) -> None:
    model = _model(hand, dropout=0.1)
    b = _batch(hand, clouds, 2)
    model.train()
    ddim = model.sample(
        b["points"], b["guidance"], n=3, sampler="ddim", steps=4, generator=torch.Generator().manual_seed(0)
    )
    assert ddim.shape == (2, 3, 6 + hand.dof) and model.training
    again = model.sample(
        b["points"], b["guidance"], n=3, sampler="ddim", steps=4, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(ddim, again)
    ddpm = model.sample(b["points"][:1], b["guidance"][:1], n=2, generator=torch.Generator().manual_seed(0))
    assert ddpm.shape == (1, 2, 6 + hand.dof) and torch.isfinite(ddpm).all()
    assert not torch.equal(ddpm[0, 0], ddpm[0, 1])  # each of the n samples has its own noise
    with pytest.raises(ValueError):
        model.sample(b["points"], b["guidance"], sampler="euler")
    # Samples are ordinary tensors (the loop runs in inference mode), and training goes on after sampling
    # (the sentences' cached text features were made outside it).
    assert not ddim.is_inference()
    ddim[:, :, 0] += 1.0
    model.loss(b)["loss"].backward()


def test_cached_context_keys_match_per_step_projection(hand, clouds) -> None:
    model = _model(hand).eval()
    b = _batch(hand, clouds, 2)
    once = model.encode_condition(b["points"], b["guidance"])
    cond = once.repeat(3)
    kv = [
        (k.repeat_interleave(3, dim=0), v.repeat_interleave(3, dim=0)) for k, v in model.decoder.context_kv(once.tokens)
    ]
    x, t = torch.randn(6, model.codec.dim), torch.tensor([0, 5, 17, 40, 80, 99])
    with torch.no_grad():
        ref = model.denoise(x, t, cond)
        cached = model.decoder(x, t, cond.tokens, cond.pad_mask, kv=kv)
    assert torch.allclose(ref, cached, atol=1e-6)


def test_config_round_trip_rebuilds_the_model(hand, clouds) -> None:
    model = _model(hand, 1).eval()
    again = IDGC.from_config_dict(model.config_dict(), hand).eval()
    again.load_state_dict(model.state_dict())
    b = _batch(hand, clouds, 2)
    g = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    assert torch.equal(
        model.sample(b["points"], b["guidance"], sampler="ddim", steps=2, generator=g()),
        again.sample(b["points"], b["guidance"], sampler="ddim", steps=2, generator=g()),
    )
    assert idgc_preset("official") == IDGCConfig() and idgc_preset("cpu").width == 256
    with pytest.raises(ValueError):
        IDGCConfig.from_dict({"depht": 2})
    with pytest.raises(ValueError):
        IDGC(IDGCConfig(hand="allegro", **SMALL), hand)


def test_float64(hand, clouds) -> None:
    hand64 = load_hand("shadow", dtype=torch.float64)
    torch.manual_seed(0)
    model = IDGC(IDGCConfig(**SMALL), hand64).double()
    b = {k: (v.double() if torch.is_tensor(v) else v) for k, v in _batch(hand64, clouds, 2).items()}
    out = model.loss(b, torch.Generator().manual_seed(0))
    assert out["loss"].dtype == torch.float64 and torch.isfinite(out["loss"])
    out["loss"].backward()
    s = model.sample(b["points"], b["guidance"], sampler="ddim", steps=2, generator=torch.Generator().manual_seed(0))
    assert s.dtype == torch.float64


@pytest.mark.slow
def test_overfits_four_grasps(hand, clouds) -> None:
    """4 grasps on 2 objects, one sentence each: the loss falls to ~0 and DDIM samples land on their own grasp.

    The chamfer weight is 0.1 here, not the release's 1: memorising single grasps, the summed chamfer (which
    dominates the loss early on) traps some rotations in a hand-flipped local minimum that the pose MSE
    cannot pull out of within a few hundred steps.
    """
    torch.manual_seed(0)
    model = IDGC(
        IDGCConfig(
            width=128,
            depth=2,
            heads=4,
            dim_head=32,
            dropout=0.0,
            object_encoder="light_object",
            hand_points=256,
            w_chamfer=0.1,
        ),
        hand,
    )
    batch = _batch(hand, clouds, 4)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(1)
    first = None
    for _ in range(150):
        out = model.loss(batch, gen)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        first = first if first is not None else out["loss"].item()
    with torch.no_grad():
        final = torch.stack([model.loss(batch, gen)["loss"] for _ in range(4)]).mean().item()
    assert final < 0.01 * first
    samples = model.sample(
        batch["points"], batch["guidance"], n=3, sampler="ddim", steps=5, generator=torch.Generator().manual_seed(2)
    )
    x, x0 = model.codec.encode(samples), model.codec.encode(batch["pose"])
    rms = (x - x0[:, None]).norm(dim=-1) / x0.shape[-1] ** 0.5  # [4 grasps, 3 samples], normalised units
    assert rms.max() < 0.06, rms
    nearest = torch.cdist(x.reshape(-1, x.shape[-1]), x0).argmin(1).reshape(4, 3)
    assert torch.equal(nearest, torch.arange(4)[:, None].expand(4, 3))


def test_condition_dropout_replaces_sentences_with_the_null_one(hand, clouds, monkeypatch) -> None:
    """cond_dropout: a seeded share of the training sentences becomes the empty (unconditional) one."""
    from dexgys.models import idgc as idgc_module

    seen: list[list[str]] = []
    model = _model(hand, cond_dropout=0.5)
    orig = model.encode_condition

    def spy(points, sentences):
        seen.append(list(sentences))
        return orig(points, sentences)

    monkeypatch.setattr(model, "encode_condition", spy)
    b = _batch(hand, clouds)
    for _ in range(8):
        model.loss(b, torch.Generator().manual_seed(len(seen)))
    flat = [s for batch in seen for s in batch]
    assert idgc_module.NULL_TEXT in flat and any(s in SENTENCES for s in flat)
    assert all(s in SENTENCES or s == idgc_module.NULL_TEXT for s in flat)
    again: list[list[str]] = []
    monkeypatch.setattr(model, "encode_condition", lambda p, s: again.append(list(s)) or orig(p, s))
    for k in range(8):
        model.loss(b, torch.Generator().manual_seed(k))
    assert again == seen  # the dropout is part of the seeded draw
    plain = _model(hand)  # 0: no draw, the sentences as given
    plain.encode_condition = lambda p, s: again.append(list(s)) or IDGC.encode_condition(plain, p, s)
    plain.loss(b, torch.Generator().manual_seed(0))
    assert again[-1] == SENTENCES


def test_guidance_scale_one_is_the_plain_sampler_and_others_extrapolate(hand, clouds) -> None:
    model = _model(hand).eval()
    pts = torch.stack(clouds)
    kw = dict(n=3, sampler="ddim", steps=4, eta=0.0)
    a = model.sample(pts, SENTENCES[:2], generator=torch.Generator().manual_seed(0), **kw)
    b = model.sample(pts, SENTENCES[:2], generator=torch.Generator().manual_seed(0), guidance_scale=1.0, **kw)
    assert torch.equal(a, b)
    # Scale 0 is the unconditional model: the sentences' grasps are those of the empty sentence, same noise.
    z = model.sample(pts, SENTENCES[:2], generator=torch.Generator().manual_seed(0), guidance_scale=0.0, **kw)
    null = model.sample(pts, ["", ""], generator=torch.Generator().manual_seed(0), **kw)
    torch.testing.assert_close(z, null, rtol=1e-4, atol=1e-5)
    g = model.sample(pts, SENTENCES[:2], generator=torch.Generator().manual_seed(0), guidance_scale=3.0, **kw)
    assert g.shape == a.shape and not torch.allclose(g, a)
