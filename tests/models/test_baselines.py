"""The baselines (GraspCVAE, GraspTTA, SceneDiffuser, DGTR, IDGC + TTA): overfitting, TTA, DGTR's matcher."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.models.registry import ModelKindError, kinds, model_kind
from dexgys.objects import make_object

pytest.importorskip("dexgys.models.text")

ENC = dict(object_encoder="light_qgc", text_dim=32, text_max_tokens=16, hand_points=32)
TINY = dict(width=32, depth=1, heads=2, dim_head=16, dropout=0.0)
TABLES = {
    "graspcvae": dict(ENC, latent=8, encoder_sizes=[64], decoder_sizes=[128, 64]),
    "grasptta": dict(
        ENC, latent=8, encoder_sizes=[64], decoder_sizes=[128, 64], contact_points=64, contact_width=32, tta_steps=5
    ),
    "scenediffuser": dict(ENC, **TINY, steps=10),
    "dgtr": dict(ENC, **TINY, queries=2),
    "idgc_tta": dict(ENC, **TINY, steps=10, contact_points=64, contact_width=32, tta_steps=5),
}
SENTENCES = ["hold the mug by its handle", "pinch the rim", "wrap the body", "press the top"]


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


@pytest.fixture(scope="module")
def batch(hand) -> dict:
    pts, _, _ = make_object("mug", 0).sample_points(64, seed=0)
    g = torch.Generator().manual_seed(0)
    pose = hand.random_pose(4, g)
    pose[:, :3] *= 0.5
    cloud = torch.as_tensor(pts)[None].expand(4, -1, -1).clone()
    # DGTR: condition i's target set is grasps i and i + 1 (one group per condition).
    sets = torch.stack([pose[[i, (i + 1) % 4]] for i in range(4)])
    return {
        "points": cloud,
        "pose": pose,
        "guidance": SENTENCES,
        "targets": sets,
        "target_mask": torch.ones(4, 2, dtype=torch.bool),
        "group": torch.arange(4),
    }


def _model(kind: str, hand, **kw):
    """A seeded tiny model of `kind`; keys of `kw` its config does not have are left out."""
    from dataclasses import fields

    known = {f.name for f in fields(model_kind(kind).load("config_cls"))}
    torch.manual_seed(0)
    return model_kind(kind).build({**TABLES[kind], **{k: v for k, v in kw.items() if k in known}}, hand)


def _fit(model, batch: dict, steps: int, lr: float = 3e-3) -> tuple[float, float]:
    """(first, last) loss of `steps` Adam steps on one batch with the same seeded noise every step."""
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=lr)
    model.train()
    losses = []
    for _ in range(steps):
        out = model.loss(batch, torch.Generator().manual_seed(0))
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(float(out["loss"].detach()))
    return losses[0], losses[-1]


def test_registry_names_every_baseline() -> None:
    assert set(kinds("idgc")) == {"idgc", "graspcvae", "grasptta", "idgc_tta", "scenediffuser", "dgtr"}
    assert kinds("qgc") == ["qgc"]
    with pytest.raises(ModelKindError, match="not a qgc one"):
        model_kind("graspcvae", "qgc")
    with pytest.raises(ModelKindError, match="unknown model kind"):
        model_kind("graspvae")


@pytest.mark.parametrize("kind", sorted(TABLES))
def test_baseline_overfits_a_handful_of_grasps(kind, hand, batch) -> None:
    # No object penetration or contact terms: what is left is fitting the four grasps.
    model = _model(kind, hand, w_obj_pen=0.0, w_cmap=0.0, w_self_pen=0.0)
    first, last = _fit(model, batch, 30)
    assert last < 0.25 * first, (first, last)
    out = model.sample(batch["points"][:2], SENTENCES[:2], n=3, generator=torch.Generator().manual_seed(1))
    assert out.shape == (2, 3, 6 + hand.dof) and torch.isfinite(out).all()


def test_graspcvae_samples_the_grasp_it_overfitted(hand, batch) -> None:
    model = _model("graspcvae", hand, w_obj_pen=0.0, w_cmap=0.0, w_self_pen=0.0)
    x = model.codec.encode(batch["pose"])
    before = model.sample(batch["points"], SENTENCES, generator=torch.Generator().manual_seed(1)).squeeze(1)
    _fit(model, batch, 40)
    after = model.sample(batch["points"], SENTENCES, generator=torch.Generator().manual_seed(1)).squeeze(1)
    err = lambda p: float((model.codec.encode(p) - x).square().mean())  # noqa: E731
    assert err(after) < 0.2 * err(before)


def test_sampling_is_seeded(hand, batch) -> None:
    for kind in ("graspcvae", "scenediffuser", "dgtr"):
        model = _model(kind, hand)
        a = model.sample(batch["points"][:1], SENTENCES[:1], n=2, generator=torch.Generator().manual_seed(3))
        b = model.sample(batch["points"][:1], SENTENCES[:1], n=2, generator=torch.Generator().manual_seed(3))
        assert torch.equal(a, b), kind


def test_grasptta_adaptation_lowers_its_contact_loss(hand, batch) -> None:
    model = _model("grasptta", hand).eval()
    pose, points = batch["pose"][:2], batch["points"][:2]
    before = model.objective(model.codec.encode(pose), points)
    adapted = model.adapt(pose, points, steps=20)
    after = model.objective(model.codec.encode(adapted), points)
    # the adaptation's objective: contact consistency with ContactNet's map + contact + penetration
    assert float(after["loss"].sum()) < 0.9 * float(before["loss"].sum())
    assert float(after["consistency"].sum()) < float(before["consistency"].sum())
    # sample() adapts the base's grasps; adapt=False returns them as the base drew them
    raw = model.sample(points, SENTENCES[:2], generator=torch.Generator().manual_seed(1), adapt=False)
    base = model.base.sample(points, SENTENCES[:2], generator=torch.Generator().manual_seed(1))
    assert torch.equal(raw, base)


def test_dgtr_matcher_assigns_a_permuted_set_back(hand) -> None:
    model = _model("dgtr", hand, queries=6)
    g = torch.Generator().manual_seed(0)
    targets = model.codec.encode(hand.random_pose(6, g))
    perm = torch.randperm(6, generator=g)
    preds = targets[perm]  # query q predicts target perm[q]
    assign = model.match(preds[None], targets[None], torch.ones(1, 6, dtype=torch.bool))[0]
    assert torch.equal(assign, perm)
    # fewer targets than queries: with fill_targets every query gets one (each target twice here), padding never
    mask = torch.tensor([[True, True, False, True, False, False]])
    assign = model.match(preds[None], targets[None], mask)[0]
    assert sorted(assign.tolist()) == [0, 0, 1, 1, 3, 3]
    model.cfg.fill_targets = False  # the release's matching: each target once, the other queries unmatched
    assign = model.match(preds[None], targets[None], mask)[0]
    assert sorted(assign[assign >= 0].tolist()) == [0, 1, 3] and int((assign < 0).sum()) == 3


def test_dgtr_static_matching_reuses_the_dynamic_assignment(hand, batch) -> None:
    model = _model("dgtr", hand, groups=4, static_after=2, pen_after=3)
    model.train()
    for _ in range(2):
        model.loss(batch)
    stored = model.assignment.clone()
    assert (stored >= 0).all()
    with torch.no_grad():
        model.query.add_(torch.randn_like(model.query))  # a dynamic match would now differ; the static one stays
    out = model.loss(batch)
    assert torch.equal(model.assignment, stored) and "obj_pen" not in out
    assert "obj_pen" in model.loss(batch) and int(model.steps_done) == 4
