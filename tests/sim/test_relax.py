"""Simulated relaxation: the end state read in the object's frame, the choice of candidate, what is never kept."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tests.sim.conftest import load_references

from dexgys.sim.relax import close_grasp, relax_grasp, relax_grasps


def _ref(obj_id: str, kind: str) -> np.ndarray:
    r = [r for r in load_references("shadow") if r["obj_id"] == obj_id and r["kind"] == kind]
    return np.array(r[0]["dex_grasp"])


def _tilted_wrap() -> np.ndarray:
    """The cylinder wrap turned 6 degrees about the palm's x axis: closing it turns the object about 7 degrees."""
    pose = _ref("R_cylinder", "wrap").copy()
    r = Rotation.from_rotvec(pose[3:6])
    pose[3:6] = (r * Rotation.from_euler("x", -6, degrees=True)).as_rotvec()
    return pose


def _hand_bodies_in_object_frame(sim) -> np.ndarray:
    d, s = sim.data, sim.scene
    q = d.qpos[s.obj_qadr + 3 : s.obj_qadr + 7]
    r_obj = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    return r_obj.inv().apply(d.xpos[s.hand_bodies] - d.qpos[s.obj_qadr : s.obj_qadr + 3])


def test_relaxed_grasp_is_the_end_state_in_the_object_frame(simulators) -> None:
    """Placing the relaxed grasp with the object at rest reproduces where the closing left hand and object."""
    sim = simulators("shadow", "R_cylinder")
    c = close_grasp(sim, _tilted_wrap())
    assert c.relaxed is not None and c.contacts
    assert c.rotation > 3.0  # the tilt is large enough that the object turns
    end = _hand_bodies_in_object_frame(sim)
    ph = sim.phases(c.relaxed)
    sim._set(ph["t"], ph["quat"], ph["q"])
    # (Joint limits and the Shadow's coupling tendons are soft constraints: the end state may sit a fraction of
    # a millimetre past what its angles, clipped into the limits, place.)
    np.testing.assert_allclose(sim.data.xpos[sim.scene.hand_bodies], end, atol=4e-4)
    assert c.score == pytest.approx(
        max(c.translation / sim.cfg.dexgys_fc.max_translation, c.rotation / sim.cfg.dexgys_fc.max_rotation)
    )


def test_relaxation_moves_the_object_less_and_is_deterministic(simulators) -> None:
    sim = simulators("shadow", "R_cylinder")
    res = relax_grasp(sim, _tilted_wrap(), rounds=2)
    assert len(res.closings) == 3
    scores = [c.score for c in res.closings]
    assert res.chosen == int(np.argmin(scores)) and res.chosen > 0
    assert scores[res.chosen] < 0.6 * scores[0]
    again = relax_grasp(sim, _tilted_wrap(), rounds=2)
    np.testing.assert_array_equal(again.pose, res.pose)
    # rounds=0 only scores the input.
    only = relax_grasp(sim, _tilted_wrap(), rounds=0)
    assert only.chosen == 0 and len(only.closings) == 1
    np.testing.assert_array_equal(only.pose, _tilted_wrap())


@pytest.mark.parametrize("kind", ["far", "penetrating"])
def test_untestable_grasps_are_returned_unchanged(simulators, kind: str) -> None:
    """Nothing touching after the closing, or too deep to be tested: the input is kept, nothing relaxed from it."""
    sim = simulators("shadow", "R_cylinder")
    pose = _ref("R_cylinder", kind)
    res = relax_grasp(sim, pose, rounds=3)
    assert res.chosen == 0 and len(res.closings) == 1 and math.isinf(res.closings[0].score)
    np.testing.assert_array_equal(res.pose, pose)
    if kind == "penetrating":
        assert res.closings[0].relaxed is None
        assert res.closings[0].penetration > sim.cfg.grasp.max_penetration
    else:
        assert res.closings[0].contacts == []


def test_closing_restores_gravity_and_rejects_bad_poses(simulators) -> None:
    sim = simulators("shadow", "R_cylinder")
    before = sim.model.opt.gravity.copy()
    close_grasp(sim, _ref("R_cylinder", "wrap"))
    np.testing.assert_array_equal(sim.model.opt.gravity, before)
    bad = close_grasp(sim, np.full(6 + sim.hand.dof, np.nan))
    assert bad.relaxed is None and math.isinf(bad.score)
    with pytest.raises(ValueError, match="rounds must be >= 0"):
        relax_grasp(sim, _ref("R_cylinder", "wrap"), rounds=-1)


def test_relax_grasps_checks_shapes_and_keeps_order(ref_objects) -> None:
    from dexgys.hands import load_hand

    hand = load_hand("shadow")
    with pytest.raises(ValueError, match=r"poses must be \[M, 28\]"):
        relax_grasps(hand, ref_objects["R_cylinder"], np.zeros((2, 7)))
    poses = np.stack([_ref("R_cylinder", "far"), _tilted_wrap()])
    out, info = relax_grasps(hand, ref_objects["R_cylinder"], poses, rounds=1)
    assert out.shape == poses.shape and len(info) == 2
    np.testing.assert_array_equal(out[0], poses[0])
    assert info[1].chosen == 1
