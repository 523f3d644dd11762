"""One MuJoCo model per (hand, object): free-floating hand welded to a mocap body, servoed joints, free object."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import trimesh

from dexgys.errors import DexgysError
from dexgys.hands import HandModel
from dexgys.sim.config import Actuation, SimConfig
from dexgys.sim.hand_xml import control_matrix, hand_spec

MOCAP = "dexgys_mocap"
OBJECT = "dexgys_object"
WELD = "dexgys_base_weld"
_MIN_PIECE_VOLUME = 1e-10  # m^3; smaller CoACD slivers carry no useful contact and break inertia


class SceneError(DexgysError, ValueError):
    """The simulation scene could not be built (bad object geometry, unknown hand part)."""


@dataclass
class Scene:
    """A compiled hand-object model and the indices a protocol needs."""

    model: mujoco.MjModel
    hand: HandModel
    hand_qadr: np.ndarray  # qpos addresses of the hand joints, in hand.joint_names order
    hand_dadr: np.ndarray  # qvel addresses of the same joints
    root_qadr: int  # qpos address of the hand's free joint (7 numbers)
    obj_qadr: int  # qpos address of the object's free joint
    obj_dadr: int  # qvel address of the object's free joint (linear, then angular velocity)
    obj_body: int
    mocap_id: int
    hand_bodies: np.ndarray  # body ids of the hand
    n_pieces: int
    ctrl_matrix: np.ndarray  # [nu, J]: actuator targets = ctrl_matrix @ joint angles (a coupled pair: its sum)


def object_pieces(obj: Any, decomposition: str) -> list[trimesh.Trimesh]:
    """Convex collision pieces: CoACD's (`obj.convex_parts()`) or the single convex hull."""
    if decomposition == "hull":
        return [obj.mesh.convex_hull]
    return list(obj.convex_parts())


def _object_inertia(mesh: trimesh.Trimesh, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and full inertia (xx, yy, zz, xy, xz, yz) of a solid of `mass` filling `mesh`."""
    vol = float(mesh.volume) if mesh.is_volume else 0.0
    if vol <= 0:
        mesh = mesh.convex_hull
        vol = float(mesh.volume)
    if not np.isfinite(vol) or vol <= 0:
        raise SceneError("object mesh encloses no volume")
    props = mesh.mass_properties
    scale = mass / float(props.mass)
    com = np.asarray(props.center_mass, dtype=float)
    inertia = np.asarray(props.inertia, dtype=float) * scale
    full = np.array([inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]])
    # Thin shells can give a nearly singular tensor; MuJoCo needs the triangle inequality to hold.
    floor = 1e-3 * max(full[:3].max(), 1e-12)
    full[:3] = np.maximum(full[:3], floor)
    return com, full


def _contact_params(geom: mujoco.MjsGeom, cfg: SimConfig) -> None:
    p = cfg.physics
    geom.condim = p.condim
    geom.friction = list(p.friction)
    geom.solref = list(p.solref)
    geom.solimp = list(p.solimp) + [0.5, 2.0]
    geom.margin = p.margin


def build_scene(hand: HandModel, obj: Any, cfg: SimConfig, decomposition: str | None = None) -> Scene:
    """Compile the hand as built (free joint + mocap weld) and the object (free, convex pieces)."""
    act = cfg.actuation_for(hand.name)
    spec = hand_spec(hand, act)
    _set_options(spec, cfg)
    _float_hand(spec, hand, cfg)
    n_pieces = _add_object(spec, obj, cfg, decomposition or cfg.object.decomposition)
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SceneError(
            f"MuJoCo could not compile hand {hand.name!r} with object {getattr(obj, 'obj_id', '?')}: {exc}"
        ) from exc
    return _index_scene(model, hand, act, n_pieces)


def _set_options(spec: mujoco.MjSpec, cfg: SimConfig) -> None:
    """The solver settings of `cfg.physics`, with gravity off."""
    p = cfg.physics
    opt = spec.option
    opt.timestep = p.timestep
    opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{p.integrator.upper()}")
    opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{p.cone.upper()}")
    opt.noslip_iterations = p.noslip_iterations
    opt.impratio = p.impratio
    opt.iterations = p.iterations
    opt.ls_iterations = p.ls_iterations
    opt.gravity = [0.0, 0.0, 0.0]


def _float_hand(spec: mujoco.MjSpec, hand: HandModel, cfg: SimConfig) -> None:
    """The hand's contacts, optional gravity compensation, and its root on a free joint welded to a mocap body."""
    root = spec.body(hand.config.root)
    if root is None:
        raise SceneError(f"hand {hand.name!r}: root body {hand.config.root!r} not in its model")
    for g in spec.geoms:
        _contact_params(g, cfg)
    if cfg.base.gravity_compensation:
        stack = [root]
        while stack:
            b = stack.pop()
            b.gravcomp = 1.0
            stack.extend(b.bodies)
    root.add_freejoint(name="dexgys_root")
    spec.worldbody.add_body(name=MOCAP, mocap=True)
    eq = spec.add_equality(name=WELD)
    eq.type = mujoco.mjtEq.mjEQ_WELD
    eq.objtype = mujoco.mjtObj.mjOBJ_BODY
    eq.name1 = hand.config.root
    eq.name2 = MOCAP
    eq.solref = list(cfg.base.weld_solref)
    eq.solimp = list(cfg.base.weld_solimp) + [0.5, 2.0]
    # Weld data: anchor (3), relative pose (7), torque scale; identity relative pose holds the root on the mocap.
    eq.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1] + [0] * (len(eq.data) - 11), dtype=float)


def _add_object(spec: mujoco.MjSpec, obj: Any, cfg: SimConfig, decomposition: str) -> int:
    """The object as a free body of convex mesh pieces with the inertia of its solid mesh; the piece count."""
    pieces = [
        m
        for m in object_pieces(obj, decomposition)
        if len(m.vertices) >= 4 and m.convex_hull.volume > _MIN_PIECE_VOLUME
    ]
    if not pieces:
        raise SceneError(f"object {getattr(obj, 'obj_id', '?')}: no convex piece with volume")
    body = spec.worldbody.add_body(name=OBJECT)
    body.add_freejoint(name="dexgys_object_free")
    com, full = _object_inertia(obj.mesh, cfg.object.mass)
    body.explicitinertial = True
    body.mass = cfg.object.mass
    body.ipos = com
    body.fullinertia = full
    for i, piece in enumerate(pieces):
        m = spec.add_mesh(name=f"dexgys_piece{i}")
        m.uservert = np.asarray(piece.vertices, dtype=np.float32).ravel()
        m.userface = np.asarray(piece.faces, dtype=np.int32).ravel()
        g = body.add_geom(name=f"dexgys_piece{i}")
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = m.name
        g.contype = 1
        g.conaffinity = 1
        g.group = 3
        g.mass = 0.0
        _contact_params(g, cfg)
    return len(pieces)


def _index_scene(model: mujoco.MjModel, hand: HandModel, act: Actuation, n_pieces: int) -> Scene:
    """The compiled model with the addresses and ids a protocol reads."""
    jnt = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in hand.joint_names]
    if min(jnt) < 0:
        raise SceneError(f"hand {hand.name!r}: joints missing from the scene")
    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT)
    root_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, hand.config.root)
    hand_bodies = [b for b in range(model.nbody) if _has_ancestor(model, b, root_id)]
    return Scene(
        model=model,
        hand=hand,
        hand_qadr=model.jnt_qposadr[jnt].copy(),
        hand_dadr=model.jnt_dofadr[jnt].copy(),
        root_qadr=int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "dexgys_root")]),
        obj_qadr=int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "dexgys_object_free")]),
        obj_dadr=int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "dexgys_object_free")]),
        obj_body=obj_body,
        mocap_id=int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, MOCAP)]),
        hand_bodies=np.array(hand_bodies),
        n_pieces=n_pieces,
        ctrl_matrix=_ctrl_matrix(model, hand, act),
    )


def _ctrl_matrix(model: mujoco.MjModel, hand: HandModel, act: Actuation) -> np.ndarray:
    """[nu, J] map from joint angles (hand order) to the actuators' targets."""
    names, rows = control_matrix(hand, act)
    out = np.zeros((model.nu, hand.dof))
    for name, row in zip(names, rows):
        k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if k < 0:
            raise SceneError(f"hand {hand.name!r}: actuator {name!r} missing from the scene")
        for j, c in row:
            out[k, j] = c
    return out


def _has_ancestor(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False
