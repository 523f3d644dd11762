"""Simulated relaxation: lets MuJoCo close the hand on a free object and reads the grasp off where it came to rest.

A grasp that is static-feasible can still torque a free object when a joint-servoed hand closes on it: each
contact pushes with the servo's stiffness times how far it is pressed, not with the balanced forces the pose
was optimised for, and the object turns until the pushes balance. `relax_grasp` closes the hand (pregrasp ->
grasp -> squeeze, gravity off, the grasp test's own phases and controller) and expresses the end state in the
object's frame: the root relative to where the object went, the joints where the object stopped them. The
relaxed grasp starts where the closing ends, so closing it again moves the object less. Each candidate (the
grasp, then each relaxation of the last) is closed once; the one whose closing moves the object least,
relative to the test's tolerances, is kept, and a candidate whose closing leaves nothing touching, that
penetrates too deep to be tested, or whose run diverges, is never kept over the input. No disturbance is
applied: what the `fc` and `gravity6` tests then check (holding under pushes or gravity) is not looked at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from dexgys.sim.config import load_sim_config
from dexgys.sim.coupled import map_onto_hand
from dexgys.sim.protocol import GraspSimulator

DEFAULT_ROUNDS = 3  # relaxations tried after the first closing (chosen on held-out queries, docs/grasping.md)


@dataclass
class Closing:
    """What closing the hand on the free object did: object offset, contacts left, and the relaxed grasp."""

    translation: float  # m, the object's displacement at the end of the squeeze
    rotation: float  # degrees
    contacts: list[str]  # hand links touching the object after the squeeze
    penetration: float  # m, deepest hand-object contact of the grasp or its pregrasp (static)
    relaxed: np.ndarray | None  # [6 + J] the end state in the object's frame (None: diverged or too deep)
    score: float  # max(translation / tolerance, rotation / tolerance); inf: not keepable


@dataclass
class RelaxResult:
    """The kept grasp, which candidate it is (0: the input) and each candidate's closing."""

    pose: np.ndarray
    chosen: int
    closings: list[Closing] = field(default_factory=list)


def _wxyz_rotation(q: np.ndarray) -> Rotation:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def close_grasp(sim: GraspSimulator, pose: np.ndarray) -> Closing:
    """Close the hand of `sim` on its free object (gravity off) from grasp `pose` [6 + J]; see the module."""
    cfg, m, d, s = sim.cfg, sim.model, sim.data, sim.scene
    pose = np.asarray(pose, dtype=float).reshape(-1)
    inf = math.inf
    if pose.shape[0] != 6 + sim.hand.dof or not np.isfinite(pose).all():
        return Closing(inf, inf, [], inf, None, inf)
    pose, _ = map_onto_hand(sim.hand, pose, sim.act)
    ph = sim.phases(pose)
    depth = max(sim.static_depths(ph))  # leaves the pregrasp state, where the approach starts
    if depth > cfg.grasp.max_penetration:
        return Closing(inf, inf, [], depth, None, inf)
    gravity = m.opt.gravity.copy()
    m.opt.gravity[:] = 0.0
    try:
        ok = sim.approach(ph)
        ok = ok and sim.squeeze(ph)
    finally:
        m.opt.gravity[:] = gravity
    if not ok:
        return Closing(inf, inf, [], depth, None, inf)
    dt, dr = sim.object_offset()
    contacts, _ = sim.hand_object_contacts()
    r_obj = _wxyz_rotation(d.qpos[s.obj_qadr + 3 : s.obj_qadr + 7])
    p_obj = d.qpos[s.obj_qadr : s.obj_qadr + 3]
    r_root = _wxyz_rotation(d.qpos[s.root_qadr + 3 : s.root_qadr + 7])
    p_root = d.qpos[s.root_qadr : s.root_qadr + 3]
    q = np.clip(d.qpos[s.hand_qadr], sim.lower, sim.upper)
    relaxed = np.concatenate([r_obj.inv().apply(p_root - p_obj), (r_obj.inv() * r_root).as_rotvec(), q])
    score = max(dt / cfg.dexgys_fc.max_translation, dr / cfg.dexgys_fc.max_rotation) if contacts else inf
    return Closing(dt, dr, contacts, depth, relaxed, score)


def relax_grasp(sim: GraspSimulator, pose: np.ndarray, rounds: int = DEFAULT_ROUNDS) -> RelaxResult:
    """The grasp among `pose` and its first `rounds` relaxations whose closing moves the object least."""
    if rounds < 0:
        raise ValueError(f"rounds must be >= 0, got {rounds}")
    pose = np.asarray(pose, dtype=float).reshape(-1)
    candidates, closings = [pose], []
    for k in range(rounds + 1):
        c = close_grasp(sim, candidates[k])
        closings.append(c)
        if k == rounds or c.relaxed is None or not c.contacts:
            break
        candidates.append(c.relaxed)
    # Ties (two unkeepable candidates included) go to the earlier one: the input unless a relaxation is better.
    chosen = min(range(len(closings)), key=lambda i: (closings[i].score, i))
    return RelaxResult(pose=candidates[chosen].copy(), chosen=chosen, closings=closings)


def relax_grasps(
    hand: Any,
    obj: Any,
    poses: np.ndarray,
    rounds: int = DEFAULT_ROUNDS,
    cfg: Any = None,
    decomposition: str | None = None,
) -> tuple[np.ndarray, list[RelaxResult]]:
    """Relaxed grasps [M, 6 + J] of `obj` (an ObjectAsset) and each one's RelaxResult; one model for all."""
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6 + hand.dof:
        raise ValueError(f"poses must be [M, {6 + hand.dof}], got {tuple(poses.shape)}")
    sim = GraspSimulator(hand, obj, cfg if cfg is not None else load_sim_config(None), decomposition)
    results = [relax_grasp(sim, p, rounds) for p in poses]
    out = np.stack([r.pose for r in results]) if results else poses.copy()
    return out, results
