"""The model shipped in dexgys/pretrained/shadow: it loads, is within the size budget, documents itself, and
generates seeded, finite grasps within the joint limits."""

from __future__ import annotations

import json

import pytest
import torch

from dexgys.inference.generator import PRETRAINED_DIR

TEXT = "To use a mug, wrap around the handle with your forefinger, middle finger and thumb."


def test_folder_is_complete_and_small():
    doc = json.loads((PRETRAINED_DIR / "model.json").read_text())
    assert doc["hand"] == "shadow" and doc.get("qgc") is not None
    files = [p for p in PRETRAINED_DIR.iterdir() if p.is_file()]
    assert sum(p.stat().st_size for p in files) <= 50e6
    card = (PRETRAINED_DIR / "MODEL_CARD.md").read_text()
    for needed in ("cpu_default", "datasets/shadow-default", "Test metrics", "dexgys evaluate-model"):
        assert needed in card


def test_trained_on_the_shipped_default_dataset():
    from pathlib import Path

    doc = json.loads((PRETRAINED_DIR / "model.json").read_text())
    data = doc["training"]["data"]
    assert data["root"] == "datasets/shadow-default"  # stored relative to the repository, not one machine's path
    train = json.loads((Path(__file__).parents[2] / "datasets" / "shadow-default" / "train.json").read_text())
    split = doc["training"]["split"]
    assert split["train_records"] + split["val_records"] == len(train)  # every training record, test never
    assert {r["obj_id"] for r in train} >= set(split["val_objects"])


@pytest.fixture(scope="module")
def gen():
    pytest.importorskip("dexgys.models.text")
    from dexgys import Generator

    return Generator.from_pretrained()


def test_generates_seeded_grasps_within_limits(gen):
    a = gen.generate("mug", TEXT, n=3, seed=7)
    b = gen.generate("mug", TEXT, n=3, seed=7)
    assert a.poses.shape == (3, 6 + gen.hand.dof) and torch.isfinite(a.poses).all()
    assert torch.equal(a.poses, b.poses)
    lo, hi = (x.cpu() for x in gen.hand.joint_limits)
    q = a.poses[:, 6:]
    assert bool(((q >= lo - 1e-3) & (q <= hi + 1e-3)).all())
    # The palm is near the object (the model learnt grasps, not noise): within 20 cm of its centre.
    assert float(a.poses[:, :3].norm(dim=1).max()) < 0.2


def test_sampler_step_is_the_shipped_decoder_bit_for_bit(gen):
    """DecoderStep on the shipped IDGC's sizes and a real condition: the decoder's own output, to the bit."""
    from dexgys.models.decoder_step import DecoderStep

    idgc = gen.idgc.eval()
    _, pts, _ = gen.object_points("mug", seed=0)
    with torch.no_grad():
        cond = idgc.encode_condition(pts[None].to(gen.device), [TEXT]).repeat(8)
        dec = idgc.decoder
        kv = dec.context_kv(cond.tokens)
        x = torch.randn(8, idgc.codec.dim, generator=torch.Generator().manual_seed(0)).to(cond.tokens)
        t = torch.tensor([99, 80, 60, 40, 20, 10, 1, 0])
        terms = [term[t] for term in dec.time_terms(torch.arange(idgc.diffusion.steps), cond.tokens.dtype)]
        want = dec(x, None, cond.tokens, cond.pad_mask, kv=kv, terms=terms)
        assert torch.equal(DecoderStep(dec)(x, kv, cond.pad_mask, terms), want)
