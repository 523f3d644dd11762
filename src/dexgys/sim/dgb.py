"""dgb-fc: DexGraspBench's force-closure evaluation, ported rule by rule (github.com/JYChen18/DexGraspBench).

Read at main @1e7a5a6 (src/util/hand_util.py `MjHO`, src/task/eval_func/base.py `BaseEval`,
src/task/eval_func/fc_mocap.py `fcMocapEval`, config/task/eval.yaml) and, for methods that output one grasp
pose, its `baseline` branch @9c961a4 (src/task/convert_format.py `DGN`). Every number is in `[dgb_fc]` of the
simulation config; docs/evaluation.md has the rule-by-rule table and tests/sim/test_dgb.py checks each rule.

What is dexgys's own here, and says so: the hand is dexgys's (its collision geometry and joints, driven as
`[actuation.<hand>]` builds it), a pose is first mapped onto the hand's joint limits and couplings, and the six
directions start from one copy of the post-squeeze state instead of six identical replays (MuJoCo is
deterministic, so the state is bit for bit the one a replay reaches: `replay=True` replays, and a test checks
that the verdicts are the same).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from dexgys.hands import HandModel
from dexgys.sim.config import Actuation, SimConfig
from dexgys.sim.coupled import map_onto_hand, mark_uncoupled
from dexgys.sim.hand_xml import control_matrix, hand_xml
from dexgys.sim.result import INVALID_POSE, NO_CONTACT, PENETRATION, SLIP, UNSTABLE, SimResult
from dexgys.sim.scene import SceneError, object_pieces

PROTOCOL = "dgb-fc"
PREFIX = "child-"  # hand_util.py:15: MjHO.hand_prefix
# fc_mocap.py:15-24: the push directions, in this order.
PUSH_DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("-x", (-1.0, 0.0, 0.0)),
    ("+x", (1.0, 0.0, 0.0)),
    ("-y", (0.0, -1.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)),
    ("-z", (0.0, 0.0, -1.0)),
    ("+z", (0.0, 0.0, 1.0)),
)
_MIN_PIECE_VOLUME = 1e-10


@dataclass
class DgbScene:
    """The compiled model and the addresses the test uses."""

    model: mujoco.MjModel
    hand_qadr: np.ndarray  # qpos addresses of the hand joints, in hand.joint_names order
    obj_body: int
    hand_body_ids: np.ndarray  # bodies counted as hand by base.py/hand_util.py (world < id < mocap)
    n_pieces: int


def object_density(obj: Any, mass: float) -> float:
    """base.py:29-31: the density that gives the object `mass` over its mesh volume (kg/m^3)."""
    mesh = obj.mesh
    vol = float(mesh.volume) if mesh.is_volume else float(mesh.convex_hull.volume)
    if not np.isfinite(vol) or vol <= 0:
        raise SceneError(f"object {getattr(obj, 'obj_id', '?')}: mesh encloses no volume")
    return mass / vol


def build_dgb_scene(
    hand: HandModel, obj: Any, cfg: SimConfig, act: Actuation, decomposition: str | None = None
) -> DgbScene:
    """The scene MjHO builds (hand_util.py:17-85), with dexgys's hand and object."""
    d = cfg.dgb_fc
    spec = mujoco.MjSpec()
    spec.option.timestep = d.timestep  # hand_util.py:33
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # :34
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_GRAVITY  # :35
    child = mujoco.MjSpec.from_string(hand_xml(hand, act))
    for g in child.geoms:  # :106-111, hand geoms only
        g.solimp[:3] = list(d.hand_solimp)
        g.solref[:2] = list(d.hand_solref)
    frame = spec.worldbody.add_frame()  # :113-116
    root = frame.attach_body(child.worldbody, PREFIX, "")
    root.add_freejoint(name="hand_freejoint")  # :119
    spec.worldbody.add_body(name="mocap_body", mocap=True)  # :120
    weld = spec.add_equality(
        type=mujoco.mjtEq.mjEQ_WELD,
        name1="mocap_body",
        name2=f"{PREFIX}world",  # :121-128
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        solimp=list(d.weld_solimp),
    )
    # anchor 0, relative pose 0 (taken from qpos0: the identity), torque scale 1; MuJoCo 4 has one more slot.
    weld.data = [0.0] * 10 + [1.0] + [0.0] * (len(weld.data) - 11)
    body = spec.worldbody.add_body(name="object")  # :131-168
    body.add_freejoint(name="obj_freejoint")
    density = object_density(obj, d.object_mass)
    pieces = [
        p
        for p in object_pieces(obj, decomposition or d.decomposition)
        if len(p.vertices) >= 4 and p.convex_hull.volume > _MIN_PIECE_VOLUME
    ]
    if not pieces:
        raise SceneError(f"object {getattr(obj, 'obj_id', '?')}: no convex piece with volume")
    for i, piece in enumerate(pieces):
        mesh = spec.add_mesh(name=f"convex_piece_{i:03d}")
        mesh.uservert = np.asarray(piece.vertices, dtype=np.float32).ravel()
        mesh.userface = np.asarray(piece.faces, dtype=np.int32).ravel()
        body.add_geom(
            name=f"object_collision_{i:03d}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name, density=density
        )
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC  # :171-176
    spec.option.noslip_iterations = d.noslip_iterations
    spec.option.impratio = d.impratio
    for g in spec.geoms:
        g.friction[:2] = list(d.friction)
        g.condim = d.condim
    spec.add_key()  # :57
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SceneError(
            f"MuJoCo could not compile hand {hand.name!r} with object {getattr(obj, 'obj_id', '?')}: {exc}"
        ) from exc
    jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, PREFIX + n) for n in hand.joint_names]
    if min(jid) < 0:
        raise SceneError(f"hand {hand.name!r}: joints missing from the dgb-fc scene")
    obj_body = model.nbody - 1  # hand_util.py:197 object_id
    mocap = model.nbody - 2  # :198 hand_id (the mocap body)
    return DgbScene(
        model=model,
        hand_qadr=model.jnt_qposadr[jid].copy(),
        obj_body=obj_body,
        hand_body_ids=np.arange(0, mocap),
        n_pieces=len(pieces),
    )


def root_qpos(pose: np.ndarray) -> np.ndarray:
    """[t, quaternion (w, x, y, z)] of a dexgys pose's root: the first seven numbers of a DexGraspBench qpos."""
    return np.concatenate([pose[:3], Rotation.from_rotvec(pose[3:6]).as_quat(scalar_first=True)])


def single_pose_qpos(hand: HandModel, pose: np.ndarray, cfg: SimConfig) -> dict[str, np.ndarray]:
    """pregrasp/grasp/squeeze qpos (7 + J, hand joint order) of one pose by the baseline branch's DGN rule.

    convert_format.py:91-94 (baseline): the same root; pregrasp joints x pregrasp_scale, squeeze joints x
    squeeze_scale (the squeeze targets may lie past the joint limits: the actuators then press the limits).
    """
    d = cfg.dgb_fc
    root = root_qpos(pose)
    q = np.asarray(pose[6:], dtype=float)
    return {
        "pregrasp_qpos": np.concatenate([root, q * d.pregrasp_scale]),
        "grasp_qpos": np.concatenate([root, q]),
        "squeeze_qpos": np.concatenate([root, q * d.squeeze_scale]),
    }


def delta_qpos(qpos1: np.ndarray, qpos2: np.ndarray) -> tuple[float, float]:
    """rot_util.py:46-55 `np_get_delta_qpos`: translation (m) and rotation (degrees) between two free poses."""
    delta_pos = float(np.linalg.norm(qpos1[:3] - qpos2[:3]))
    w1, v1 = qpos1[3], -np.asarray(qpos1[4:7])  # transforms3d qinverse of a unit quaternion
    w2, v2 = qpos2[3], np.asarray(qpos2[4:7])
    w = w2 * w1 - float(v2 @ v1)  # scalar part of qmult(q2, q1^-1)
    if abs(w) > 1:
        w = 1.0
    return delta_pos, float(np.degrees(2 * np.arccos(w)))


class DgbFcSimulator:
    """DexGraspBench's fc test of grasps of one hand on one object; one model, one MjData."""

    protocol = PROTOCOL

    def __init__(self, hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None) -> None:
        self.hand, self.cfg = hand, cfg
        self.act = cfg.actuation_for(hand.name)
        self.scene = build_dgb_scene(hand, obj, cfg, self.act, decomposition)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self._saved = mujoco.MjData(self.model)
        names, rows = control_matrix(hand, self.act)
        m = self.model
        self._ctrl_index = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, PREFIX + n) for n in names])
        if self._ctrl_index.min() < 0 or len(names) != m.nu:
            raise SceneError(f"hand {hand.name!r}: actuators of the dgb-fc scene do not match its actuation")
        self._ctrl = np.zeros((m.nu, hand.dof))
        for k, row in zip(self._ctrl_index, rows):
            for j, c in row:
                self._ctrl[k, j] = c
        self._hand_body = np.zeros(m.nbody, dtype=bool)
        self._hand_body[self.scene.hand_body_ids] = True
        self._body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(m.nbody)]
        self._obj_geoms = np.array([m.geom_bodyid[g] == self.scene.obj_body for g in range(m.ngeom)])

    # ----- MjHO's state helpers ---------------------------------------------------------------------------
    def _qpos2ctrl(self, hand_qpos: np.ndarray) -> np.ndarray:
        """hand_util.py:179-183 `_qpos2ctrl`: actuator targets of a hand qpos (a coupled pair: its sum)."""
        return self._ctrl @ hand_qpos[7:]

    def reset(self, hand_qpos: np.ndarray) -> None:
        """hand_util.py:260-272 `reset_pose_qpos`: the keyframe set to the hand qpos and the object's pose."""
        m, d, s = self.model, self.data, self.scene
        qpos = np.zeros(m.nq)
        qpos[:7] = hand_qpos[:7]
        qpos[s.hand_qadr] = hand_qpos[7:]
        qpos[-7:] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)  # obj_pose: dexgys objects sit at their origin
        m.key_qpos[0] = qpos
        m.key_ctrl[0] = self._qpos2ctrl(hand_qpos)
        m.key_qvel[0] = 0
        m.key_act[0] = 0
        m.key_mpos[0] = hand_qpos[:3]
        m.key_mquat[0] = hand_qpos[3:7]
        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_forward(m, d)

    def contacts(self, hand_qpos: np.ndarray, margin: float = 0.0) -> tuple[list[tuple[str, float]], list[float]]:
        """hand_util.py:188-254 `get_contact_info`: (hand link, distance) of hand-object contacts, self distances.

        The object's geoms get `margin` (and gap) while the pose is reset, then 0 again, as there.
        """
        m, d = self.model, self.data
        m.geom_margin[self._obj_geoms] = margin
        m.geom_gap[self._obj_geoms] = margin
        try:
            self.reset(hand_qpos)
        finally:
            m.geom_margin[self._obj_geoms] = 0.0
            m.geom_gap[self._obj_geoms] = 0.0
        ho, hh = [], []
        ob = self.scene.obj_body
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom[0]]), int(m.geom_bodyid[c.geom[1]])
            if (self._hand_body[b1] and b2 == ob) or (self._hand_body[b2] and b1 == ob):
                link = self._body_names[b1 if b2 == ob else b2].removeprefix(PREFIX)
                ho.append((link, float(c.dist)))
            elif self._hand_body[b1] and self._hand_body[b2]:
                hh.append(float(c.dist))
        return ho, hh

    def interpolate(self, qpos1: np.ndarray, qpos2: np.ndarray) -> None:
        """hand_util.py:274-292 `control_hand_with_interp`: mocap and targets stepped linearly (10 x 10 steps)."""
        dgb = self.cfg.dgb_fc
        m, d = self.model, self.data
        n = dgb.interp_steps
        slerp = Slerp([0, 1], Rotation.from_quat([qpos1[3:7], qpos2[3:7]], scalar_first=True))
        trans = np.linspace(qpos1[:3], qpos2[:3], n + 1)[1:]
        quats = slerp(np.linspace(0, 1, n + 1))[1:].as_quat(scalar_first=True)
        ctrl = np.linspace(self._qpos2ctrl(qpos1), self._qpos2ctrl(qpos2), n + 1)[1:]
        for j in range(n):
            d.mocap_pos[0] = trans[j]
            d.mocap_quat[0] = quats[j]
            d.ctrl[:] = ctrl[j]
            mujoco.mj_forward(m, d)
            for _ in range(dgb.interp_substeps):
                mujoco.mj_step(m, d)

    def _finite(self) -> bool:
        d = self.data
        return bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())

    def _close(self, q: dict[str, np.ndarray]) -> None:
        """fc_mocap.py:25-43: reset to the pregrasp, then pregrasp -> grasp and grasp -> squeeze."""
        self.reset(q["pregrasp_qpos"])
        self.interpolate(q["pregrasp_qpos"], q["grasp_qpos"])
        self.interpolate(q["grasp_qpos"], q["squeeze_qpos"])

    # ----- the test -----------------------------------------------------------------------------------------
    def run(self, pose: np.ndarray | Any, stop_early: bool = True, replay: bool = False) -> SimResult:
        """Simulate one pose [6 + J] (m, axis-angle, rad): base.py:100-150 with fc_mocap.py's pushes.

        The test ends at the first direction that fails, as DexGraspBench's does (`stop_early` is accepted for
        the common interface and changes nothing). `replay` replays pregrasp -> squeeze for every direction as
        DexGraspBench does instead of copying the post-squeeze state (same verdicts, slower).
        """
        pose = np.asarray(pose, dtype=float).reshape(-1)
        res = SimResult(success=False, protocol=PROTOCOL)
        if pose.shape[0] != 6 + self.hand.dof or not np.isfinite(pose).all():
            res.failure_reason = INVALID_POSE
            res.detail = (
                f"pose must be {6 + self.hand.dof} finite numbers for hand {self.hand.name!r}, "
                f"got {pose.shape[0]}" + ("" if np.isfinite(pose).all() else " with non-finite values")
            )
            return res
        dgb = self.cfg.dgb_fc
        mapped, res.coupling_error = map_onto_hand(self.hand, pose, self.act)
        q = single_pose_qpos(self.hand, mapped, self.cfg)
        # Reported, not judged (base.py:57-99): deepest hand-object contact of the grasp within the margin.
        ho, _ = self.contacts(q["grasp_qpos"], margin=dgb.contact_margin)
        res.sim_penetration = max([0.0] + [-dist for _, dist in ho])
        # base.py:110-124: the pregrasp may not penetrate the object, nor the hand itself, by more than 1 cm.
        ho, hh = self.contacts(q["pregrasp_qpos"])
        ho_dist = min([dist for _, dist in ho], default=0.0)
        hh_dist = min(hh, default=0.0)
        if ho_dist < -dgb.max_penetration or hh_dist < -dgb.max_penetration:
            res.failure_reason = PENETRATION
            what = "the object" if ho_dist <= hh_dist else "the hand itself"
            res.detail = (
                f"pregrasp penetrates {what} by {100 * -min(ho_dist, hh_dist):.2f} cm "
                f"(> {100 * dgb.max_penetration:.2f} cm)"
            )
            return res
        pre_obj = self.data.qpos[-7:].copy()  # base.py:127
        m, d = self.model, self.data
        if not replay:
            self._close(q)
            if not self._finite():
                res.failure_reason, res.detail = UNSTABLE, "simulation diverged while closing the hand"
                return res
            mujoco.mj_copyData(self._saved, m, d)
            res.contacts = self._touching()
            res.n_contacts = len(res.contacts)
        force = dgb.push_acceleration * dgb.object_mass
        for name, direction in PUSH_DIRECTIONS:  # fc_mocap.py:24-65
            if replay:
                self._close(q)
                if name == PUSH_DIRECTIONS[0][0]:
                    res.contacts = self._touching()
                    res.n_contacts = len(res.contacts)
            else:
                mujoco.mj_copyData(d, m, self._saved)
            d.xfrc_applied[-1] = 0.0
            d.xfrc_applied[-1, :3] = force * np.asarray(direction)
            ok, dt, dr = True, 0.0, 0.0
            for _ in range(dgb.push_checks):
                for _ in range(dgb.push_check_steps):
                    mujoco.mj_step(m, d)
                if not self._finite():
                    res.direction_success[name] = False
                    res.failure_reason, res.detail = UNSTABLE, f"simulation diverged under the {name} push"
                    return res
                dt, dr = delta_qpos(pre_obj, d.qpos[-7:])
                ok = dt < dgb.max_translation and dr < dgb.max_rotation
                if not ok:
                    break
            res.direction_success[name], res.translation[name], res.rotation[name] = ok, dt, dr
            if not ok:
                break
        res.success = all(res.direction_success.values()) and len(res.direction_success) == len(PUSH_DIRECTIONS)
        res.success_all = res.success
        res.success_any = any(res.direction_success.values())
        if not res.success:
            failed = next(k for k, v in res.direction_success.items() if not v)
            res.failure_reason = NO_CONTACT if not res.contacts else SLIP
            res.detail = (
                f"object left the tolerance under the {failed} push ({100 * res.translation[failed]:.1f} cm, "
                f"{res.rotation[failed]:.1f} deg)"
            )
            mark_uncoupled(res)
        return res

    def _touching(self) -> list[str]:
        """Hand links in contact with the object now."""
        m, d, ob = self.model, self.data, self.scene.obj_body
        out: set[str] = set()
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom[0]]), int(m.geom_bodyid[c.geom[1]])
            if b1 == ob and self._hand_body[b2]:
                out.add(self._body_names[b2].removeprefix(PREFIX))
            elif b2 == ob and self._hand_body[b1]:
                out.add(self._body_names[b1].removeprefix(PREFIX))
        return sorted(out)
