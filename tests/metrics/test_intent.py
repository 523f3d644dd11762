"""Intent metrics: named contacts, approach direction, the distance between two sets of grasps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tests.sim.conftest import load_references

from dexgys.hands import load_hand
from dexgys.metrics.intent import approach_of, approach_scores, named_contact_scores, palm_direction, set_distance
from dexgys.sim.reference import reference_objects


@pytest.fixture(scope="module")
def wrap():
    hand = load_hand("shadow")
    ref = next(r for r in load_references("shadow") if r["obj_id"] == "R_mug" and r["kind"] == "wrap")
    return hand, torch.tensor([ref["dex_grasp"]], dtype=hand.dtype), reference_objects()["R_mug"]


def test_named_contacts_hold_where_the_fingers_are(wrap) -> None:
    hand, pose, mug = wrap
    share, all_held = named_contact_scores(hand, pose, mug, [("index", "body"), ("thumb", "body")])
    assert share[0] == 1.0 and all_held[0]
    # The wrap is opposite the handle: a contact on it does not hold; half of the two named contacts do.
    share, all_held = named_contact_scores(hand, pose, mug, [("index", "body"), ("index", "handle")])
    assert share[0] == 0.5 and not all_held[0]
    far = pose.clone()
    far[0, 0] += 0.2
    share, _ = named_contact_scores(hand, far, mug, [("index", "body")])
    assert share[0] == 0.0
    # What the hand or object lacks never holds; nothing named scores nan.
    assert named_contact_scores(hand, pose, mug, [("index", "spout")])[0][0] == 0.0
    assert math.isnan(named_contact_scores(hand, pose, mug, [])[0][0])


def test_approach_is_read_off_the_palm_direction() -> None:
    hand = load_hand("shadow")
    n = np.asarray(hand.config.palm_normal, dtype=float)  # (0, -1, 0) in the root frame
    pose = torch.zeros(4, 6 + hand.dof, dtype=torch.float64)
    pose[1, 3:6] = torch.tensor([math.pi / 2, 0, 0])  # turns -y onto -z: palm down, from above
    pose[2, 3:6] = torch.tensor([-math.pi / 2, 0, 0])  # palm up, from below
    pose[3, 3:6] = torch.tensor([math.pi / 3, 0, 0])  # palm 60 degrees down: between side and above
    d = palm_direction(hand, pose)
    np.testing.assert_allclose(d[0], n, atol=1e-12)
    assert approach_of(hand, pose) == ["side", "above", "below", "above"]
    tilt = pose[:1].clone()
    tilt[0, 3:6] = torch.tensor([math.radians(40), 0, 0])  # 40 degrees below horizontal: neither
    assert approach_of(hand, tilt) == [None]
    assert approach_scores(hand, pose, "above").tolist() == [False, True, False, True]
    with pytest.raises(ValueError, match="approach must be one of"):
        approach_scores(hand, pose, "behind")


def test_set_distance() -> None:
    a = torch.zeros(2, 28, dtype=torch.float64)
    b = a.clone()
    b[:, 0] = 0.03
    b[:, 5] = math.radians(30)
    d = set_distance(a, b)
    assert d["translation_cm"] == pytest.approx(3.0) and d["rotation_deg"] == pytest.approx(30.0)
    with pytest.raises(ValueError):
        set_distance(a, b[:1])
