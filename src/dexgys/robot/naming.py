"""dexgys's joint angles as the real hand's joints and actuators (the `[robot]` table of a hand config).

A robot joint angle is `sign * ours + offset`; an actuator's command is the sum of its robot joints' angles (the
Shadow Hand drives each finger's two distal joints as one: rh_A_FFJ0 on rh_FFJ2 + rh_FFJ1). `hand_controls` goes
the other way, from the robot's actuator commands to the targets of the actuators of the hand as built
(`dexgys.sim.hand_xml`), so a trajectory written for the robot can be played in dexgys's simulation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dexgys.errors import DexgysError
from dexgys.hands import HandModel
from dexgys.hands.config import RobotNaming
from dexgys.sim.hand_xml import control_matrix


class TrajectoryError(DexgysError, ValueError):
    """A hand has no robot naming table, a table does not fit the hand, or a trajectory cannot be made or read."""


@dataclass(frozen=True)
class RobotMap:
    """The linear map from our joint vector (hand order) to the robot's joints and actuators."""

    hand: str
    naming: RobotNaming
    joint_matrix: np.ndarray  # [R, J]: robot joints = joint_matrix @ q + joint_offset
    joint_offset: np.ndarray  # [R]
    actuator_matrix: np.ndarray  # [A, R]: actuator commands = actuator_matrix @ robot joints
    lower: np.ndarray  # [R] the robot joints' limits: ours, mapped, within the robot's own range
    upper: np.ndarray

    @property
    def joint_names(self) -> list[str]:
        """The robot's joint names (rows of `joint_matrix`)."""
        return self.naming.joint_names

    @property
    def actuator_names(self) -> list[str]:
        """The robot's actuator names (rows of `actuator_matrix`)."""
        return self.naming.actuator_names

    def joints(self, q: np.ndarray) -> np.ndarray:
        """Robot joint angles [..., R] of our joint angles [..., J] (rad)."""
        return np.asarray(q, dtype=float) @ self.joint_matrix.T + self.joint_offset

    def ours(self, robot_q: np.ndarray) -> np.ndarray:
        """Our joint angles [..., J] of robot joint angles [..., R] (the inverse of `joints`)."""
        return (np.asarray(robot_q, dtype=float) - self.joint_offset) @ self.joint_matrix  # a signed permutation

    def actuators(self, robot_q: np.ndarray) -> np.ndarray:
        """The robot's actuator commands [..., A] of robot joint angles [..., R] (a coupled pair: its sum)."""
        return np.asarray(robot_q, dtype=float) @ self.actuator_matrix.T

    def our_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot joints' limits as our joint limits [J] (a sign of -1 swaps the ends)."""
        ends = np.stack([self.ours(self.lower), self.ours(self.upper)])
        return ends.min(0), ends.max(0)

    def actuator_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The range of each actuator's command that the joint limits allow (sums of the joints' ranges)."""
        return self.actuator_matrix @ self.lower, self.actuator_matrix @ self.upper


def robot_map(hand: HandModel) -> RobotMap:
    """The RobotMap of a hand from its config's `[robot]` table; TrajectoryError if it has none or it misfits."""
    naming = hand.config.robot
    if naming is None:
        raise TrajectoryError(
            f"hand {hand.name!r} has no [robot] naming table in its config "
            f"({hand.config.source}): it is not a robot hand dexgys can export to"
        )
    names = list(hand.joint_names)
    ours = [j.joint for j in naming.joints]
    unknown = [j for j in ours if j not in names]
    missing = [j for j in names if j not in ours]
    if unknown or missing:
        raise TrajectoryError(
            f"hand {hand.name!r}: its [robot] table does not name its joints one for one"
            + (f"; unknown: {unknown}" if unknown else "")
            + (f"; missing: {missing}" if missing else "")
        )
    jm = np.zeros((len(ours), len(names)))
    off = np.zeros(len(ours))
    for r, j in enumerate(naming.joints):
        jm[r, names.index(j.joint)] = j.sign
        off[r] = j.offset
    robot_names = naming.joint_names
    am = np.zeros((len(naming.actuators), len(robot_names)))
    for a, act in enumerate(naming.actuators):
        for rj in act.joints:
            am[a, robot_names.index(rj)] = 1.0
    lo, hi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
    ends = np.stack([jm @ lo + off, jm @ hi + off])  # a sign of -1 swaps a joint's ends
    lower, upper = ends.min(0), ends.max(0)
    for r, j in enumerate(naming.joints):
        if j.range is not None:
            lower[r], upper[r] = max(lower[r], j.range[0]), min(upper[r], j.range[1])
            if lower[r] > upper[r]:
                raise TrajectoryError(
                    f"hand {hand.name!r}: robot joint {j.name!r} range {list(j.range)} does not "
                    f"overlap the model's limits of {j.joint!r}"
                )
    return RobotMap(hand.name, naming, jm, off, am, lower, upper)


def control_map(rmap: RobotMap, hand: HandModel, actuation: Any) -> tuple[np.ndarray, np.ndarray]:
    """(M [nu, A], b [nu]): targets of the hand-as-built actuators (`control_matrix` order) = M @ commands + b.

    Each actuator of the hand as built drives a joint, or a coupled pair's sum; the robot actuator that drives
    the same joints (up to sign) gives its target. TrajectoryError when the two hands' actuators differ.
    """
    names, rows = control_matrix(hand, actuation)
    # The robot actuator a's command, in our joints: sum_r am[a, r] * (sign_r q_j(r) + off_r).
    per_act = rmap.actuator_matrix @ rmap.joint_matrix  # [A, J]
    off = rmap.actuator_matrix @ rmap.joint_offset  # [A]
    mat = np.zeros((len(names), per_act.shape[0]))
    bias = np.zeros(len(names))
    for k, (name, row) in enumerate(zip(names, rows)):
        want = np.zeros(hand.dof)
        for j, c in row:
            want[j] = c
        match = [(a, s) for a in range(per_act.shape[0]) for s in (1.0, -1.0) if np.allclose(per_act[a], s * want)]
        if not match:
            raise TrajectoryError(f"hand {hand.name!r}: no robot actuator drives the joints of {name}")
        a, s = match[0]
        mat[k, a] = s
        bias[k] = -s * off[a]
    return mat, bias


def hand_controls(rmap: RobotMap, hand: HandModel, actuation: Any, commands: np.ndarray) -> np.ndarray:
    """Targets [..., nu] of the hand-as-built actuators (`control_matrix` order) for robot commands [..., A]."""
    mat, bias = control_map(rmap, hand, actuation)
    return np.asarray(commands, dtype=float) @ mat.T + bias
