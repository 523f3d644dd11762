"""Play an exported trajectory in MuJoCo: the hand as built, driven through its actuators, the object in the world.

The scene is the dexgys protocols' (`dexgys.sim.scene.build_scene`: the hand of `dexgys.sim.hand_xml` on a free
root welded to a mocap body, the object free), with the object put at its world pose and gravity off as in the
tests. Each step the mocap body takes the trajectory's wrist pose and the actuators the targets that the robot's
actuator commands give (`dexgys.robot.naming.hand_controls`): what a robot executing the file would do.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from dexgys.hands import HandModel
from dexgys.robot.naming import TrajectoryError, control_map
from dexgys.robot.trajectory import GraspTrajectory, check_object_pose
from dexgys.sim.hand_xml import control_matrix
from dexgys.sim.scene import build_scene


@dataclass
class PlaybackState:
    """The simulated hand at one waypoint: its joints, its root in the object's frame, what touched on the way."""

    phase: str
    time: float
    q: np.ndarray  # [J] joint angles (rad), hand order
    root_in_object: np.ndarray  # [4, 4] hand root pose in the object's frame
    contacts: list[str] = field(default_factory=list)  # hand links touching the object at the waypoint
    touched: list[str] = field(default_factory=list)  # hand links that touched it since the previous waypoint
    object_moved: float = 0.0  # m the object has moved from where it was put
    object_turned: float = 0.0  # deg it has turned


def _pose(qpos7: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(qpos7[3:7], scalar_first=True).as_matrix()
    out[:3, 3] = qpos7[:3]
    return out


def play(
    traj: GraspTrajectory,
    hand: HandModel,
    obj: Any,
    object_pose: np.ndarray,
    sim_cfg: Any,
    decomposition: str | None = None,
    hold_until: str | None = "pregrasp",
    on_step: Callable[[mujoco.MjModel, mujoco.MjData, str], None] | None = None,
) -> list[PlaybackState]:
    """Step the trajectory in MuJoCo; returns the state at each waypoint (the last one after the squeeze).

    Gravity is off, as in the evaluation. The object stays where it was put until the waypoint `hold_until`
    (it stands on its support while the hand comes in; None: free from the start): what the hand touches on the
    way is reported in `touched`, not felt by a floating 0.1 kg object. `on_step(model, data, phase)` is called
    after every step (a renderer's hook).
    """
    world_obj = check_object_pose(object_pose)
    pb = _Playback(traj, hand, obj, world_obj, sim_cfg, decomposition)
    phases = [w.phase for w in traj.waypoints]
    if hold_until is not None and hold_until not in phases:
        raise TrajectoryError(f"hold_until {hold_until!r} is not a waypoint; the trajectory has {phases}")
    release = traj.waypoint(hold_until).time if hold_until is not None else -math.inf
    pb.start()
    m, d = pb.model, pb.data
    dt = m.opt.timestep
    marks = sorted((w.time, w.phase) for w in traj.waypoints)
    k = 0
    while k < len(marks) and marks[k][0] <= 0.0:
        pb.record(marks[k][1])
        k += 1
    steps = int(np.ceil(traj.duration / dt - 1e-9))
    for _ in range(steps):
        pb.step(release)
        phase = marks[min(k, len(marks) - 1)][1]
        if on_step is not None:
            on_step(m, d, phase)
        while k < len(marks) and d.time >= marks[k][0] - 0.5 * dt:
            pb.record(marks[k][1])
            k += 1
    return pb.states


class _Playback:
    """One trajectory being played: the scene, its data, and what the hand touched since the last waypoint."""

    def __init__(
        self,
        traj: GraspTrajectory,
        hand: HandModel,
        obj: Any,
        world_obj: np.ndarray,
        sim_cfg: Any,
        decomposition: str | None,
    ) -> None:
        act = sim_cfg.actuation_for(hand.name)
        self.traj = traj
        self.scene = scene = build_scene(hand, obj, sim_cfg, decomposition)
        self.model = m = scene.model
        self.data = mujoco.MjData(m)
        m.opt.gravity[:] = 0.0
        # The robot's actuator commands -> the targets of the hand-as-built actuators, in the model's actuator order.
        names, _ = control_matrix(hand, act)
        self.ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names])
        if self.ids.min() < 0:
            raise TrajectoryError(f"hand {hand.name!r}: the scene lacks some of the hand's actuators")
        self.rmap = traj.rmap
        self.cmat, self.cbias = control_map(self.rmap, hand, act)
        self.obj_q = np.concatenate(
            [world_obj[:3, 3], Rotation.from_matrix(world_obj[:3, :3]).as_quat(scalar_first=True)]
        )
        self.hand_body = np.zeros(m.nbody, dtype=bool)
        self.hand_body[scene.hand_bodies] = True
        self.touched: set[str] = set()
        self.states: list[PlaybackState] = []

    def command(self, pos: np.ndarray, quat: np.ndarray, q: np.ndarray) -> None:
        """The wrist pose to the mocap body, the joint angles to the actuators (what the robot is sent)."""
        d, s, rmap = self.data, self.scene, self.rmap
        d.mocap_pos[s.mocap_id], d.mocap_quat[s.mocap_id] = pos, quat
        d.ctrl[self.ids] = self.cmat @ rmap.actuators(rmap.joints(q)) + self.cbias

    def start(self) -> None:
        """The hand at the trajectory's first sample, the object at its world pose."""
        d, s = self.data, self.scene
        pos, quat, q = self.traj.sample(0.0)
        d.qpos[s.root_qadr : s.root_qadr + 3] = pos
        d.qpos[s.root_qadr + 3 : s.root_qadr + 7] = quat
        d.qpos[s.hand_qadr] = q
        d.qpos[s.obj_qadr : s.obj_qadr + 7] = self.obj_q
        self.command(pos, quat, q)
        mujoco.mj_forward(self.model, d)

    def step(self, release: float) -> None:
        """One simulation step toward the next sample; before `release` (s) the object is held where it was put."""
        m, d, s = self.model, self.data, self.scene
        dt = m.opt.timestep
        self.command(*self.traj.sample(d.time + dt))
        mujoco.mj_step(m, d)
        if d.time < release - 0.5 * dt:  # held on its support: put back, at rest
            d.qpos[s.obj_qadr : s.obj_qadr + 7] = self.obj_q
            d.qvel[s.obj_dadr : s.obj_dadr + 6] = 0.0
            mujoco.mj_forward(m, d)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise TrajectoryError("the simulation diverged while playing the trajectory")
        self.touched.update(self.touching())

    def touching(self) -> set[str]:
        """The hand links in contact with the object now."""
        m, d, s = self.model, self.data, self.scene
        links = set()
        for i in range(d.ncon):
            b1, b2 = (int(m.geom_bodyid[g]) for g in d.contact[i].geom)
            for a, b in ((b1, b2), (b2, b1)):
                if a == s.obj_body and self.hand_body[b]:
                    links.add(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b))
        return links

    def record(self, phase: str) -> None:
        """The state at waypoint `phase`; what was touched since the previous one starts afresh."""
        d, s, obj_q = self.data, self.scene, self.obj_q
        now = d.qpos[s.obj_qadr : s.obj_qadr + 7]
        obj_pose = _pose(now)
        root = _pose(d.qpos[s.root_qadr : s.root_qadr + 7])
        turned = (
            Rotation.from_quat(now[3:7], scalar_first=True) * Rotation.from_quat(obj_q[3:7], scalar_first=True).inv()
        ).magnitude()
        self.states.append(
            PlaybackState(
                phase,
                float(d.time),
                d.qpos[s.hand_qadr].copy(),
                np.linalg.inv(obj_pose) @ root,
                sorted(self.touching()),
                sorted(self.touched),
                float(np.linalg.norm(now[:3] - obj_q[:3])),
                float(np.degrees(turned)),
            )
        )
        self.touched.clear()
