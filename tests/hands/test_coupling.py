"""Joint couplings: the Shadow Hand's distal pairs, their projection, and how far DexGYSNet-style poses break them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.hands.config import HandConfigError, parse_config

REPO = Path(__file__).resolve().parents[2]


def test_shadow_has_the_mjcf_s_four_distal_couplings() -> None:
    hand = load_hand("shadow")
    assert [c.joints for c in hand.couplings.couplings] == [
        (f"robot0:{f}J1", f"robot0:{f}J0") for f in ("FF", "MF", "RF", "LF")
    ]
    for c in hand.couplings.couplings:
        assert c.coef == (-0.00805, 0.00705) and c.range == (-0.001, 0.001)
    assert len(load_hand("allegro").couplings) == 0 and len(load_hand("leap").couplings) == 0


def test_projection_keeps_the_sum_and_lands_in_the_band() -> None:
    hand = load_hand("shadow")
    g = torch.Generator().manual_seed(0)
    q = hand.random_pose(256, generator=g, root=False, dtype=torch.float64)[:, 6:]
    p = hand.couplings.project(q)
    assert float(hand.couplings.violation(p).max()) < 1e-12
    lo, hi = (x.double() for x in hand.joint_limits)
    assert bool(((p >= lo - 1e-12) & (p <= hi + 1e-12)).all())
    sums_q = torch.stack([q[:, a] + q[:, b] for a, b in hand.couplings.index], 1)
    sums_p = torch.stack([p[:, a] + p[:, b] for a, b in hand.couplings.index], 1)
    smax = hand.couplings.couplings[0].sum_range()[1]
    np.testing.assert_allclose(sums_p.numpy(), sums_q.clamp(max=smax).numpy(), atol=1e-12)
    others = [j for j in range(hand.dof) if all(j not in ab for ab in hand.couplings.index)]
    assert torch.equal(p[:, others], q[:, others])
    assert torch.equal(hand.couplings.project(p), p)  # idempotent
    np.testing.assert_allclose(hand.couplings.project(q.numpy()), p.numpy())  # numpy and torch agree


def test_a_pose_on_the_coupling_has_no_error() -> None:
    hand = load_hand("shadow")
    pose = hand.open_pose(1, dtype=torch.float64)
    a, b = hand.couplings.index[0]
    pose[0, 6 + a], pose[0, 6 + b] = 0.8, 0.9  # 0.00705 * 0.9 - 0.00805 * 0.8 = -0.0001
    assert float(hand.coupling_error(pose)[0]) == 0.0
    pose[0, 6 + b] = 0.2  # the distal joint 0.7 rad behind J1
    err = float(hand.coupling_error(pose)[0])
    fixed = hand.couple(pose)
    assert err == pytest.approx(abs(float(fixed[0, 6 + b]) - 0.2)) and err > 0.25
    assert float(fixed[0, 6 + a] + fixed[0, 6 + b]) == pytest.approx(1.0)


def test_the_shipped_build_keeps_the_coupling() -> None:
    """The shipped build's training poses lie on the MJCF's coupling (builds since 2026-12-21 settle onto it; the
    build before, made with all 22 joints free as DexGYSNet's poses are, broke it in 87-94 % of the poses)."""
    hand = load_hand("shadow")
    recs = json.loads((REPO / "datasets/shadow-default/train.json").read_text())
    q = torch.tensor([r["dex_grasp"] for r in recs], dtype=torch.float64)[:, 6:]
    assert float(hand.couplings.violation(q).max()) < 1e-8  # JSON's rounding of the angles, no more


def test_bad_coupling_tables_name_the_field() -> None:
    base = {
        "name": "x",
        "description": "",
        "builder": "shadow",
        "root": "r",
        "palm_normal": [0, 0, 1],
        "fingers_axis": [0, 1, 0],
        "fingers": [],
        "palm_links": [],
    }
    with pytest.raises(HandConfigError, match=r"couplings\[0\]: needs exactly"):
        parse_config({**base, "couplings": [{"joints": ["a", "b"]}]})
    with pytest.raises(HandConfigError, match=r"couplings\[0\].range: low"):
        parse_config({**base, "couplings": [{"joints": ["a", "b"], "coef": [1, -1], "range": [1, 0]}]})
    with pytest.raises(HandConfigError, match=r"couplings\[0\].coef"):
        parse_config({**base, "couplings": [{"joints": ["a", "b"], "coef": [1, "x"], "range": [0, 1]}]})


def test_all_couplings_at_once_give_the_pair_by_pair_bits() -> None:
    """The batched tensor path (settling projects every step) against Coupling.project pair by pair."""
    hand = load_hand("shadow")
    couplings = hand.couplings
    assert couplings._disjoint
    lo, hi = hand.joint_limits
    g = torch.Generator().manual_seed(0)
    for dtype in (torch.float32, torch.float64):
        for spread in (0.0, 0.3, 1.0):  # inside the limits, and well outside them
            q = (lo + (hi - lo) * torch.rand(2000, hand.dof, generator=g)).to(dtype)
            q = q + spread * torch.randn(q.shape, generator=g, dtype=dtype)
            q[:50] = couplings.project(q[:50])  # some pairs already on their coupling
            ref = q.clone()
            for c, (a, b) in zip(couplings.couplings, couplings.index):
                ref[..., a], ref[..., b] = c.project(q[..., a], q[..., b])
            assert torch.equal(couplings.project(q), ref)
