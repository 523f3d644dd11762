"""The reference grasps give their known outcomes on every hand, object and collision shape."""

from __future__ import annotations

import numpy as np
import pytest
from tests.sim.conftest import HANDS, load_references

# Measured exceptions to a fixture's push-test expectation, with why (docs/evaluation.md).
NO_CLAIM = {
    ("shadow", "R_mug", "handle", "coacd"): "the Shadow Hand as built (one actuator on each coupled distal pair, "
    "kp 5, 3 N m) lets the tall mug turn 22 degrees about the handle under the 1 N -x push",
}
CASES = [
    (hand, i, dec)
    for hand in HANDS
    for i, ref in enumerate(load_references(hand))
    for dec in ("coacd", "hull")
    if ref["expect_fc"][dec] is not None and (hand, ref["obj_id"], ref["kind"], dec) not in NO_CLAIM
]


def _id(case) -> str:
    hand, i, dec = case
    r = load_references(hand)[i]
    return f"{hand}-{r['obj_id']}-{r['kind']}-{dec}"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_dgb_fc_outcome(case, ref_objects, sim_config) -> None:
    """DexGraspBench's test (the port) gives every reference its expected push outcome."""
    from dexgys.hands import load_hand
    from dexgys.sim.dgb import DgbFcSimulator

    hand, i, dec = case
    ref = load_references(hand)[i]
    res = DgbFcSimulator(load_hand(hand), ref_objects[ref["obj_id"]], sim_config, dec).run(np.array(ref["dex_grasp"]))
    assert res.success == ref["expect_fc"][dec], f"{ref['note']}: {res.failure_reason} {res.detail}"
    if res.success:
        assert len(res.direction_success) == 6 and res.failure_reason is None
        assert max(res.translation.values()) < 0.05 and max(res.rotation.values()) < 15.0
    if ref["kind"] == "penetrating" or (ref["kind"] == "handle" and dec == "hull"):
        assert res.failure_reason == "penetration"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_dexgys_fc_outcome(case, simulators) -> None:
    hand, i, dec = case
    ref = load_references(hand)[i]
    res = simulators(hand, ref["obj_id"], dec).run(np.array(ref["dex_grasp"]), "dexgys-fc")
    assert res.success == ref["expect_fc"][dec], f"{ref['note']}: {res.failure_reason} {res.detail}"
    assert set(res.direction_success) == {"+x", "-x", "+y", "-y", "+z", "-z"} or res.failure_reason == "penetration"
    if res.success:
        assert res.failure_reason is None and res.n_contacts >= 3
        assert max(res.translation.values()) < 0.05 and max(res.rotation.values()) < 15.0
    else:
        assert res.failure_reason is not None and res.detail
    if ref["kind"] == "penetrating":
        assert res.failure_reason == "penetration"
    if ref["kind"] == "handle" and dec == "hull":
        assert res.failure_reason == "penetration", "the hull fills the handle loop the hand goes through"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_dexgys_gravity6_outcome(case, simulators) -> None:
    """dexgys-gravity6 (any of six) agrees with the push expectation on every reference (measured, see docs)."""
    hand, i, dec = case
    ref = load_references(hand)[i]
    res = simulators(hand, ref["obj_id"], dec).run(np.array(ref["dex_grasp"]), "dexgys-gravity6")
    assert res.success == res.success_any == ref["expect_fc"][dec], f"{ref['note']}: {res.detail}"


@pytest.mark.slow
def test_generator_rebuilds_a_holding_wrap(ref_objects, sim_config) -> None:
    """The fixture generator itself: a fresh cylinder wrap holds (DEXGYS_REF_HANDS, default "shadow"; ~10 s a hand)."""
    import os

    from dexgys.hands import load_hand
    from dexgys.metrics import grasp_q1
    from dexgys.sim.protocol import GraspSimulator
    from dexgys.sim.reference import build_wrap

    for name in os.environ.get("DEXGYS_REF_HANDS", "shadow").split(","):
        hand = load_hand(name)
        cyl = ref_objects["R_cylinder"]
        wrap = build_wrap(hand, cyl)
        assert grasp_q1(hand, wrap[None], cyl).item() > 0.1
        assert GraspSimulator(hand, cyl, sim_config).run(wrap.numpy()).success
