"""QGC: identity at initialisation, loss terms, learning to remove penetration, determinism, float64."""

from __future__ import annotations

import pytest
import torch

from dexgys.hands import load_hand
from dexgys.models.qgc import OFFSET_SCALE, QGC, QGCConfig, hand_object_features, qgc_preset
from dexgys.objects import make_object

SMALL = dict(
    width=64,
    depth=1,
    heads=2,
    dim_head=32,
    dropout=0.0,
    object_encoder="light_qgc",
    hand_encoder="light_qgc",
    hand_points=256,
)


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


@pytest.fixture(scope="module")
def cloud() -> torch.Tensor:
    pts, _, _ = make_object("mug", 0).sample_points(512, seed=0)
    return torch.as_tensor(pts)


def _model(hand, seed: int = 0, **kw) -> QGC:
    torch.manual_seed(seed)
    return QGC(QGCConfig(**{**SMALL, **kw}), hand)


def _batch(hand, cloud, b: int = 2) -> dict:
    g = torch.Generator().manual_seed(0)
    target = hand.random_pose(b, g)
    coarse = target.clone()
    coarse[:, :3] += 0.01 * torch.randn(b, 3, generator=g)
    coarse[:, 6:] = hand.clamp_joints(coarse[:, 6:] + 0.1 * torch.randn(b, hand.dof, generator=g))
    return {"coarse": coarse, "pose": target, "points": cloud.expand(b, -1, -1).clone()}


def test_untrained_qgc_is_the_identity(hand, cloud) -> None:
    model = _model(hand)
    batch = _batch(hand, cloud, 3)
    out = model(batch["coarse"], batch["points"])
    assert out.shape == batch["coarse"].shape
    assert torch.allclose(model.codec.encode(out), model.codec.encode(batch["coarse"]), atol=1e-5)
    assert torch.allclose(hand.surface_points(out, 128), hand.surface_points(batch["coarse"], 128), atol=1e-5)


def test_loss_terms_and_gradients(hand, cloud) -> None:
    model = _model(hand)
    out = model.loss(_batch(hand, cloud))
    assert set(out) == {"loss", "para", "chamfer", "obj_pen", "self_pen", "cmap"}
    cfg = model.cfg
    total = (
        cfg.w_para * out["para"]
        + cfg.w_chamfer * out["chamfer"]
        + cfg.w_obj_pen * out["obj_pen"]
        + cfg.w_self_pen * out["self_pen"]
        + cfg.w_cmap * out["cmap"]
    )
    assert torch.allclose(out["loss"], total)
    out["loss"].backward()
    # With a zero output layer only that layer gets a gradient on the first step; it must get one.
    assert model.decoder.out_layer.weight.grad.abs().sum() > 0


def test_residual_term_pulls_towards_the_coarse_grasp(hand, cloud) -> None:
    """w_residual adds the mean squared normalised residual: 0 for the identity, b^2 for a constant output b."""
    batch = _batch(hand, cloud)
    assert "residual" not in _model(hand).loss(batch)  # the release's loss has no such term
    model = _model(hand, w_residual=5.0)
    out = model.loss(batch)
    assert out["residual"].item() == pytest.approx(0.0, abs=1e-12)
    with torch.no_grad():
        model.decoder.out_layer.bias.fill_(0.1)
    out = model.loss(batch)
    assert out["residual"].item() == pytest.approx(0.01, rel=1e-4)
    cfg = model.cfg
    total = (
        cfg.w_para * out["para"]
        + cfg.w_chamfer * out["chamfer"]
        + cfg.w_obj_pen * out["obj_pen"]
        + cfg.w_self_pen * out["self_pen"]
        + cfg.w_cmap * out["cmap"]
        + 5.0 * out["residual"]
    )
    assert torch.allclose(out["loss"], total)


def test_step_scales_the_residual_in_the_normalised_space(hand, cloud) -> None:
    """step 1 is the plain forward pass, 0 the coarse grasp, 0.5 the midpoint of the two normalised poses."""
    model = _model(hand).eval()
    with torch.no_grad():
        model.decoder.out_layer.bias.normal_(0.0, 0.1, generator=torch.Generator().manual_seed(1))
    batch = _batch(hand, cloud)
    coarse, pts, enc = batch["coarse"], batch["points"], model.codec.encode
    with torch.no_grad():
        full, none, half = model(coarse, pts), model(coarse, pts, step=0.0), model(coarse, pts, step=0.5)
        assert torch.equal(model(coarse, pts, step=1.0), full) and not torch.allclose(enc(full), enc(coarse))
        assert torch.allclose(enc(none), enc(coarse), atol=1e-5)
        assert torch.allclose(enc(half), 0.5 * (enc(coarse) + enc(full)), atol=1e-5)


def test_object_tokens_encoded_once_give_the_same_refinement(hand, cloud) -> None:
    """A generator encodes the object once for all its grasps: the same result as encoding it per grasp."""
    model = _model(hand).eval()
    with torch.no_grad():
        model.decoder.out_layer.bias.normal_(0.0, 0.1, generator=torch.Generator().manual_seed(2))
    batch = _batch(hand, cloud, 3)
    coarse, pts = batch["coarse"], batch["points"]
    with torch.no_grad():
        once = model.encode_object(pts[:1])
        assert once.shape == (1, model.object_encoder.num_tokens, model.object_encoder.out_channels)
        assert torch.equal(model(coarse, pts, object_tokens=once), model(coarse, pts))
        assert torch.equal(model(coarse, pts, 0.5, model.encode_object(pts)), model(coarse, pts, 0.5))
        with pytest.raises(ValueError, match="object_tokens must be"):
            model(coarse, pts, object_tokens=once.expand(2, -1, -1))
        with pytest.raises(ValueError, match="object_tokens must be"):
            model(coarse, pts, object_tokens=once[0])


def test_hand_object_features_point_at_the_nearest_object_point() -> None:
    obj = torch.tensor([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.3, 0.0]]])
    hand = torch.tensor([[[0.09, 0.01, 0.0], [0.0, 0.0, -0.5]]])
    f = hand_object_features(hand, obj)
    assert f.shape == (1, 2, 4)
    expect = torch.tensor([0.01, -0.01, 0.0]) / OFFSET_SCALE
    assert torch.allclose(f[0, 0, :3], expect, atol=1e-5)
    assert f[0, 0, 3].item() == pytest.approx(expect.norm().item(), rel=1e-5)
    assert f[0, 1].tolist() == [0.0, 0.0, 5.0, 5.0]  # 50 cm away: clipped at 10 cm


def test_qgc_with_hand_object_features(hand, cloud) -> None:
    model = _model(hand, hand_features="object_offset")
    assert model.hand_encoder.in_channels == 4
    batch = _batch(hand, cloud)
    out = model(batch["coarse"], batch["points"])
    assert torch.allclose(model.codec.encode(out), model.codec.encode(batch["coarse"]), atol=1e-5)  # identity
    model.loss(batch)["loss"].backward()
    assert model.decoder.out_layer.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="hand_features"):
        _model(hand, hand_features="sdf")


def test_penetration_falls_with_training(hand, cloud) -> None:
    """A coarse grasp pushed into the mug: a few Adam steps on the penetration-heavy loss pull it out."""
    model = _model(hand, 1, w_chamfer=0.0, w_para=0.0, w_cmap=0.0, w_self_pen=0.0)
    pose = hand.open_pose(1)
    # The palm at the mug's side, 1 cm deep in the wall.
    near = cloud[cloud[:, 0].argmax()]
    pose[0, :3] = near - torch.tensor([0.0, 0.0, 0.04])
    batch = {"coarse": pose, "pose": pose.clone(), "points": cloud[None]}
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    start = model.loss(batch)["obj_pen"].item()
    assert start > 0
    for _ in range(15):
        opt.zero_grad()
        model.loss(batch)["loss"].backward()
        opt.step()
    assert model.loss(batch)["obj_pen"].item() < 0.5 * start


def test_seeded_models_agree_and_float64_works(hand, cloud) -> None:
    batch = _batch(hand, cloud)
    a, b = _model(hand, 3), _model(hand, 3)
    for m in (a, b):  # move off the identity so the decoder output matters
        torch.manual_seed(5)
        torch.nn.init.normal_(m.decoder.out_layer.weight, std=0.01)
    torch.manual_seed(0)
    la = a.loss(batch)["loss"]
    torch.manual_seed(0)
    lb = b.loss(batch)["loss"]
    assert torch.equal(la, lb)
    hand64 = load_hand("shadow", dtype=torch.float64)
    m64 = QGC(QGCConfig(**SMALL), hand64).double()
    b64 = {k: v.double() for k, v in batch.items()}
    out = m64.loss(b64)
    assert out["loss"].dtype == torch.float64 and torch.isfinite(out["loss"])
    assert m64(b64["coarse"], b64["points"]).dtype == torch.float64


def test_config_round_trip_and_presets(hand) -> None:
    model = _model(hand)
    again = QGC.from_config_dict(model.config_dict(), hand)
    assert again.config_dict() == model.config_dict()
    again.load_state_dict(model.state_dict())
    assert qgc_preset("official") == QGCConfig()
    assert qgc_preset("cpu").width == 256
    with pytest.raises(ValueError):
        QGCConfig.from_dict({"widht": 3})
    with pytest.raises(ValueError):
        qgc_preset("huge")
