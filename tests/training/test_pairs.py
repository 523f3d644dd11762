"""QGC pairs: geodesic rotation cost, nearest-target matching within (obj_id, action_id), resumable making."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch import nn

from dexgys.data.dataset import DexGYSDataset
from dexgys.models.checkpoint import weights_digest
from dexgys.training.config import PairsConfig
from dexgys.training.pairs import (
    QGCPairDataset,
    chamfer_cost,
    grasp_cost,
    load_pairs,
    make_pairs,
    match_nearest,
    pairs_identity,
)
from dexgys.training.toy import write_toy_dataset


def _poses(n, seed, dof=4):
    g = torch.Generator().manual_seed(seed)
    t = torch.rand(n, 3, generator=g) * 0.1
    aa = torch.tensor(Rotation.random(n, random_state=seed).as_rotvec(), dtype=torch.float32)
    q = torch.rand(n, dof, generator=g)
    return torch.cat([t, aa, q], 1)


def test_cost_matrix_vs_brute_force():
    a, b = _poses(5, 0), _poses(7, 1)
    c = grasp_cost(a, b, w_r=0.3, w_q=0.2)
    for i in range(5):
        for k in range(7):
            ra = Rotation.from_rotvec(a[i, 3:6].double().numpy())
            rb = Rotation.from_rotvec(b[k, 3:6].double().numpy())
            ref = (
                np.linalg.norm((a[i, :3] - b[k, :3]).double().numpy())
                + 0.3 * (ra.inv() * rb).magnitude()
                + 0.2 * np.linalg.norm((a[i, 6:] - b[k, 6:]).double().numpy())
            )
            assert c[i, k].item() == pytest.approx(ref, abs=1e-6)


def test_rotation_weight_uses_the_true_angle():
    """Two candidates: equal translation and joints; the one with the smaller true rotation must win."""
    coarse = torch.zeros(1, 10)
    near = torch.zeros(10)
    near[3:6] = torch.tensor([0.0, 0.0, 0.5])  # 0.5 rad about z
    far = torch.zeros(10)
    far[3:6] = torch.tensor([0.3, 0.3, 0.3]) * 2.0  # ~1.04 rad about (1,1,1)
    idx, cost = match_nearest(coarse, ["g"], torch.stack([far, near]), ["g", "g"], w_r=1.0, w_q=0.0)
    assert idx.tolist() == [1] and cost.item() == pytest.approx(0.5, abs=1e-6)


def test_matching_stays_within_group():
    targets = _poses(12, 3)
    groups = [("o1", "0001")] * 4 + [("o1", "0002")] * 4 + [("o2", "0001")] * 4
    coarse = targets[[1, 5, 9, 0]] + 0.001
    cgroups = [groups[1], groups[5], groups[9], ("o2", "0001")]  # the last lies near a target of another group
    idx, cost = match_nearest(coarse, cgroups, targets, groups, w_r=0.1, w_q=0.05)
    assert idx[:3].tolist() == [1, 5, 9]
    assert 8 <= idx[3] < 12
    full = grasp_cost(coarse, targets, 0.1, 0.05)
    for m in range(4):
        allowed = [k for k in range(12) if groups[k] == cgroups[m]]
        best = min(allowed, key=lambda k: full[m, k].item())
        assert idx[m].item() == best and cost[m].item() == pytest.approx(full[m, best].item())


def test_chamfer_matcher_picks_the_nearest_hand_where_the_pose_cost_does_not():
    """A 0.25 rad wrist rotation is cheaper than a 1.5 cm shift by the pose cost, but moves the fingers further."""
    from dexgys.hands import load_hand
    from dexgys.metrics import hand_chamfer

    hand = load_hand("shadow")
    coarse = torch.zeros(1, 28, dtype=torch.float64)
    coarse[0, 6:] = hand.clamp_joints(torch.zeros(22, dtype=torch.float64))
    rotated, shifted = coarse.clone(), coarse.clone()
    rotated[0, 3] = 0.25
    shifted[0, 0] = 0.015
    targets = torch.cat([rotated, shifted])
    by_pose, _ = match_nearest(coarse, ["g"], targets, ["g", "g"], w_r=0.05, w_q=0.01)
    cost_fn = chamfer_cost(hand, n_points=512, pair_chunk=1)
    by_hand, cost = match_nearest(coarse, ["g"], targets, ["g", "g"], cost_fn=cost_fn)
    assert by_pose.tolist() == [0] and by_hand.tolist() == [1]
    pts = hand.surface_points(torch.cat([coarse, targets]), n=512)
    ref = hand_chamfer(pts[:1].expand(2, -1, -1), pts[1:], reduction="mean")
    assert torch.allclose(cost_fn(coarse, targets)[0], ref.double(), rtol=1e-5)
    assert cost.item() == pytest.approx(ref[1].item(), rel=1e-5)
    assert cost_fn(coarse, coarse).item() == pytest.approx(0.0, abs=1e-8)


def test_pose_matching_keeps_the_identity_of_older_pairs_files():
    """Files made before `match` existed stay valid for the pose matcher; the chamfer matcher is another identity."""
    pose = pairs_identity({"idgc": "a"}, PairsConfig(), 10)
    assert "match" not in pose["pairs"] and "match_points" not in pose["pairs"]
    chamfer = pairs_identity({"idgc": "a"}, PairsConfig(match="chamfer"), 10)
    assert chamfer["pairs"]["match"] == "chamfer" and chamfer != pose


class FakeIDGC(nn.Module):
    """sample(): the dataset's own ground truth, nudged; counts calls to check resumption."""

    def __init__(self, poses):
        super().__init__()
        self.poses = poses
        self.calls = 0
        self.w = nn.Parameter(torch.zeros(1))

    def sample(self, points, sentences, n=1, sampler="ddpm", steps=None, generator=None):
        self.calls += 1
        b = points.shape[0]
        noise = 0.001 * torch.randn(b, n, self.poses.shape[1], generator=generator)
        if len(self._next) < b:
            raise RuntimeError("fake IDGC died")
        idx = self._next[:b]
        self._next = self._next[b:]
        return self.poses[idx][:, None] + noise


def test_make_pairs_resumes_and_feeds_qgc(tmp_path):
    root = write_toy_dataset(tmp_path / "toy", records_per_object=3)
    ds = DexGYSDataset(root, "train", objects=root / "objects", n_points=16)
    poses = torch.tensor([r.dex_grasp for r in ds.records])
    cfg = PairsConfig(batch_size=5, sampler="ddim", steps=2)
    fake = FakeIDGC(poses)
    fake._next = torch.arange(5)  # only the first batch is made ...
    path = tmp_path / "qgc_pairs.pt"
    with pytest.raises(RuntimeError, match="fake IDGC died"):
        make_pairs(fake, ds, path, cfg, "cpu", {"idgc": "a"}, progress=False)  # ... then it "dies"
    assert (tmp_path / "qgc_pairs.pt.work" / "chunk_000000.pt").is_file() and not path.exists()
    fake._next, fake.calls = torch.arange(5, len(ds)), 0
    make_pairs(fake, ds, path, cfg, "cpu", {"idgc": "a"}, progress=False)
    assert fake.calls == 2  # 12 records in batches of 5: batch 0 was kept, batches 1 and 2 made
    doc = load_pairs(path)
    assert doc["coarse"].shape == (12, 28) and doc["target_index"].tolist() == list(range(12))
    assert not (tmp_path / "qgc_pairs.pt.work").exists()
    make_pairs(fake, ds, path, cfg, "cpu", {"idgc": "a"}, progress=False)  # same identity: reused
    assert fake.calls == 2
    pairs = QGCPairDataset(ds, doc, records=[0, 3, 4])
    item = pairs[1]
    assert len(pairs) == 3 and torch.equal(item["pose"], poses[3]) and item["coarse"].shape == (28,)
    assert item["points"].shape == (16, 3) and isinstance(item["guidance"], str)
    assert weights_digest({"w": torch.ones(2)}) != weights_digest({"w": torch.zeros(2)})
