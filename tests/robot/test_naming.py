"""dexgys joints as the real hand's joints and actuators, and back to the hand-as-built actuators."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dexgys.hands import load_hand
from dexgys.robot.naming import TrajectoryError, control_map, hand_controls, robot_map
from dexgys.sim.config import load_sim_config
from dexgys.sim.hand_xml import control_matrix


@pytest.fixture(scope="module")
def sim_cfg():
    return load_sim_config()


def _random_q(hand, seed: int) -> np.ndarray:
    lo, hi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
    return np.random.default_rng(seed).uniform(lo, hi)


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap"])
def test_joints_round_trip_and_limits(name: str) -> None:
    hand = load_hand(name)
    rmap = robot_map(hand)
    q = _random_q(hand, 0)
    assert np.allclose(rmap.ours(rmap.joints(q)), q)
    assert (rmap.lower <= rmap.upper).all()
    lo, hi = rmap.our_limits()
    mlo, mhi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
    assert (lo >= mlo - 1e-12).all() and (hi <= mhi + 1e-12).all()  # the robot's limits narrow ours


def test_shadow_coupled_actuator_is_the_pair_sum() -> None:
    hand = load_hand("shadow")
    rmap = robot_map(hand)
    q = _random_q(hand, 1)
    rq = dict(zip(rmap.joint_names, rmap.joints(q)))
    cmd = dict(zip(rmap.actuator_names, rmap.actuators(rmap.joints(q))))
    names = hand.joint_names
    assert cmd["rh_A_FFJ0"] == pytest.approx(rq["rh_FFJ2"] + rq["rh_FFJ1"])
    assert cmd["rh_A_FFJ0"] == pytest.approx(q[names.index("robot0:FFJ1")] + q[names.index("robot0:FFJ0")])
    assert rq["rh_FFJ4"] == pytest.approx(-q[names.index("robot0:FFJ3")])  # the reversed knuckle axis
    assert rq["rh_THJ1"] == pytest.approx(-q[names.index("robot0:THJ0")])
    # The real hand's ranges: THJ1 flexes 0..90 deg there (ours -90..0), FFJ3 stops at 1.5708, not 1.571.
    r = rmap.joint_names.index("rh_THJ1")
    assert rmap.lower[r] == pytest.approx(0.0) and rmap.upper[r] == pytest.approx(1.5708)


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap"])
def test_robot_commands_give_the_simulated_hands_targets(name: str, sim_cfg) -> None:
    hand = load_hand(name)
    rmap = robot_map(hand)
    act = sim_cfg.actuation_for(name)
    q = _random_q(hand, 2)
    _, rows = control_matrix(hand, act)
    want = np.array([sum(c * q[j] for j, c in row) for row in rows])
    got = hand_controls(rmap, hand, act, rmap.actuators(rmap.joints(q)))
    assert np.allclose(got, want)
    mat, _ = control_map(rmap, hand, act)
    assert mat.shape == (len(rows), len(rmap.actuator_names))


def test_uncoupled_actuation_has_no_robot_actuator_for_each_joint(sim_cfg) -> None:
    hand = load_hand("shadow")
    act = dataclasses.replace(sim_cfg.actuation_for("shadow"), coupled=False)
    with pytest.raises(TrajectoryError, match="no robot actuator drives the joints of dexgys_act_robot0:FFJ1"):
        control_map(robot_map(hand), hand, act)


def test_hand_without_a_robot_table_is_refused() -> None:
    with pytest.raises(TrajectoryError, match=r"hand 'human' has no \[robot\] naming table"):
        robot_map(load_hand("human"))
