"""P-FID (dexgys PointNet) and FID (dexgys CNN): Frechet distance, cloud builder, renderer, shipped networks."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.metrics import (
    FID_KEY,
    METRIC_NAMES,
    PFID_KEY,
    Table1Features,
    feature_statistics,
    fid,
    frechet_distance,
    hand_object_cloud,
    hand_object_render,
    load_feature_nets,
    pfid,
    render_views,
)
from dexgys.metrics.feature_nets import CNN_FILE, FEATURES_DIR, POINTNET_FILE
from dexgys.objects import load_object

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "datasets" / "shadow-default"
N_SHIFT = 48  # test records in the shift test
SHIFTS_CM = (1.0, 2.0, 4.0)


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow")


@pytest.fixture(scope="module")
def grasps():
    """N_SHIFT test records spread over the file: (poses [N, 28], one ObjectAsset per pose)."""
    recs = json.loads((DATA / "test.json").read_text())
    picked = recs[:: max(1, len(recs) // N_SHIFT)][:N_SHIFT]
    root = DATA / "objects"
    cache: dict[str, object] = {}
    for r in picked:
        if r["obj_id"] not in cache:
            # The shape folder is git-ignored; its procedural objects are rebuilt bit for bit from their ids.
            cache[r["obj_id"]] = load_object(r["obj_id"], root=str(root)) if root.is_dir() else load_object(r["obj_id"])
    poses = torch.tensor([r["dex_grasp"] for r in picked], dtype=torch.float32)
    return poses, [cache[r["obj_id"]] for r in picked]


@pytest.fixture(scope="module")
def metric(hand):
    return Table1Features(hand)


# ----- Frechet distance -------------------------------------------------------------------------------------------
def test_frechet_identical_sets_is_zero():
    f = np.random.default_rng(0).normal(size=(500, 16)) * np.linspace(0.1, 3.0, 16)
    mu, sigma = feature_statistics(f)
    assert abs(frechet_distance(mu, sigma, mu, sigma)) < 1e-6


def test_frechet_one_dimensional_gaussians():
    # N(0, 1) vs N(2, 4): (0 - 2)^2 + 1 + 4 - 2 sqrt(1 * 4) = 5.
    assert frechet_distance([0.0], [[1.0]], [2.0], [[4.0]]) == pytest.approx(5.0, abs=1e-9)


def test_frechet_diagonal_covariances():
    mu1, mu2 = np.array([0.0, 1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    v1, v2 = np.array([1.0, 4.0, 9.0]), np.array([4.0, 1.0, 16.0])
    # Commuting (diagonal) covariances: |dmu|^2 + sum (sqrt v1 - sqrt v2)^2 = 5 + (1 + 1 + 1).
    expected = float(((mu1 - mu2) ** 2).sum() + ((np.sqrt(v1) - np.sqrt(v2)) ** 2).sum())
    assert expected == pytest.approx(8.0)
    assert frechet_distance(mu1, np.diag(v1), mu2, np.diag(v2)) == pytest.approx(expected, abs=1e-9)


def test_frechet_singular_covariances_stay_finite():
    # Fewer samples than dimensions: rank-deficient covariances, where sqrtm is ill-conditioned.
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(10, 40)), rng.normal(size=(10, 40)) + 0.5
    d = frechet_distance(*feature_statistics(a), *feature_statistics(b))
    assert np.isfinite(d)
    assert d > 40 * 0.25  # at least the squared mean shift (0.5 per dimension) minus sampling noise


def test_feature_statistics_matches_numpy():
    f = np.random.default_rng(2).normal(size=(50, 3))
    mu, sigma = feature_statistics(f)
    np.testing.assert_allclose(mu, f.mean(0))
    np.testing.assert_allclose(sigma, np.cov(f, rowvar=False))
    with pytest.raises(ValueError):
        feature_statistics(f[:1])
    with pytest.raises(ValueError):
        feature_statistics(f[0])


def test_frechet_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        frechet_distance(np.zeros(2), np.eye(2), np.zeros(3), np.eye(3))


# ----- cloud builder ----------------------------------------------------------------------------------------------
def test_cloud_is_centred_in_unit_sphere_with_part_flags(hand, grasps):
    poses, objs = grasps
    cloud = hand_object_cloud(hand, poses[:4], objs[0], n=1024, seed=0)
    assert cloud.shape == (4, 2048, 4)
    xyz = cloud[..., :3]
    assert xyz.mean(dim=1).abs().max() < 1e-5
    np.testing.assert_allclose(xyz.norm(dim=-1).amax(dim=1).numpy(), 1.0, atol=1e-6)
    assert torch.equal(cloud[:, :1024, 3], torch.zeros(4, 1024))
    assert torch.equal(cloud[:, 1024:, 3], torch.ones(4, 1024))
    # The object part is obj.sample_points(1024, 0), moved and scaled by the same similarity as the hand part.
    raw_obj = torch.as_tensor(objs[0].sample_points(1024, 0)[0])
    raw_hand = hand.surface_points(poses[:4], n=1024, seed=0)
    raw = torch.cat([raw_obj.expand(4, -1, -1), raw_hand], dim=1)
    centred = raw - raw.mean(dim=1, keepdim=True)
    scale = centred.norm(dim=-1).amax(dim=1)
    torch.testing.assert_close(xyz, centred / scale[:, None, None], atol=1e-6, rtol=0)
    assert torch.equal(cloud, hand_object_cloud(hand, poses[:4], objs[0]))


# ----- renderer ---------------------------------------------------------------------------------------------------
def test_renderer_z_buffer_and_views():
    # One object point behind one hand point along the front camera's axis (-y), at different heights for top.
    obj = torch.tensor([[[0.0, 0.5, 0.0]]])
    hand_front = torch.tensor([[[0.0, -0.5, 0.0]]])
    img = render_views(obj, hand_front, res=8)
    assert img.shape == (1, 6, 8, 8)
    front_depth, front_hand = img[0, 0], img[0, 1]
    assert (front_depth > 0).sum() == 9  # one sample, spread over 3 x 3 pixels
    assert front_depth.max() == pytest.approx(0.1 + 0.9 * 0.75)  # the hand's nearness: nearer than the object
    assert torch.equal(front_hand, (front_depth > 0).float())
    # Swap: the object is now in front.
    img2 = render_views(hand_front, obj, res=8)
    assert img2[0, 1].sum() == 0 and img2[0, 0].max() == pytest.approx(0.1 + 0.9 * 0.75)
    # The top view sees both (they project to different pixels): hand and object pixels.
    top_depth, top_hand = img[0, 4], img[0, 5]
    assert ((top_depth > 0) & (top_hand == 1)).any() and ((top_depth > 0) & (top_hand == 0)).any()


def test_render_of_real_grasp_is_deterministic_and_shows_both(hand, grasps):
    poses, objs = grasps
    img = hand_object_render(hand, poses[:2], objs[0])
    assert img.shape == (2, 6, 64, 64)
    assert torch.equal(img, hand_object_render(hand, poses[:2], objs[0]))
    assert float(img.min()) >= 0.0 and float(img.max()) <= 1.0
    depth, mask = img[:, 0::2], img[:, 1::2]
    assert torch.equal(mask, mask.round()) and bool((mask <= (depth > 0).float()).all())
    hand_px = ((depth > 0) & (mask == 1)).sum(dim=(2, 3))
    obj_px = ((depth > 0) & (mask == 0)).sum(dim=(2, 3))
    assert bool((hand_px > 50).all()) and bool((obj_px > 50).all()), (hand_px, obj_px)


# ----- shipped networks -------------------------------------------------------------------------------------------
def test_shipped_networks_load():
    nets = load_feature_nets()
    assert len(nets.categories) == 18 and len(nets.config["intents"]) == 4
    assert nets.config["hand"] == "shadow"
    assert not nets.pointnet.training and not nets.cnn.training
    size = sum((FEATURES_DIR / f).stat().st_size for f in (POINTNET_FILE, CNN_FILE))
    assert size < 3e6
    acc = nets.config["training"]["validation_accuracy"]
    # Better than chance on held-out objects, for both labels and both networks (the card's table).
    for key in (PFID_KEY, FID_KEY):
        assert acc[key]["category"] > 3 * nets.config["training"]["chance"]["category"]
        assert acc[key]["intent"] > nets.config["training"]["chance"]["intent"]
    assert set(METRIC_NAMES) == {PFID_KEY, FID_KEY}
    digest = hashlib.sha256()
    for f in (POINTNET_FILE, CNN_FILE):
        digest.update((FEATURES_DIR / f).read_bytes())
    assert nets.weights_id == digest.hexdigest()[:12]


def test_features_are_deterministic_and_shaped(metric, grasps):
    poses, objs = grasps
    f1 = metric.features(poses[:8], objs[:8])
    f2 = metric.features(poses[:8], objs[:8])
    assert set(f1) == {PFID_KEY, FID_KEY}
    for k in f1:
        assert f1[k].shape == (8, 256) and f1[k].dtype == np.float64
        assert np.array_equal(f1[k], f2[k])
        assert np.isfinite(f1[k]).all() and f1[k].std(axis=0).max() > 0
    # Input order is kept whatever the grouping by object: reversed input, reversed output.
    f3 = metric.features(poses[:8].flip(0), objs[:8][::-1])
    for k in f1:
        np.testing.assert_allclose(f3[k][::-1], f1[k], atol=1e-5, rtol=0)


def test_input_validation(hand, metric, grasps):
    poses, objs = grasps
    with pytest.raises(ValueError):
        metric.features(poses[:3], objs[:2])
    with pytest.raises(ValueError):
        metric.features(poses[0], objs[:1])
    with pytest.raises(ValueError):
        metric.features(poses[:2], objs[:2], keys=("fid",))
    # The networks were trained on Shadow Hand clouds: another hand is refused unless asked for.
    with pytest.raises(ValueError):
        Table1Features(SimpleNamespace(name="allegro"))
    assert Table1Features(SimpleNamespace(name="allegro"), allow_other_hand=True).hand.name == "allegro"


def _shifted(hand, poses: torch.Tensor, cm: float) -> torch.Tensor:
    """The same grasps with the hand moved `cm` away from the object (along object centre -> hand centroid)."""
    direction = hand.surface_points(poses, n=1024, seed=0).mean(dim=1)
    direction = direction / direction.norm(dim=1, keepdim=True)
    out = poses.clone()
    out[:, :3] += direction * (cm / 100.0)
    return out


def test_distances_grow_with_hand_shift(hand, metric, grasps):
    poses, objs = grasps
    ref = metric.statistics(poses, objs)
    base = metric.distances_to(ref, poses, objs)
    shifted = [metric.distances_to(ref, _shifted(hand, poses, cm), objs) for cm in SHIFTS_CM]
    for key in (PFID_KEY, FID_KEY):
        values = [base[key]] + [s[key] for s in shifted]
        # Unshifted: the same features, so 0 up to sqrtm's error on these rank-deficient (N < 256) covariances.
        assert abs(values[0]) < 1e-3 * values[1], (key, values)
        assert all(a < b for a, b in zip(values, values[1:])), (key, values)


def test_module_functions_match_the_class(hand, metric, grasps):
    poses, objs = grasps
    a, b = (poses[:24], objs[:24]), (_shifted(hand, poses[24:], 2.0), objs[24:])
    both = metric.distances(*a, *b)
    assert pfid(hand, *a, *b) == pytest.approx(both[PFID_KEY], rel=1e-6)
    assert fid(hand, *a, *b) == pytest.approx(both[FID_KEY], rel=1e-6)
    pairs = metric.pair_distances(list(zip(a[0], a[1])), list(zip(b[0], b[1])))
    assert pairs[PFID_KEY] == pytest.approx(both[PFID_KEY], rel=1e-6)
