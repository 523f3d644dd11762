"""Reference grasps with known outcomes, built programmatically for any hand (test fixtures, benchmarks).

A wrap places the palm against a vertical object with the fingers horizontal and the thumb up, then closes
each finger like an underactuated gripper: all closing joints of a finger turn together in small steps, and
a joint stops once any link it carries touches the object (signed distance below -0.5 mm) or it reaches its
limit. Thumb pre-shapes and palm heights/offsets are searched on a small grid; the candidate with the
largest Q1 (no penetration beyond 2 mm) is kept. The other references are derived from the wrap.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch
import trimesh

from dexgys.geometry import matrix_to_axis_angle
from dexgys.hands import HandModel
from dexgys.metrics import hand_object_contacts, max_penetration, q1
from dexgys.objects import ObjectAsset, make_object
from dexgys.objects.generator import BUILDERS, object_id

TOUCH = -0.0005  # m: a link touches when its deepest object point is this far inside
STEP = 0.004  # rad per closing step
N_OBJECT_POINTS = 1000
# Joints the closing leaves alone: the Shadow little finger's metacarpal cup folds it under the ring finger.
SKIP_JOINTS = {"shadow": ("robot0:LFJ4",)}
BOTTLE_SEED = 16  # a procedural bottle of radius 3.0 cm: every hand's fingers reach around it


@dataclass
class Reference:
    """One reference grasp: pose [6 + J], what it is, and the outcome it must have."""

    hand: str
    obj_id: str
    kind: str  # wrap | far | fingertip | penetrating | handle
    expect: dict[str, bool | None]  # decomposition ("coacd" / "hull") -> expected fc success (None: no claim)
    pose: np.ndarray
    note: str = ""


# ----- objects ----------------------------------------------------------------------------------------------
def cylinder_object(radius: float = 0.03, height: float = 0.12, obj_id: str = "R_cylinder") -> Any:
    """A closed cylinder standing on z, centred at the origin, as an ObjectAsset."""
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=64)
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    return ObjectAsset(
        obj_id=obj_id,
        category="cylinder",
        mesh=mesh,
        part_names=["body"],
        face_part_ids=np.zeros(len(mesh.faces), dtype=np.int64),
        name="cylinder_r30_h120",
        source="reference",
    )


def wide_handle_mug(obj_id: str = "R_mug") -> Any:
    """A tall mug (the procedural builder) whose loop handle is big enough for a robot hand to pass through."""
    p = {
        "height": 0.26,
        "radius": 0.032,
        "top_scale": 1.0,
        "wall": 0.004,
        "bottom": 0.007,
        "handle_center": 0.5,
        "handle_reach": 0.10,
        "handle_half_height": 0.115,
        "handle_thickness": 0.006,
    }
    mesh, names, labels = BUILDERS["mug"](p).to_mesh()
    lo, hi = mesh.bounds
    mesh = trimesh.Trimesh(mesh.vertices - (lo + hi) / 2.0, mesh.faces, process=False)
    return ObjectAsset(
        obj_id=obj_id,
        category="mug",
        mesh=mesh,
        part_names=names,
        face_part_ids=labels,
        name="mug_wide_handle",
        source="reference",
        params=p,
    )


def reference_objects() -> dict[str, Any]:
    """The objects the references use: a cylinder, a procedural bottle, and a mug with a wide handle."""
    objs = [cylinder_object(), make_object("bottle", BOTTLE_SEED), wide_handle_mug()]
    return {o.obj_id: o for o in objs}


# ----- kinematic helpers ------------------------------------------------------------------------------------
class _Closer:
    """Per-link distances between a hand and object points, and the joint/link tree of the hand."""

    def __init__(self, hand: HandModel, points: np.ndarray) -> None:
        self.hand = hand
        self.points = torch.as_tensor(points, dtype=hand.dtype)
        m = hand.mj_model
        self.n_links = len(hand.link_names)
        # geom_distances lists geoms grouped by primitive type; take their links in that same order.
        shapes = hand.shapes
        self.geom_link = torch.cat([getattr(shapes, f"link_{t}") for t in shapes.types])
        # carries[j, l]: joint j moves link l (l is the joint's body or below it).
        carries = np.zeros((hand.dof, self.n_links), dtype=bool)
        for j, name in enumerate(hand.joint_names):
            body = int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])
            for link in range(self.n_links):
                b = link + 1
                while b > 0:
                    if b == body:
                        carries[j, link] = True
                        break
                    b = int(m.body_parentid[b])
        self.carries = torch.tensor(carries)
        self.lower, self.upper = (x.to(hand.dtype) for x in hand.joint_limits)
        self.finger_of_joint = self._finger_of_joint(carries)
        self._data = mujoco.MjData(m)

    def self_contacts(self, pose: torch.Tensor) -> torch.Tensor:
        """Links in contact with another link of the same hand (MuJoCo's collision pairs): [B, L] bool."""
        m, d = self.hand.mj_model, self._data
        qpos = self.hand.qpos(pose)
        out = torch.zeros(pose.shape[0], self.n_links, dtype=torch.bool)
        for i in range(pose.shape[0]):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for k in range(d.ncon):
                c = d.contact[k]
                if c.dist < 0:
                    out[i, m.geom_bodyid[c.geom[0]] - 1] = True
                    out[i, m.geom_bodyid[c.geom[1]] - 1] = True
        return out

    def _finger_of_joint(self, carries: np.ndarray) -> list[str | None]:
        idx = {n: i for i, n in enumerate(self.hand.link_names)}
        out: list[str | None] = []
        for j in range(self.hand.dof):
            owner = None
            for f in self.hand.config.fingers:
                if any(carries[j, idx[lk]] for lk in f.links if lk in idx):
                    owner = f.name
            out.append(owner)
        return out

    def link_distances(self, pose: torch.Tensor) -> torch.Tensor:
        """Deepest signed distance of object points to each link's collision geoms: [B, L] (inf: no geom)."""
        b = pose.shape[0]
        pos, rot = self.hand.forward_kinematics(pose)
        pts = self.points.expand(b, -1, -1)
        d = self.hand.shapes.geom_distances(pts, pos, rot).amin(dim=2)  # [B, G]
        out = torch.full((b, self.n_links), float("inf"), dtype=d.dtype)
        return out.scatter_reduce(1, self.geom_link.expand(b, -1), d, reduce="amin")

    def close(self, pose: torch.Tensor, joints: torch.Tensor, max_steps: int = 600) -> torch.Tensor:
        """Close the `joints` mask [B, J] of each pose until their links touch (see the module docstring)."""
        pose = pose.clone()
        b, dof = pose.shape[0], self.hand.dof
        # Closing direction of each joint: the sign that brings the links it carries nearer the object
        # (summed distance of those links; ties close towards the larger side of the range).
        eps = 0.02
        base = self.link_distances(pose)
        finite = torch.isfinite(base)
        sign = torch.zeros(b, dof, dtype=pose.dtype)
        for j in range(dof):
            if not bool(joints[:, j].any()):
                continue
            mask = self.carries[j][None] & finite
            p = pose.clone()
            p[:, 6 + j] += eps
            delta = torch.where(mask, self.link_distances(p) - base, torch.zeros_like(base)).sum(1)
            room_up = self.upper[j] - pose[:, 6 + j] >= pose[:, 6 + j] - self.lower[j]
            tie = delta.abs() < 1e-7
            sign[:, j] = torch.where(tie, torch.where(room_up, 1.0, -1.0), torch.where(delta < 0, 1.0, -1.0))
        active = joints.clone()
        touching = base < TOUCH
        active &= ~((touching.double() @ self.carries.double().T) > 0)
        for _ in range(max_steps):
            if not bool(active.any()):
                break
            q = pose[:, 6:] + STEP * sign * active.to(pose.dtype)
            q_c = torch.maximum(torch.minimum(q, self.upper), self.lower)
            at_limit = (q_c != q) & active
            pose[:, 6:] = q_c
            d = self.link_distances(pose)
            # A joint stops when a link it carries meets the object or another part of the hand.
            blocked = (d < TOUCH) | self.self_contacts(pose)
            touched = (blocked.double() @ self.carries.double().T) > 0
            active &= ~touched & ~at_limit
        return pose


def _frame(hand: HandModel, side: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Root rotation with the palm facing -side (towards the object), fingers horizontal, thumb along `up`."""
    n = np.asarray(hand.config.palm_normal, float)
    f = np.asarray(hand.config.fingers_axis, float)
    n, f = n / np.linalg.norm(n), f / np.linalg.norm(f)
    a = -side / np.linalg.norm(side)
    fw = np.cross(-up, a)
    fw /= np.linalg.norm(fw)
    root = np.stack([n, f, np.cross(n, f)], axis=1)
    world = np.stack([a, fw, np.cross(a, fw)], axis=1)
    return world @ root.T


def _palm_points(hand: HandModel) -> np.ndarray:
    """Centres of the palm links' collision geoms in the root frame (open pose)."""
    m = hand.mj_model
    data = mujoco.MjData(m)
    data.qpos[:] = hand.qpos(hand.open_pose(1))[0]
    mujoco.mj_forward(m, data)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in hand.config.palm_links]
    sel = [g for g in range(m.ngeom) if m.geom_bodyid[g] in ids and (m.geom_contype[g] or m.geom_conaffinity[g])]
    return np.asarray(data.geom_xpos[sel]).mean(0)


def _knuckles(hand: HandModel) -> np.ndarray:
    """Mean position of the fingers' first links (root frame, open pose), thumb excluded."""
    pos, _ = hand.forward_kinematics(hand.open_pose(1))
    idx = [hand.link_names.index(f.links[0]) for f in hand.config.fingers if f.name != "thumb"]
    return pos[0, idx].detach().cpu().double().numpy().mean(0)


def _pose(rot: np.ndarray, t: np.ndarray, q: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    aa = matrix_to_axis_angle(torch.tensor(rot, dtype=torch.float64)[None])[0].numpy()
    return torch.tensor(np.concatenate([t, aa, q]), dtype=dtype)


def _place(
    closer: _Closer,
    rot: np.ndarray,
    anchor_local: np.ndarray,
    target: np.ndarray,
    side: np.ndarray,
    q: np.ndarray,
    gap: float = 0.001,
) -> torch.Tensor:
    """Root pose whose nearest link stands `gap` off the object, moving along `side` from `target`."""
    hand = closer.hand
    lo, hi = 0.0, 0.3
    for _ in range(40):
        s = 0.5 * (lo + hi)
        pose = _pose(rot, target + s * side - rot @ anchor_local, q, hand.dtype)[None]
        d = closer.link_distances(pose)[0].min().item()
        lo, hi = (s, hi) if d < gap else (lo, s)
    return _pose(rot, target + hi * side - rot @ anchor_local, q, hand.dtype)


def _quality(hand: HandModel, poses: torch.Tensor, obj: Any, obj_pts: torch.Tensor) -> torch.Tensor:
    p, n, mask = hand_object_contacts(hand, poses, obj)
    score = q1(p, n, mask)
    pen = max_penetration(hand, poses, obj, object_points=obj_pts)
    return torch.where(pen > 0.002, torch.full_like(score, -1.0), score)


def build_wrap(
    hand: HandModel,
    obj: Any,
    side: tuple[float, float, float] = (0.0, -1.0, 0.0),
    heights: tuple[float, ...] = (0.0,),
    thumb_grid: int = 3,
    seed: int = 0,
    place_part: str | None = None,
) -> torch.Tensor:
    """A wrap grasp [6 + J] around the vertical object: palm on the `side`, fingers closed to contact.

    The palm is placed against `place_part` only (all of the object when None), so a hand can sit inside a
    handle loop while it wraps the body; the closing and the selection see the whole object.
    """
    pts, _, part = obj.sample_points(N_OBJECT_POINTS, seed)
    closer = _Closer(hand, pts)
    placer, place_pts = closer, pts
    if place_part is not None:
        place_pts = pts[part == obj.part_names.index(place_part)]
        placer = _Closer(hand, place_pts)
    # The wrap's axis: vertical, through the centre of the placement points' footprint.
    axis_xy = 0.5 * (place_pts[:, :2].min(0) + place_pts[:, :2].max(0))
    side_v = np.asarray(side, float)
    side_v /= np.linalg.norm(side_v)
    up = np.array([0.0, 0.0, 1.0])
    rot = _frame(hand, side_v, up)
    palm = _palm_points(hand)
    knuck = _knuckles(hand)
    q_open = hand.open_pose(1)[0, 6:].detach().cpu().double().numpy()
    thumb_j = [j for j, f in enumerate(closer.finger_of_joint) if f == "thumb"]
    lo, hi = (x.detach().cpu().double().numpy() for x in hand.joint_limits)
    # Thumb pre-shape: the first two thumb joints on a grid; the others close to contact.
    grids = [np.linspace(lo[j], hi[j], thumb_grid) for j in thumb_j[:2]]
    presets = np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(grids), -1).T if grids else np.zeros((1, 0))
    # Flexion joints of the fingers: those whose motion carries the fingertips towards the palm side.
    n_root = torch.tensor(hand.config.palm_normal, dtype=hand.dtype)
    open_pose = hand.open_pose(1)
    jac = torch.autograd.functional.jacobian(lambda x: hand.fingertips(x)[0], open_pose)[:, :, 0, 6:]
    flex = torch.zeros(hand.dof, dtype=torch.bool)
    for j in range(hand.dof):
        col = jac[:, :, j]
        k = int(col.norm(dim=1).argmax())
        flex[j] = bool(col[k].norm() > 1e-6 and (col[k] @ n_root).abs() > 0.5 * col[k].norm())
    for name in SKIP_JOINTS.get(hand.name, ()):
        flex[hand.joint_names.index(name)] = False
    cands, closing = [], []
    for h in heights:
        for frac in (0.35, 0.6, 0.85):
            anchor = palm + frac * (knuck - palm)
            for pre in presets:
                q = q_open.copy()
                q[thumb_j[:2]] = pre
                cands.append(_place(placer, rot, anchor, np.array([axis_xy[0], axis_xy[1], h]), side_v, q))
                m = flex.clone()
                for j in thumb_j[2:]:
                    m[j] = True
                for j in thumb_j[:2]:
                    m[j] = False
                closing.append(m)
    poses = torch.stack(cands)
    closed = closer.close(poses, torch.stack(closing))
    score = _quality(hand, closed, obj, torch.as_tensor(pts, dtype=hand.dtype))
    return closed[int(score.argmax())]


def build_fingertip(
    hand: HandModel,
    obj: Any,
    side: tuple[float, float, float] = (0.0, -1.0, 0.0),
    standoff: float = 0.03,
    seed: int = 0,
) -> torch.Tensor:
    """One fingertip (index) touching one side of the object; palm `standoff` away, other fingers open."""
    pts, _, _ = obj.sample_points(N_OBJECT_POINTS, seed)
    closer = _Closer(hand, pts)
    side_v = np.asarray(side, float)
    side_v /= np.linalg.norm(side_v)
    rot = _frame(hand, side_v, np.array([0.0, 0.0, 1.0]))
    knuck = _knuckles(hand)
    q_open = hand.open_pose(1)[0, 6:].detach().cpu().double().numpy()
    pose = _place(closer, rot, knuck, np.zeros(3), side_v, q_open, gap=standoff)
    index = [j for j, f in enumerate(closer.finger_of_joint) if f == "index"]
    n_root = torch.tensor(hand.config.palm_normal, dtype=hand.dtype)
    jac = torch.autograd.functional.jacobian(lambda x: hand.fingertips(x)[0], pose[None])[:, :, 0, 6:]
    mask = torch.zeros(1, hand.dof, dtype=torch.bool)
    rot_t = torch.tensor(rot, dtype=hand.dtype)
    k = hand.finger_names.index("index")
    for j in index:
        col = jac[k, :, j]
        mask[0, j] = bool(col.norm() > 1e-6 and ((rot_t @ n_root) @ col).abs() > 0.5 * col.norm())
    return closer.close(pose[None], mask)[0]


def shift(pose: torch.Tensor, offset: np.ndarray) -> torch.Tensor:
    """The same grasp with its root translated by `offset` (m, world)."""
    out = pose.clone()
    out[:3] += torch.as_tensor(offset, dtype=pose.dtype)
    return out


def moved_away(hand: HandModel, wrap: torch.Tensor, obj: Any, side: np.ndarray, gap: float = 0.05) -> torch.Tensor:
    """The wrap translated along `side` until every hand link is at least `gap` (m) from the object."""
    closer = _Closer(hand, obj.sample_points(N_OBJECT_POINTS, 0)[0])
    steps = np.arange(0.0, 0.4, 0.002)
    poses = torch.stack([shift(wrap, s * side) for s in steps])
    d = closer.link_distances(poses).amin(1).numpy()
    ok = d >= gap
    # The smallest shift from which the hand stays clear (wrapped fingers cross the object on the way out).
    first = len(steps) - int(np.argmin(ok[::-1])) if not ok.all() else 0
    first = min(first, len(steps) - 1)
    return poses[first]


# ----- the reference set --------------------------------------------------------------------------------------
def make_references(hand: HandModel, objects: dict[str, Any] | None = None) -> list[Reference]:
    """All reference grasps of one hand (see docs/evaluation.md for the table of expected outcomes)."""
    objs = objects or reference_objects()
    cyl, bottle, mug = objs["R_cylinder"], objs[object_id("bottle", BOTTLE_SEED)], objs["R_mug"]
    side = np.array([0.0, -1.0, 0.0])
    both: dict[str, bool | None] = {"coacd": True, "hull": True}
    neither: dict[str, bool | None] = {"coacd": False, "hull": False}
    out: list[Reference] = []
    wrap = build_wrap(hand, cyl, tuple(side))
    out.append(Reference(hand.name, cyl.obj_id, "wrap", both, wrap.numpy(), "palm and fingers around a cylinder"))
    out.append(
        Reference(
            hand.name,
            cyl.obj_id,
            "far",
            neither,
            moved_away(hand, wrap, cyl, side).numpy(),
            "the wrap moved back until the hand is 5 cm from the cylinder",
        )
    )
    out.append(
        Reference(
            hand.name,
            cyl.obj_id,
            "fingertip",
            neither,
            build_fingertip(hand, cyl, tuple(side)).numpy(),
            "only the index fingertip touches one side",
        )
    )
    out.append(
        Reference(
            hand.name,
            cyl.obj_id,
            "penetrating",
            neither,
            shift(wrap, -0.02 * side).numpy(),
            "the wrap pushed 2 cm into the cylinder along the palm normal",
        )
    )
    lo, hi = bottle.mesh.bounds
    # The bottle's hull is a cone over the shoulder that the upper fingers of wide hands meet: no claim there.
    out.append(
        Reference(
            hand.name,
            bottle.obj_id,
            "wrap",
            {"coacd": True, "hull": None},
            build_wrap(hand, bottle, tuple(side), heights=(lo[2] + 0.3 * (hi[2] - lo[2]),)).numpy(),
            "wrap around the bottle's body",
        )
    )
    body_z = 0.0
    # With the hull the loop becomes a solid wedge that the far fingertips meet: no claim there.
    out.append(
        Reference(
            hand.name,
            mug.obj_id,
            "wrap",
            {"coacd": True, "hull": None},
            build_wrap(hand, mug, (-1.0, 0.0, 0.0), heights=(body_z,), place_part="body").numpy(),
            "wrap around the mug's body, opposite the handle",
        )
    )
    out.append(
        Reference(
            hand.name,
            mug.obj_id,
            "handle",
            {"coacd": True, "hull": False},
            build_wrap(hand, mug, (1.0, 0.0, 0.0), heights=(body_z,), place_part="body").numpy(),
            "hand through the handle loop, wrapping the body: the hull fills the loop",
        )
    )
    return out
