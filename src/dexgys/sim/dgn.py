"""dgn-gravity6: DexGraspNet's grasp validation, ported to MuJoCo rule by rule (github.com/PKU-EPIC/DexGraspNet).

Read at @bdb423c: grasp_generation/scripts/validate_grasps.py (the contraction of the fingers toward the object
and the verdict) and grasp_generation/utils/isaac_validator.py (the Isaac Gym scene). DexGYS's maintainers
answer "how was success measured" with this script (their issues #5 and #11). Every number is in
`[dgn_gravity6]` of the simulation config; docs/evaluation.md has the rule-by-rule table.

1. Contraction (validate_grasps.py:91-126): per hand link, the surface point deepest toward the object; if it
   lies within `thres_cont` of the surface (or inside), its target is `dis_move` further along the object's
   normal; the joints take one gradient step of `grad_move` on the squared distance to the targets, which
   moves each contact `dis_move` into the object.
2. Simulation (isaac_validator.py): the hand fixed at the grasp pose, its joints starting at and servoed to the
   contracted angles (stiffness 1000, damping 0), the object free (density 500, its convex pieces), friction
   3, for 100 frames of 1/60 s; six runs, the scene turned so that gravity (9.8, -y) points along each of
   -y, +y, -x, +x, +z, -z of the object frame, in that order (here: gravity turned instead of the scene).
3. Verdict (isaac_validator.py:286-303, validate_grasps.py:176-181): a direction holds if any hand-object
   contact remains at the end; the grasp is valid if all six hold (`aggregate = "all"`; the paper's text reads
   "at least one": `aggregate = "any"`) and its penetration energy E_pen is below 1 mm.

Where MuJoCo is not PhysX, the choices are dexgys's and named in the config: MuJoCo steps per PhysX substep
(an explicit position servo of stiffness 1000 needs about 1 ms), condim 3, PhysX's contact distance (the sum of
two shapes' contact offsets, 2 cm) as the contact test, and, for hands whose model has no joint armature, a floor
on it. Isaac Gym itself does not run here (and not reliably on current GPUs), so this port is validated
against hand-computed cases (tests/sim/test_dgn.py), not against a run of the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dexgys.hands import HandModel
from dexgys.sim.config import Actuation, SimConfig
from dexgys.sim.coupled import map_onto_hand, mark_uncoupled
from dexgys.sim.hand_xml import control_matrix, hand_spec
from dexgys.sim.result import INVALID_POSE, NO_CONTACT, PENETRATION, SLIP, UNSTABLE, SimResult
from dexgys.sim.scene import SceneError, object_pieces

PROTOCOL = "dgn-gravity6"
# isaac_validator.py:108-134, in this order: the scene turned by each rotation under world gravity -y is the
# object under gravity R^-1 (0, -1, 0).
_TEST_ROTATIONS = (
    Rotation.identity(),
    Rotation.from_rotvec([0, 0, np.pi]),
    Rotation.from_rotvec([0, 0, np.pi / 2]),
    Rotation.from_rotvec([0, 0, -np.pi / 2]),
    Rotation.from_rotvec([np.pi / 2, 0, 0]),
    Rotation.from_rotvec([-np.pi / 2, 0, 0]),
)
GRAVITY_DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("-y", (0.0, -1.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)),
    ("-x", (-1.0, 0.0, 0.0)),
    ("+x", (1.0, 0.0, 0.0)),
    ("+z", (0.0, 0.0, 1.0)),
    ("-z", (0.0, 0.0, -1.0)),
)
ARMATURE_FLOOR = 0.001  # kg m^2: dexgys's floor for hands whose model has none (an explicit servo needs inertia)
_MIN_PIECE_VOLUME = 1e-10


def _check_directions() -> None:
    for rot, (_, d) in zip(_TEST_ROTATIONS, GRAVITY_DIRECTIONS):
        assert np.allclose(rot.inv().apply([0.0, -1.0, 0.0]), d, atol=1e-12)


_check_directions()


def contraction(hand: HandModel, obj: Any, pose: np.ndarray, cfg: SimConfig, seed: int = 0) -> np.ndarray:
    """The contracted joint angles [J] of validate_grasps.py:91-126 for one pose [6 + J]."""
    g = cfg.dgn_gravity6
    dtype = torch.float64
    q = torch.tensor(pose[6:], dtype=dtype, requires_grad=True)
    root = torch.tensor(pose[:6], dtype=dtype)
    link, local, _ = hand.surface_samples(g.surface_points, seed)
    pts = hand.surface_points(torch.cat([root, q])[None], n=g.surface_points, seed=seed)[0]  # [N, 3]
    d, normal = obj.signed_distance(pts.detach().to(torch.float64))
    inside = -d.to(dtype)  # DexGraspNet's sign: inside positive
    normal = normal.to(dtype)
    loss = torch.zeros((), dtype=dtype)
    for lk in torch.unique(link):
        sel = torch.nonzero(link == lk).squeeze(1)
        i = sel[int(torch.argmax(inside[sel]))]  # validate_grasps.py:106 argmax over the link's points
        if bool(-inside[i] < g.thres_cont):  # :113 admitted contact
            target = pts[i].detach() + normal[i] * g.dis_move  # :120 (normals point out of the object)
            loss = loss + ((target - pts[i]) ** 2).sum()  # :121-122
    if not loss.requires_grad:
        return pose[6:].copy()
    (grad,) = torch.autograd.grad(loss, q)
    return (q + grad * g.grad_move).detach().numpy()  # :124-126, joints only


def penetration_energy(hand: HandModel, obj: Any, pose: np.ndarray, cfg: SimConfig, seed: int = 0) -> float:
    """DexGraspNet's E_pen (utils/energy.py:34-39): object surface points' depths inside the hand, summed (m)."""
    n = cfg.dgn_gravity6.penetration_points
    pts, _, _ = obj.sample_points(n, seed)
    p = torch.as_tensor(np.asarray(pts), dtype=torch.float64)[None]
    d = hand.signed_distance(p.to(hand.dtype), torch.as_tensor(pose, dtype=hand.dtype)[None])[0]
    return float(torch.relu(-d.double()).sum())


@dataclass
class DgnScene:
    """The compiled model and the addresses the validator uses."""

    model: mujoco.MjModel
    hand_qadr: np.ndarray
    hand_dadr: np.ndarray
    obj_qadr: int
    obj_body: int
    obj_geoms: np.ndarray
    hand_body: np.ndarray  # bool per body
    ctrl: np.ndarray  # [nu, J]


def _actuation(hand: HandModel, cfg: SimConfig) -> Actuation:
    g = cfg.dgn_gravity6
    base = cfg.actuation_for(hand.name)
    has_armature = float(np.max(hand.mj_model.dof_armature, initial=0.0)) > 0
    # Isaac Gym keeps the model's joint armature and friction and drives every joint with stiffness 1000 and
    # damping 0 (isaac_validator.py:150-154); the coupled hand keeps its couplings (Isaac imports MJCF tendons).
    return Actuation(
        kp=g.stiffness,
        kv=g.drive_damping,
        forcerange=None,
        armature=None if has_armature else ARMATURE_FLOOR,
        damping=0.0,
        frictionloss=None,
        coupled=base.coupled,
    )


def build_dgn_scene(hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None) -> DgnScene:
    """Hand fixed to a mocap body (fix_base_link, disable_gravity), object free with density 500."""
    g = cfg.dgn_gravity6
    act = _actuation(hand, cfg)
    spec = mujoco.MjSpec()
    spec.option.timestep = g.frame_dt / (g.substeps * g.steps_per_substep)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, 0.0]
    child = hand_spec(hand, act, per_joint=True)
    for geom in child.geoms:
        geom.friction = [g.friction, 0.005, 0.0001]
        geom.condim = g.condim
    mocap = spec.worldbody.add_body(name="dgn_mocap", mocap=True)
    root = mocap.add_frame().attach_body(child.worldbody, "hand-", "")
    stack = [root]
    while stack:  # disable_gravity on the hand asset
        b = stack.pop()
        b.gravcomp = 1.0
        stack.extend(b.bodies)
    body = spec.worldbody.add_body(name="dgn_object")
    body.add_freejoint(name="dgn_object_free")
    pieces = [
        p
        for p in object_pieces(obj, decomposition or g.decomposition)
        if len(p.vertices) >= 4 and p.convex_hull.volume > _MIN_PIECE_VOLUME
    ]
    if not pieces:
        raise SceneError(f"object {getattr(obj, 'obj_id', '?')}: no convex piece with volume")
    for i, piece in enumerate(pieces):
        mesh = spec.add_mesh(name=f"dgn_piece{i}")
        mesh.uservert = np.asarray(piece.vertices, dtype=np.float32).ravel()
        mesh.userface = np.asarray(piece.faces, dtype=np.int32).ravel()
        body.add_geom(
            name=f"dgn_piece{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh.name,
            density=g.density,
            friction=[g.friction, 0.005, 0.0001],
            condim=g.condim,
        )
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SceneError(
            f"MuJoCo could not compile hand {hand.name!r} with object {getattr(obj, 'obj_id', '?')}: {exc}"
        ) from exc
    jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "hand-" + n) for n in hand.joint_names]
    ob = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "dgn_object")
    hand_body = np.zeros(model.nbody, dtype=bool)
    mocap_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "dgn_mocap")
    for b in range(model.nbody):
        a = b
        while a > 0 and a != mocap_id:
            a = int(model.body_parentid[a])
        hand_body[b] = a == mocap_id and b != mocap_id
    names, rows = control_matrix(hand, act, per_joint=True)
    ctrl = np.zeros((model.nu, hand.dof))
    for name, row in zip(names, rows):
        k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "hand-" + name)
        for j, c in row:
            ctrl[k, j] = c
    fj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "dgn_object_free")
    return DgnScene(
        model=model,
        hand_qadr=model.jnt_qposadr[jid].copy(),
        hand_dadr=model.jnt_dofadr[jid].copy(),
        obj_qadr=int(model.jnt_qposadr[fj]),
        obj_body=ob,
        obj_geoms=np.array([model.geom_bodyid[i] == ob for i in range(model.ngeom)]),
        hand_body=hand_body,
        ctrl=ctrl,
    )


class DgnGravity6Simulator:
    """DexGraspNet's validation of grasps of one hand on one object; one model, one MjData."""

    protocol = PROTOCOL

    def __init__(self, hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None) -> None:
        self.hand, self.obj, self.cfg = hand, obj, cfg
        self.act = cfg.actuation_for(hand.name)
        self.scene = build_dgn_scene(hand, obj, cfg, decomposition)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)

    def _start(self, pose: np.ndarray, q: np.ndarray, direction: tuple[float, float, float]) -> None:
        """add_env (isaac_validator.py:136-206): hand at the pose, joints at q and servoed to q, object at rest."""
        m, d, s = self.model, self.data, self.scene
        mujoco.mj_resetData(m, d)
        d.mocap_pos[0] = pose[:3]
        d.mocap_quat[0] = Rotation.from_rotvec(pose[3:6]).as_quat(scalar_first=True)
        d.qpos[s.hand_qadr] = q
        d.qpos[s.obj_qadr : s.obj_qadr + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        d.ctrl[:] = s.ctrl @ q
        m.opt.gravity[:] = self.cfg.dgn_gravity6.gravity * np.asarray(direction)
        mujoco.mj_forward(m, d)

    def touching(self) -> bool:
        """Any hand-object pair within PhysX's contact distance (2 x contact_offset) now (run_sim's contact test)."""
        m, d, s = self.model, self.data, self.scene
        reach = 2.0 * self.cfg.dgn_gravity6.contact_offset
        margin, gap = m.geom_margin.copy(), m.geom_gap.copy()
        m.geom_margin[s.obj_geoms] = reach
        m.geom_gap[s.obj_geoms] = reach
        try:
            mujoco.mj_collision(m, d)
            found = False
            for i in range(d.ncon):
                b1, b2 = int(m.geom_bodyid[d.contact[i].geom[0]]), int(m.geom_bodyid[d.contact[i].geom[1]])
                if (b1 == s.obj_body and s.hand_body[b2]) or (b2 == s.obj_body and s.hand_body[b1]):
                    found = True
                    break
        finally:
            m.geom_margin[:], m.geom_gap[:] = margin, gap
            mujoco.mj_forward(m, d)
        return found

    def run_direction(
        self, pose: np.ndarray, q: np.ndarray, direction: tuple[float, float, float], early: bool
    ) -> tuple[bool | None, float]:
        """One of the six runs: whether contact remains after `sim_steps` frames (None: diverged), and the drop (m)."""
        g = self.cfg.dgn_gravity6
        m, d, s = self.model, self.data, self.scene
        self._start(pose, q, direction)
        per_frame = g.substeps * g.steps_per_substep
        lost = 0
        for frame in range(g.sim_steps):
            for _ in range(per_frame):
                mujoco.mj_step(m, d)
            if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
                return None, float("nan")
            # dexgys's early end: an object out of reach for 3 checks of 10 frames (0.5 s of free fall, > 1 m)
            # cannot be caught again; tests/sim/test_dgn.py checks it against the full run.
            if early and frame % 10 == 9 and frame + 1 < g.sim_steps:
                lost = 0 if self.touching() else lost + 1
                if lost >= 3:
                    break
        drop = float(np.linalg.norm(d.qpos[s.obj_qadr : s.obj_qadr + 3]))
        return (lost < 3 and self.touching()), drop

    def run(self, pose: np.ndarray | Any, stop_early: bool = False, early_end: bool = True) -> SimResult:
        """Validate one pose [6 + J]: contraction, six gravity runs, contact verdict and E_pen filter.

        `stop_early` stops at the first direction that decides the aggregate (as `GraspSimulator.run` does);
        `early_end` ends a direction once the object has fallen out of reach (the verdict is the full run's).
        """
        g = self.cfg.dgn_gravity6
        pose = np.asarray(pose, dtype=float).reshape(-1)
        res = SimResult(success=False, protocol=PROTOCOL)
        if pose.shape[0] != 6 + self.hand.dof or not np.isfinite(pose).all():
            res.failure_reason = INVALID_POSE
            res.detail = (
                f"pose must be {6 + self.hand.dof} finite numbers for hand {self.hand.name!r}, "
                f"got {pose.shape[0]}" + ("" if np.isfinite(pose).all() else " with non-finite values")
            )
            return res
        pose, res.coupling_error = map_onto_hand(self.hand, pose, self.act)
        e_pen = penetration_energy(self.hand, self.obj, pose, self.cfg)
        res.penetration_energy = e_pen
        q = contraction(self.hand, self.obj, pose, self.cfg)
        self._start(pose, q, (0.0, 0.0, 0.0))
        res.contacts = self._links_touching()
        res.n_contacts = len(res.contacts)
        for name, direction in GRAVITY_DIRECTIONS:
            held, drop = self.run_direction(pose, q, direction, early_end)
            if held is None:
                res.failure_reason, res.detail = UNSTABLE, f"simulation diverged under gravity {name}"
                return res
            res.direction_success[name] = held
            res.translation[name] = drop
            if stop_early and held == (g.aggregate == "any"):
                break
        ok = list(res.direction_success.values())
        res.success_all = len(ok) == len(GRAVITY_DIRECTIONS) and all(ok)
        res.success_any = any(ok)
        simulated = res.success_any if g.aggregate == "any" else res.success_all
        estimated = e_pen < g.penetration_threshold or g.penetration_check == "none"
        res.success = bool(simulated and estimated)
        if not res.success:
            if not estimated:
                res.failure_reason = PENETRATION
                res.detail = (
                    f"penetration energy E_pen {100 * e_pen:.2f} cm >= {100 * g.penetration_threshold:.2f} "
                    f"cm (DexGraspNet's filter)"
                )
            else:
                res.failure_reason = NO_CONTACT if not res.contacts else SLIP
                lost = [k for k, v in res.direction_success.items() if not v]
                res.detail = "no contact left under gravity " + ", ".join(lost)
                mark_uncoupled(res)
        return res

    def _links_touching(self) -> list[str]:
        """Hand links in contact (MuJoCo contacts at the current state) with the object."""
        m, d, s = self.model, self.data, self.scene
        out: set[str] = set()
        for i in range(d.ncon):
            b1, b2 = int(m.geom_bodyid[d.contact[i].geom[0]]), int(m.geom_bodyid[d.contact[i].geom[1]])
            for a, b in ((b1, b2), (b2, b1)):
                if a == s.obj_body and s.hand_body[b]:
                    out.add(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).removeprefix("hand-"))
        return sorted(out)
