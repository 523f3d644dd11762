"""Contact settling: puts a retargeted robot grasp onto the object's surface so that it can hold it.

HOIR (paper §3.2) keeps the human's intent but leaves millimetres of penetration and fingers hovering near
their parts; in a physics test a free object is then knocked away while the hand closes. This stage, which
the paper does not have (DexGYSNet filters instead), moves the grasp the last few millimetres: every robot
finger that touches a part in the retargeted grasp is pulled onto that part's surface, nothing of the hand
may be inside the object, the normals of the contacts should cancel (force closure), and the pose stays
close to HOIR's. Adam over (t, r, q), batched. Overlaps and gaps are those the simulator sees: each collision
geom's core (`collision_skeleton`) against the object's convex pieces (`ConvexUnion`); measurements in
docs/synthesis.md.
"""

from __future__ import annotations

import math
import weakref
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import torch
import trimesh
from torch import Tensor

from dexgys.config import from_dict, read_toml_extending
from dexgys.errors import DexgysError
from dexgys.hands import HandModel
from dexgys.hands.collision import self_collision_pairs
from dexgys.hands.points import LinkPoints
from dexgys.synthesis.energy import joint_limit_energy
from dexgys.synthesis.geometry import FingerSurfaces, RoundedBoxSDF, link_points

if TYPE_CHECKING:
    from dexgys.objects import ObjectAsset  # annotations only: this module does not load dexgys.objects


class SettleError(DexgysError, ValueError):
    """A SettleConfig that settling cannot run with (the message names the field)."""


@dataclass
class SettleConfig:
    """Weights and sizes of contact settling (SI units)."""

    iterations: int = 60
    lr_t: float = 8e-4  # m per step (Adam)
    lr_r: float = 3e-3  # rad per step, axis-angle
    lr_q: float = 1.5e-2  # rad per step, joints
    object_points: int = 4096  # object surface samples checked against the hand's collision geometry
    near_points: int = 384  # of which the nearest to the hand enter the penetration loss
    refresh_every: int = 6  # re-pick the near points as the hand moves
    plane_every: int = 3  # re-pick the active plane of each core point (and collision sample)
    # Samples on the hand's collision surfaces checked against the pieces (0: off). The geoms' cores
    # (collision_skeleton) see the same overlaps, walls included, at a sixth of the time; kept for comparison.
    collision_points: int = 0
    near_collision_points: int = 384  # of which the nearest to the pieces enter the penetration loss
    skeleton_spacing: float = 0.5  # spacing of each collision geom's core points, in units of its radius
    contact: str = "core"  # what touches: the finger's gap to the pieces ("core") or its anchor ("anchor")
    contact_threshold: float = 0.02  # m: a finger within this of a part at the start is put onto it
    thumb_threshold: float = 0.02  # m: the thumb joins from this far (raise it to force opposition)
    clearance: float = 0.0  # m: object samples should stay this far outside the hand
    press: float = 0.0  # m: settled fingers sink this deep (a grip from the first step of a squeeze)
    lambda_pen: float = 300.0
    lambda_contact: float = 30.0
    lambda_part: float = 3.0  # keeps a contact on its part (distance to the part's samples)
    part_slack: float = 0.005  # m: the part term only acts beyond this (samples lie on the mesh, not the hulls)
    lambda_spen: float = 10.0
    # Finger-finger overlap of the simulator's collision geoms (their cores, as for the object): DexGYS's
    # keypoint spheres (lambda_spen) miss most of it, and MuJoCo then pushes neighbouring fingers apart during
    # the test. 0 keeps the dataset builds as they were; generated grasps use it (dexgys.inference.contact).
    lambda_self: float = 0.0
    self_clearance: float = 0.0  # m: geoms of different fingers should stay this far apart
    lambda_fc: float = 10.0  # 0.3 -> 10 with soft normals: gravity6 yield 39 -> 50 % (docs/synthesis.md)
    fc_tau: float = 0.004  # m: > 0 takes contact normals as a softmax over part samples (with a gradient)
    # How the balance term weighs each finger's normal: "unit" (every contact pushes alike) or "squeeze" (as
    # the simulator's squeeze will: a joint-servoed contact pressed a fixed depth pushes with kp x depth /
    # (|J_n|^2 + fc_damping^2), J_n the contact normal's row of the finger Jacobian; fingertips push softer
    # than proximal phalanges).
    fc_weights: str = "unit"
    fc_damping: float = 0.01  # m: the simulator's pregrasp damping (grasp.damping), bounds the weights
    lambda_joint: float = 10.0
    lambda_reg_t: float = 1.0  # per cm^2 of root displacement
    lambda_reg_r: float = 1.0  # per rad^2 of axis-angle change
    lambda_reg_q: float = 0.1  # per rad^2 of joint change
    part_points: int = 2048
    couple: bool = True  # keep the hand's coupled joints on their couplings (projected steps)
    # Since issue 31 (speed of generated grasps). Their defaults run the optimisation exactly as before, and at
    # those defaults they are left out of `key()`, so the dataset builder's stage keys stay what they were.
    # The learning rates decay by a cosine from lr_* at the first step to lr_* x lr_final at the last: large
    # steps while the grasp is far from settled, fine ones when it is near (1.0: constant, as before).
    lr_final: float = 1.0
    # Early stopping: a grasp whose lowest objective so far fell by less than stop_tol (relative) over the last
    # stop_window steps is done and leaves the batch, which runs on smaller (0: every grasp runs every step).
    stop_tol: float = 0.0
    stop_window: int = 10
    # Since issue 35 (the sentence decides the grasp). A finger the sentence names on a part (`settle(named=)`)
    # is settled onto that part when its nearest anchor is within this of it, wherever the finger touches now
    # (0: off; the named contacts are ignored, as before).
    named_threshold: float = 0.0
    named_weight: float = 1.0  # the part term of a finger on its named part, in units of lambda_part

    # Fields added after datasets were built with this config, and the default that keeps them out of `key()`.
    NEUTRAL = {"lr_final": 1.0, "stop_tol": 0.0, "stop_window": 10, "named_threshold": 0.0, "named_weight": 1.0}

    def key(self) -> dict[str, Any]:
        """The settings as a dict for hashing: `asdict`, less the NEUTRAL fields that are at their default."""
        return {k: v for k, v in asdict(self).items() if k not in self.NEUTRAL or v != self.NEUTRAL[k]}


def settle_preset_names() -> list[str]:
    """Names of the shipped settling presets (`dexgys/synthesis/settle_presets/<name>.toml`)."""
    folder = resources.files("dexgys.synthesis").joinpath("settle_presets")
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def _preset_file(name: str) -> Path:
    if name not in settle_preset_names():
        raise SettleError(f"unknown settling preset {name!r}; known: {', '.join(settle_preset_names())}")
    return Path(str(resources.files("dexgys.synthesis").joinpath("settle_presets", f"{name}.toml")))


def settle_preset(name: str) -> SettleConfig:
    """A shipped settling preset: SettleConfig's defaults with the keys of its file (over the preset it `extends`)."""
    path = _preset_file(name)
    raw = read_toml_extending(path, lambda base, _: _preset_file(base), SettleError, "settling preset")
    return from_dict(SettleConfig, raw, source=f"dexgys/synthesis/settle_presets/{name}.toml", error=SettleError)


def collision_surface_points(hand: HandModel, n: int, seed: int = 0) -> LinkPoints:
    """`LinkPoints` spread over the surfaces of the hand's collision geoms (capsules, spheres, boxes) by area."""
    sdf = RoundedBoxSDF(hand)
    half = sdf.half_ext.double().cpu().numpy()
    rad = sdf.radius_.double().cpu().numpy()
    # Rounded-box area: box faces + quarter-cylinder edges + sphere corners (exact for all three shapes).
    e = 2.0 * half
    area = 2 * (e[:, 0] * e[:, 1] + e[:, 1] * e[:, 2] + e[:, 0] * e[:, 2]) + np.pi * rad * e.sum(1) + 4 * np.pi * rad**2
    rng = np.random.default_rng(seed)
    counts = rng.multinomial(n, area / area.sum())
    links, local = [], []
    for g, c in enumerate(counts):
        if c == 0:
            continue
        # Points of the inner box pushed out along a random direction by the radius and projected onto the
        # rounded box's surface: not exactly uniform, but on the surface, which is what a penetration check needs.
        u = rng.uniform(-1.0, 1.0, (c, 3)) * half[g]
        d = rng.normal(size=(c, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        if rad[g] > 0:
            x = u + rad[g] * d
            q = np.clip(x, -half[g], half[g])
            v = x - q
            n = np.linalg.norm(v, axis=1, keepdims=True)
            v = np.where(n > 1e-12, v / np.maximum(n, 1e-12), d)
            pts = q + rad[g] * v
        else:
            ax = np.abs(d / np.maximum(half[g], 1e-9)).argmax(1)
            pts = u.copy()
            pts[np.arange(c), ax] = np.sign(d[np.arange(c), ax]) * half[g][ax]
        rot = sdf.rot[g].double().cpu().numpy()
        local.append(pts @ rot.T + sdf.pos[g].double().cpu().numpy())
        links.append(np.full(c, int(sdf.link[g])))
    link = torch.as_tensor(np.concatenate(links), dtype=torch.long)
    off = torch.as_tensor(np.concatenate(local), dtype=hand.dtype)
    return link_points(hand, link, off)


def collision_skeleton(
    hand: HandModel, spacing: float = 0.5, min_step: float = 0.003
) -> tuple[LinkPoints, Tensor, Tensor]:
    """Points on each collision geom's core (a capsule's segment, a box's medial box) and its radius there.

    A rounded box is its core grown by its radius, so it overlaps a piece by (radius - the core point's signed
    distance to the piece), which is the simulator's contact depth. Surface samples miss that for a finger
    through a wall thinner than the finger: every sample can be outside while MuJoCo pushes the finger out by
    its radius plus half the wall. A plain box is taken as its inscribed rounded box (radius = its smallest
    half extent). Core points are `spacing` radii apart, so a depth is underestimated by at most spacing / 2
    radii (and at least `min_step` m, which keeps thin plates from taking thousands). Returns (LinkPoints,
    radius [S], geom index [S]).
    """
    sdf = RoundedBoxSDF(hand)
    half = sdf.half_ext.double().cpu().numpy()
    rad = sdf.radius_.double().cpu().numpy()
    links, local, radius, geom = [], [], [], []
    for g in range(len(half)):
        r, h = rad[g], half[g].copy()
        if r <= 0:
            r = float(h.min())
            h = h - r
        step = max(spacing * r, min_step)
        axes = [np.linspace(-e, e, int(np.ceil(2 * e / step)) + 1) if e > 1e-9 else np.zeros(1) for e in h]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        rot = sdf.rot[g].double().cpu().numpy()
        local.append(grid @ rot.T + sdf.pos[g].double().cpu().numpy())
        links.append(np.full(len(grid), int(sdf.link[g])))
        radius.append(np.full(len(grid), r))
        geom.append(np.full(len(grid), g))
    link = torch.as_tensor(np.concatenate(links), dtype=torch.long)
    off = torch.as_tensor(np.concatenate(local), dtype=hand.dtype)
    return (
        link_points(hand, link, off),
        torch.as_tensor(np.concatenate(radius), dtype=hand.dtype, device=hand.device),
        torch.as_tensor(np.concatenate(geom), dtype=torch.long, device=hand.device),
    )


def soft_normals(points: Tensor, samples: Tensor, normals: Tensor, tau: float, dist: Tensor | None = None) -> Tensor:
    """Surface normals [B, K, 3] at points [B, K, 3]: the samples' normals [N, 3] weighted by softmax(-d / tau).

    Unlike the normal of the nearest sample (or the SDF's), it moves smoothly with the point, so a force-balance
    term built on it has a gradient: with the SDF's normal, settling could only balance torques. `dist` can
    pass the point-sample distances [B, K, N] when the caller has them.
    """
    d = dist if dist is not None else torch.cdist(points, samples[None].expand(points.shape[0], -1, -1))
    return torch.nn.functional.normalize(torch.softmax(-d / tau, dim=-1) @ normals, dim=-1)


class ConvexUnion:
    """Signed distance to a union of convex pieces (the simulator's collision shape of an object).

    Inside a piece the largest face-plane distance is exact; outside it is a lower bound that is exact
    wherever the nearest feature is a face, which is what contacts and shallow penetrations need.
    """

    def __init__(
        self, pieces: Iterable[trimesh.Trimesh], dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu"
    ) -> None:
        normals, offsets = [], []
        for piece in pieces:
            hull = piece.convex_hull
            n = np.asarray(hull.face_normals, dtype=np.float64)
            o = np.einsum("ij,ij->i", n, np.asarray(hull.triangles_center, dtype=np.float64))
            # Coplanar triangles give duplicate planes; one of each is enough.
            key = np.round(np.concatenate([n, o[:, None]], 1), 6)
            _, keep = np.unique(key, axis=0, return_index=True)
            normals.append(n[keep])
            offsets.append(o[keep])
        self.normals = torch.as_tensor(np.concatenate(normals), dtype=dtype, device=device)
        self.offsets = torch.as_tensor(np.concatenate(offsets), dtype=dtype, device=device)
        # All planes as one homogeneous [4, K] matrix (one GEMM gives every n.x - o); each piece's planes are one
        # contiguous block of its columns, (start, count).
        self._planes_h = torch.cat([self.normals.T, -self.offsets[None]], 0)
        starts = np.cumsum([0] + [len(o) for o in offsets[:-1]])
        self._blocks = [(int(s), len(o)) for s, o in zip(starts, offsets)]
        self._starts = torch.as_tensor(starts, dtype=torch.long, device=device)

    # Points per block of `active_planes`: its [points, planes] table then stays in cache (a few MB) instead of
    # going through memory several times; about 2-3x faster on a CPU for objects with thousands of planes.
    CHUNK = 512

    def active_planes(self, points: Tensor) -> Tensor:
        """Index [...] of the plane that gives each point's distance (the nearest piece's active face)."""
        return self.active_planes_and_pieces(points.reshape(-1, 3))[0].reshape(points.shape[:-1])

    def active_planes_and_pieces(self, flat: Tensor) -> tuple[Tensor, Tensor]:
        """For points [P, 3]: the active plane [P] and every piece's distance [P, pieces] (its largest plane value)."""
        out = torch.empty(flat.shape[0], dtype=torch.long, device=flat.device)
        values = torch.empty(flat.shape[0], len(self._blocks), dtype=flat.dtype, device=flat.device)
        with torch.no_grad():
            for c0 in range(0, flat.shape[0], self.CHUNK):
                f = flat[c0 : c0 + self.CHUNK]
                plane = torch.cat([f, f.new_ones(len(f), 1)], 1) @ self._planes_h  # [P, K]
                # Per piece its largest plane value (the piece's distance) and which plane gives it.
                best = [plane[:, s : s + n].max(1) for s, n in self._blocks]
                vals = torch.stack([b.values for b in best], 1)  # [P, pieces]
                idx = torch.stack([b.indices for b in best], 1)
                piece = vals.argmin(1)  # the nearest piece
                out[c0 : c0 + self.CHUNK] = self._starts[piece] + idx.gather(1, piece[:, None]).squeeze(1)
                values[c0 : c0 + self.CHUNK] = vals
        return out, values

    def plane_distance(self, points: Tensor, planes: Tensor) -> Tensor:
        """Signed distance [...] of points [..., 3] to the given planes [...] (with a graph)."""
        return (points * self.normals[planes]).sum(-1) - self.offsets[planes]

    def signed_distance(self, points: Tensor) -> Tensor:
        """d[...] (m, negative inside) of points[..., 3]."""
        # The distance is piecewise linear: find the active plane without a graph, then evaluate only that
        # plane with one. Same value and gradient as autograd through max/min, at a fraction of the backward.
        return self.plane_distance(points, self.active_planes(points))

    def surface_samples(self, pieces: Iterable[trimesh.Trimesh], n: int, seed: int = 0) -> np.ndarray:
        """Points on the union's boundary: hull surface samples not inside another piece [<= n, 3]."""
        hulls = [p.convex_hull for p in pieces]
        area = np.array([h.area for h in hulls])
        counts = np.random.default_rng(seed).multinomial(n, area / area.sum())
        pts = []
        for k, (h, c) in enumerate(zip(hulls, counts)):
            if c == 0:
                continue
            p, _ = trimesh.sample.sample_surface(h, int(c), seed=seed + k)
            pts.append(np.asarray(p))
        allp = np.concatenate(pts)
        d = self.signed_distance(torch.as_tensor(allp, dtype=self.normals.dtype)).numpy()
        return allp[d > -1e-4]


class PlaneTracker:
    """`ConvexUnion.active_planes` of a fixed set of moving points, exact, at a fraction of the dense cost.

    Each piece's distance (its largest plane value) is 1-Lipschitz in the point, so a point that moved by delta
    since the last call has every piece's distance within delta of what it was. Only the pieces that can still
    be the nearest (a lower bound, last distance - delta, not above the nearest piece's last distance + delta)
    are evaluated again; the others keep the lower bound. Settling moves the hand a millimetre or two between
    calls, and most points then have one or two candidate pieces of the dozens: the same planes as the dense
    search (up to the rounding of near-equal plane values), with a twentieth of its arithmetic.
    """

    def __init__(self, union: ConvexUnion) -> None:
        self.union = union
        self._x: Tensor | None = None  # [P, 3] where the bounds hold
        self._bound: Tensor | None = None  # [P, pieces] lower bounds of the pieces' distances (exact if evaluated)
        self._dist: Tensor | None = None  # [P] the union's distance there

    # Lipschitz bounds hold exactly in real arithmetic; the slack covers float rounding of the plane values.
    SLACK = 1e-5

    def keep(self, rows: Tensor, batch: int) -> None:
        """Keep only the bounds of rows `rows` of the [batch, S, 3] point sets last seen (grasps leaving a batch)."""
        if self._x is None:
            return
        assert self._bound is not None and self._dist is not None
        per = self._x.shape[0] // batch
        self._x = self._x.reshape(batch, per, 3)[rows].reshape(-1, 3)
        self._bound = self._bound.reshape(batch, per, -1)[rows].reshape(len(rows) * per, -1)
        self._dist = self._dist.reshape(batch, per)[rows].reshape(-1)

    def __call__(self, points: Tensor) -> Tensor:
        """Index [...] of each point's active plane (points [..., 3], the same points as in the last call)."""
        u = self.union
        flat = points.detach().reshape(-1, 3)
        if self._x is None or self._x.shape != flat.shape:
            planes, values = u.active_planes_and_pieces(flat)
            self._x, self._bound, self._dist = flat.clone(), values, values.min(1).values
            return planes.reshape(points.shape[:-1])
        assert self._bound is not None and self._dist is not None
        with torch.no_grad():
            delta = (flat - self._x).norm(dim=1)  # [P]
            bound = self._bound - delta[:, None]
            candidate = bound <= (self._dist + delta + self.SLACK)[:, None]  # [P, pieces]
            best = torch.zeros(bound.shape, dtype=torch.long, device=flat.device)
            homo = torch.cat([flat, flat.new_ones(len(flat), 1)], 1)
            for k, (start, n) in enumerate(u._blocks):
                rows = torch.nonzero(candidate[:, k]).squeeze(1)
                if len(rows) == 0:
                    continue
                value, j = (homo[rows] @ u._planes_h[:, start : start + n]).max(1)
                bound[rows, k] = value
                best[rows, k] = start + j
            dist, piece = torch.where(candidate, bound, torch.full_like(bound, float("inf"))).min(1)
            self._x, self._bound, self._dist = flat.clone(), bound, dist
            return best.gather(1, piece[:, None]).reshape(points.shape[:-1])


@dataclass
class ObjectGeometry:
    """What settling reads of one object for one seed: part samples with normals, the convex pieces, their cloud."""

    part_pts: Tensor  # [N, 3] surface samples (`ObjectAsset.sample_points`)
    part_nrm: Tensor  # [N, 3] their outward normals
    part_ids: Tensor  # [N] their part
    part_masks: Tensor  # [P, N] which samples are on each part
    n_parts: int
    union: ConvexUnion  # the convex pieces the simulator collides
    cloud: Tensor  # [M, 3] samples of the pieces' union boundary, checked against the hand

    @classmethod
    def build(
        cls, obj: ObjectAsset, cfg: SettleConfig, seed: int, dtype: torch.dtype, device: str | torch.device
    ) -> ObjectGeometry:
        """The samples and pieces of `obj` that `ContactSettler.settle(pose, obj, seed)` uses."""
        pts, nrm, ids = obj.sample_points(cfg.part_points, seed)
        part_ids = torch.as_tensor(np.asarray(ids), dtype=torch.long, device=device)
        n_parts = len(obj.part_names)
        pieces = obj.convex_parts()
        union = ConvexUnion(pieces, dtype=dtype, device=device)
        cloud = union.surface_samples(pieces, cfg.object_points, seed + 1)
        return cls(
            part_pts=torch.as_tensor(np.asarray(pts), dtype=dtype, device=device),
            part_nrm=torch.as_tensor(np.asarray(nrm), dtype=dtype, device=device),
            part_ids=part_ids,
            part_masks=torch.stack([part_ids == p for p in range(n_parts)]),
            n_parts=n_parts,
            union=union,
            cloud=torch.as_tensor(cloud, dtype=dtype, device=device),
        )


def lr_scale(step: int, iterations: int, final: float) -> float:
    """The learning rate of step `step` of `iterations` as a fraction of the first: a cosine from 1 to `final`."""
    return final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * step / max(1, iterations - 1)))


def _compact_adam(
    opt: torch.optim.Adam, params: tuple[Tensor, ...], keep: Tensor, batch: int
) -> tuple[Tensor, Tensor, Tensor, torch.optim.Adam]:
    """New leaf parameters of rows `keep` of `params` [batch, ...] and an Adam on them that carries on (same state)."""
    new = tuple(p.detach()[keep].clone().requires_grad_() for p in params)
    fresh = torch.optim.Adam([{"params": [p], "lr": g["lr"]} for p, g in zip(new, opt.param_groups)])
    for old_p, new_p in zip(params, new):
        # Adam's moments are per element: a row's are its own; the step count is shared by all.
        fresh.state[new_p] = {
            k: (
                v[keep].clone()
                if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == batch
                else v.clone()
                if torch.is_tensor(v)
                else v
            )
            for k, v in opt.state[old_p].items()
        }
    t, r, q = new
    return t, r, q, fresh


class ContactSettler:
    """Settles batches of grasps of one hand on one object (see the module docstring)."""

    def __init__(self, hand: HandModel, config: SettleConfig | None = None) -> None:
        self.hand = hand
        self.cfg = config or SettleConfig()
        if self.cfg.contact not in ("core", "anchor"):
            raise ValueError(f"SettleConfig.contact must be 'core' or 'anchor', got {self.cfg.contact!r}")
        if self.cfg.fc_weights not in ("unit", "squeeze"):
            raise ValueError(f"SettleConfig.fc_weights must be 'unit' or 'squeeze', got {self.cfg.fc_weights!r}")
        if not 0.0 < self.cfg.lr_final <= 1.0:
            raise SettleError(f"SettleConfig.lr_final must be in (0, 1], got {self.cfg.lr_final!r}")
        if self.cfg.stop_tol < 0 or self.cfg.stop_window < 1:
            raise SettleError(
                f"SettleConfig.stop_tol must be >= 0 and stop_window >= 1, got {self.cfg.stop_tol!r} "
                f"and {self.cfg.stop_window!r}"
            )
        fingers = [f for f in dict.fromkeys(hand.anchor_fingers) if f != "palm"]
        self.fingers = fingers
        self._collision = (
            collision_surface_points(hand, self.cfg.collision_points) if self.cfg.collision_points > 0 else None
        )
        self._skeleton, self._skeleton_radius, core_geom = collision_skeleton(hand, self.cfg.skeleton_spacing)
        # Core-point pairs [2, P] on geoms that the simulator collides with each other (i < j).
        self._self_pairs: Tensor | None = None
        if self.cfg.lambda_self > 0:
            collide = torch.as_tensor(self_collision_pairs(hand.mj_model), device=hand.device)
            i, j = torch.triu_indices(len(core_geom), len(core_geom), 1, device=hand.device)
            keep = collide[core_geom[i], core_geom[j]]
            self._self_pairs = torch.stack([i[keep], j[keep]])
        surfaces = FingerSurfaces(hand)
        # Which core points belong to each settled finger (its links and their descendants) [F, S].
        self._finger_core = torch.stack(
            [torch.isin(core_geom, surfaces.geoms[surfaces.names.index(f)]) for f in fingers]
        )
        self.trace: list[dict[str, float]] | None = None  # set to [] to record the loss terms per iteration
        self.steps: Tensor | None = None  # the optimiser steps each grasp of the last `settle` call took
        self._shapes = RoundedBoxSDF(hand)
        # Per (object, seed) what settling reads of it, built once (`_object`): a few of the latest objects.
        self._objects: OrderedDict[tuple[int, int], tuple[weakref.ref, ObjectGeometry]] = OrderedDict()
        groups = np.asarray(hand.anchor_fingers)
        self._finger_anchor = torch.zeros(len(fingers), len(groups), dtype=torch.bool, device=hand.device)
        for i, f in enumerate(fingers):
            self._finger_anchor[i] = torch.as_tensor(groups == f, device=hand.device)

    OBJECT_CACHE = 4  # objects whose geometry is kept

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without the object cache (weak references; rebuilt on use), e.g. to send to a Ray task."""
        state = dict(self.__dict__)
        state["_objects"] = OrderedDict()
        return state

    def _object(self, obj: ObjectAsset, seed: int) -> ObjectGeometry:
        """The ObjectGeometry of `obj` for `seed`, built on its first use and kept while the object lives."""
        key = (id(obj), int(seed))
        hit = self._objects.get(key)
        if hit is not None and hit[0]() is obj:
            self._objects.move_to_end(key)
            return hit[1]
        geo = ObjectGeometry.build(obj, self.cfg, seed, self.hand.dtype, self.hand.device)
        self._objects[key] = (weakref.ref(obj), geo)
        while len(self._objects) > self.OBJECT_CACHE:
            self._objects.popitem(last=False)
        return geo

    def _anchor_part_distance(self, anchors: Tensor, part_pts: Tensor, part_ids: Tensor, n_parts: int) -> Tensor:
        """Distance from every anchor to every part's samples [B, A, n_parts]."""
        d = torch.cdist(anchors, part_pts[None].expand(anchors.shape[0], -1, -1))
        out = torch.full((*anchors.shape[:2], n_parts), float("inf"), dtype=anchors.dtype, device=anchors.device)
        for p in range(n_parts):
            sel = part_ids == p
            if bool(sel.any()):
                out[:, :, p] = d[:, :, sel].min(-1).values
        return out

    def _near(self, pos: Tensor, rot: Tensor, cloud: Tensor) -> Tensor:
        """Per grasp, the object samples nearest the hand [B, K, 3] (link frames `pos`, `rot` of the grasps)."""
        with torch.no_grad():
            pts = cloud[None].expand(pos.shape[0], -1, -1)
            # The rounded-box form of the collision geoms: the same distance (to 2e-7 m) at a third of the time.
            d = self._shapes.typed_distances(pts, pos, rot)[0].amin(-1)
            k = min(self.cfg.near_points, cloud.shape[0])
            idx = d.topk(k, dim=1, largest=False).indices
        return torch.gather(pts, 1, idx[..., None].expand(-1, -1, 3)).contiguous()

    def _hand_overlap(self, points: Tensor, pos: Tensor, rot: Tensor, margin: float) -> Tensor:
        """Sum over points [B, P, 3] of max(0, margin - d) [B], d their signed distance to the hand's collision geoms.

        The distance is a minimum over geoms and the term is zero outside the margin: each point's nearest geom
        and whether it counts are found without a graph, and only the points that count are evaluated again
        with one, against that geom. Same value and gradient as the dense [B, P, G] evaluation, whose backward
        was the largest single cost of settling.
        """
        sdf = self._shapes
        with torch.no_grad():
            d_all, order = sdf.typed_distances(points, pos, rot)  # [B, P, G]
            # The margin is widened by a hair: both evaluations round differently, neither may drop a point.
            b, p = torch.nonzero(d_all.amin(-1) < margin + 1e-6, as_tuple=True)
            g = order[d_all[b, p].argmin(-1)]  # (an index only where needed: min with indices is slow)
        out = pos.new_zeros(points.shape[0])
        if len(b) == 0:
            return out
        c, r = sdf.frames(pos, rot)  # [B, G, 3(, 3)]
        local = ((points[b, p] - c[b, g])[:, None, :] @ r[b, g]).squeeze(1)  # R^T (x - c)
        d_sel = sdf.rounded_box(local, sdf.half_ext.to(local)[g], sdf.radius_.to(local)[g])
        return out.index_add(0, b, torch.relu(margin - d_sel))

    @staticmethod
    def _link_points(pos: Tensor, rot: Tensor, link: Tensor, off: Tensor) -> Tensor:
        """Points [B, K, 3] fixed in links `link` [B, K] at offsets `off` [B, K, 3], a different set per grasp."""
        b, k = link.shape
        r = torch.gather(rot.reshape(b, -1, 9), 1, link[..., None].expand(-1, -1, 9)).reshape(b, k, 3, 3)
        t = torch.gather(pos, 1, link[..., None].expand(-1, -1, 3))
        return (r @ off.to(r)[..., None]).squeeze(-1) + t

    def _self_penetration(self, pos: Tensor, rot: Tensor) -> Tensor:
        """`HandModel.self_penetration` [B] from link frames already computed."""
        hand = self.hand
        return hand.self_penetration_from_points(hand.transform_points(*hand.penetration_layout, pos, rot))

    def _near_collision(self, surf: Tensor, union: ConvexUnion) -> Tensor:
        """Per grasp, indices of the hand's collision samples nearest the pieces [B, K]."""
        with torch.no_grad():
            d = union.signed_distance(surf)
            k = min(self.cfg.near_collision_points, surf.shape[1])
            return d.topk(k, dim=1, largest=False).indices

    def _near_self_pairs(self, core: Tensor) -> Tensor:
        """Core-point pairs [2, K] within 1 cm of touching in some grasp of the batch (of `_self_pairs`)."""
        pairs = self._self_pairs
        assert pairs is not None
        r = self._skeleton_radius
        n = core.shape[1]
        reach = r[pairs[0]] + r[pairs[1]] + self.cfg.self_clearance + 0.01
        with torch.no_grad():
            near = torch.zeros(pairs.shape[1], dtype=torch.bool, device=core.device)
            # All core distances of a grasp by one cdist (a GEMM), read at the pairs; grasps in blocks of about
            # 4M distances (a LEAP hand has millions of pairs). Only a 1 cm window: the GEMM's rounding is moot.
            flat = pairs[0] * n + pairs[1]
            for block in core.split(max(1, 4_000_000 // (n * n))):
                gap = torch.cdist(block, block).reshape(len(block), -1)[:, flat]
                near |= (gap < reach).any(0)
        return pairs[:, near]

    def self_overlap(self, core: Tensor, pairs: Tensor) -> Tensor:
        """Overlap (m) of hand collision geoms that MuJoCo collides with each other, summed over core pairs [B]."""
        r = self._skeleton_radius
        # index_select rather than indexing: the same values, and its backward is an index_add, not a far slower
        # accumulating index_put.
        d = (core.index_select(1, pairs[0]) - core.index_select(1, pairs[1])).norm(dim=-1)
        return torch.relu(self.cfg.self_clearance + r[pairs[0]] + r[pairs[1]] - d).sum(1)

    def targets(
        self, pose: Tensor, part_pts: Tensor, part_ids: Tensor, n_parts: int, named: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Per finger: the anchor to settle [B, F], its part [B, F] and whether the finger has one [B, F].

        `named` [B, F] (part index, -1: none): the part the sentence names for each finger; with
        `named_threshold` > 0 such a finger is settled onto that part (its anchor nearest to it) when within
        the threshold, instead of onto the part it is nearest to.
        """
        with torch.no_grad():
            anchors = self.hand.contact_anchors(pose)
            d = self._anchor_part_distance(anchors, part_pts, part_ids, n_parts)  # [B, A, P]
            dmin, part = d.min(-1)  # [B, A]
            big = torch.finfo(d.dtype).max
            per = torch.where(self._finger_anchor[None], dmin[:, None, :], torch.full_like(dmin[:, None, :], big))
            best, anchor = per.min(-1)  # [B, F]
            fpart = torch.gather(part, 1, anchor)
            active = best <= self.cfg.contact_threshold
            # A free object needs an opposing contact: the thumb is brought in from further away.
            if "thumb" in self.fingers:
                ti = self.fingers.index("thumb")
                active[:, ti] |= best[:, ti] <= self.cfg.thumb_threshold
            if named is not None and self.cfg.named_threshold > 0:
                anchor, fpart, active = self._named_targets(d, named, anchor, fpart, active)
        return anchor, fpart, active

    def _named_targets(
        self, d: Tensor, named: Tensor, anchor: Tensor, fpart: Tensor, active: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """`targets` with each named finger [B, F] on its named part, given anchor-part distances d [B, A, P]."""
        named = named.to(device=d.device, dtype=torch.long)
        if named.shape != anchor.shape:
            raise SettleError(f"named must be [grasps, fingers] = {tuple(anchor.shape)}, got {tuple(named.shape)}")
        want = named >= 0
        part = named.clamp(min=0)  # [B, F]
        b, a, _ = d.shape
        # Each anchor's distance to each finger's named part [B, F, A]; anchors of other fingers never count.
        dn = torch.gather(d.transpose(1, 2), 1, part[:, :, None].expand(-1, -1, a))
        dn = torch.where(self._finger_anchor[None], dn, torch.full_like(dn, torch.finfo(d.dtype).max))
        near, nearest = dn.min(-1)  # [B, F]
        use = want & (near <= self.cfg.named_threshold)
        return torch.where(use, nearest, anchor), torch.where(use, part, fpart), active | use

    def squeeze_weights(self, pose: Tensor, anchor: Tensor, normals: Tensor, active: Tensor) -> Tensor:
        """Relative normal force of each settled finger under a fixed-depth squeeze [B, F] (mean 1 over active)."""
        with torch.enable_grad():
            x = pose.detach().clone().requires_grad_()
            a = torch.gather(self.hand.contact_anchors(x), 1, anchor[..., None].expand(-1, -1, 3))
            s = (a * normals.detach()).sum(-1)  # [B, F]
            # Each row of the batch depends on its own pose only: one backward per finger gives every J_n.
            rows = [
                torch.autograd.grad(s[:, f].sum(), x, retain_graph=f + 1 < s.shape[1])[0][:, 6:]
                for f in range(s.shape[1])
            ]
        jn2 = torch.stack(rows, 1).pow(2).sum(-1)  # [B, F]
        c = 1.0 / (jn2 + self.cfg.fc_damping**2) * active
        return c / (c.sum(1, keepdim=True) / active.sum(1, keepdim=True).clamp(min=1)).clamp(min=1e-12)

    @overload
    def settle(
        self,
        pose: Tensor,
        obj: ObjectAsset,
        seed: int = 0,
        return_energy: Literal[False] = False,
        named: Tensor | None = None,
    ) -> Tensor: ...

    @overload
    def settle(
        self,
        pose: Tensor,
        obj: ObjectAsset,
        seed: int = 0,
        *,
        return_energy: Literal[True],
        named: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]: ...

    # A flag known only at run time: the caller branches on it (typeshed's convention for such returns).
    @overload
    def settle(
        self, pose: Tensor, obj: ObjectAsset, seed: int = 0, return_energy: bool = False, named: Tensor | None = None
    ) -> Any: ...

    def settle(
        self, pose: Tensor, obj: ObjectAsset, seed: int = 0, return_energy: bool = False, named: Tensor | None = None
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Settled poses [B, 6 + J] for grasps `pose` [B, 6 + J] of `obj` (an ObjectAsset).

        With `return_energy`, also each settled grasp's energy [B]: the objective without the pull towards the
        starting pose (penetration, contact, part, balance, joint-limit and self terms with their weights),
        evaluated once more at the settled pose. What settling could not remove is left in it, and a grasp
        with more left fails the simulated tests more often (docs/grasping.md), so it ranks candidates.
        `named` [B, F]: the part index the sentence names for each finger of `self.fingers` (-1: none), used
        when `named_threshold` > 0 (`targets`).
        """
        cfg = self.cfg
        if pose.shape[0] == 0:
            empty = pose.clone()
            return (empty, pose.new_zeros(0)) if return_energy else empty
        geo = self._object(obj, seed)
        run = self._start(pose, geo, named)
        # What each grasp of the input ended at; grasps that stop early fill theirs in as they leave the batch.
        done_pose, done_energy = run.pose0.clone(), run.pose0.new_zeros(len(run.pose0))
        self.steps = torch.full((len(run.pose0),), cfg.iterations, dtype=torch.long)
        energy: Tensor | None = None
        # With return_energy one evaluation more, without a step: the energy of the pose returned.
        for it in range(cfg.iterations + int(return_energy)):
            if cfg.lr_final != 1.0 and it < cfg.iterations:
                # Not set at 1.0: the old steps, bit for bit.
                frac = lr_scale(it, cfg.iterations, cfg.lr_final)
                for group, lr in zip(run.opt.param_groups, (cfg.lr_t, cfg.lr_r, cfg.lr_q)):
                    group["lr"] = lr * frac
            x = torch.cat([run.t, run.r, run.q], 1)
            terms = self._terms(run, geo, obj, x, it)
            l_quality = (
                cfg.lambda_pen * terms["pen"]
                + cfg.lambda_contact * terms["contact"]
                + cfg.lambda_part * terms["part"]
                + cfg.lambda_fc * terms["fc"]
                + cfg.lambda_joint * terms["joint"]
                + cfg.lambda_spen * terms["spen"]
                + cfg.lambda_self * terms["self"]
            )
            if it == cfg.iterations:
                energy = l_quality.detach()
                break
            loss = l_quality + terms["reg"]
            if self.trace is not None:
                self.trace.append({k: float(v.detach().sum()) for k, v in terms.items()})
            finished = self._converged(run, loss) if cfg.stop_tol > 0 else None
            if finished is not None:
                # Returned as they are now, before this step; their energy is the one just evaluated.
                done_pose[run.rows[finished]] = x.detach()[finished]
                done_energy[run.rows[finished]] = l_quality.detach()[finished]
                self.steps[run.rows[finished].cpu()] = it
                if bool(finished.all()):
                    run.rows = run.rows[:0]
                    break
            self._step(run, loss)
            if finished is not None:
                # The rest run on as a smaller batch: every per-grasp tensor (and Adam's state) loses those rows.
                run.keep(torch.nonzero(~finished).squeeze(1))
        if len(run.rows):
            done_pose[run.rows] = torch.cat([run.t, run.r, run.q], 1).detach()
            if energy is not None:
                done_energy[run.rows] = energy
        if return_energy:
            assert energy is not None or not len(run.rows)
            return done_pose, done_energy
        return done_pose

    def _start(self, pose: Tensor, geo: ObjectGeometry, named: Tensor | None = None) -> _SettleRun:
        """The state of a `settle` call on grasps `pose` [B, 6 + J]: targets, the optimiser, the caches."""
        cfg, hand = self.cfg, self.hand
        pose0 = pose.detach().to(hand.device, hand.dtype)
        if cfg.couple:
            pose0 = hand.couple(pose0)  # the settled grasp starts (and is pulled back) on the couplings
        anchor, fpart, active = self.targets(pose0, geo.part_pts, geo.part_ids, geo.n_parts, named)
        # Each grasp's settled anchors as points of their links [B, F]: one frame gather per step, not all anchors.
        a_link, a_off = (x[anchor] for x in hand.anchor_layout)
        t = pose0[:, :3].clone().requires_grad_()
        r = pose0[:, 3:6].clone().requires_grad_()
        q = pose0[:, 6:].clone().requires_grad_()
        # Adam steps are about lr per iteration: millimetres for the root, a few milliradians for the joints.
        opt = torch.optim.Adam(
            [{"params": [t], "lr": cfg.lr_t}, {"params": [r], "lr": cfg.lr_r}, {"params": [q], "lr": cfg.lr_q}]
        )
        target_mask = geo.part_masks[fpart]  # [B, F, N]
        w = active.to(hand.dtype)
        part_w = w
        if named is not None and cfg.named_threshold > 0 and cfg.named_weight != 1.0:
            on_named = active & (fpart == named.to(fpart.device))
            part_w = w * torch.where(on_named, cfg.named_weight, 1.0).to(hand.dtype)
        return _SettleRun(
            rows=torch.arange(len(pose0), device=hand.device),
            pose0=pose0,
            anchor=anchor,
            w=w,
            part_w=part_w,
            a_link=a_link,
            a_off=a_off,
            target_mask=target_mask,
            off_part=torch.ones(target_mask.shape, dtype=hand.dtype, device=hand.device),  # 1 m: never the nearest
            t=t,
            r=r,
            q=q,
            opt=opt,
            # The simulator collides the convex pieces, which bulge past the mesh over concavities: the grasp is
            # settled on them, or the test would start with fingers inside the object and knock it away.
            core_planes=PlaneTracker(geo.union),
        )

    def _terms(self, run: _SettleRun, geo: ObjectGeometry, obj: Any, x: Tensor, it: int) -> dict[str, Tensor]:
        """The objective's terms [b] at poses x of step `it`: pen, contact, part, fc, joint, spen, self, reg."""
        cfg = self.cfg
        # The terms are built in the order of the single loop they came from: the backward pass then sums
        # gradients in the same order, bit for bit.
        pos, rot, surf_c, core = self._moved_points(run, geo, x, it)
        l_pen, gap = self._penetration(run, geo.union, pos, rot, surf_c, core)
        l_contact, l_part, l_fc = self._contact_terms(run, geo, obj, x, pos, rot, gap, it)
        l_joint = joint_limit_energy(x[:, 6:], *(v.to(self.hand.dtype) for v in self.hand.joint_limits))
        l_spen = self._self_penetration(pos, rot)
        l_self = (
            self.self_overlap(core, run.self_pairs)
            if self._self_pairs is not None and run.self_pairs is not None
            else torch.zeros_like(l_spen)
        )
        pose0 = run.pose0
        l_reg = (
            cfg.lambda_reg_t * ((x[:, :3] - pose0[:, :3]) ** 2).sum(-1) / 1e-4
            + cfg.lambda_reg_r * ((x[:, 3:6] - pose0[:, 3:6]) ** 2).sum(-1)
            + cfg.lambda_reg_q * ((x[:, 6:] - pose0[:, 6:]) ** 2).sum(-1)
        )
        return {
            "pen": l_pen,
            "contact": l_contact,
            "part": l_part,
            "fc": l_fc,
            "joint": l_joint,
            "spen": l_spen,
            "self": l_self,
            "reg": l_reg,
        }

    def _moved_points(
        self, run: _SettleRun, geo: ObjectGeometry, x: Tensor, it: int
    ) -> tuple[Tensor, Tensor, Tensor | None, Tensor]:
        """Link frames of poses x, the near collision samples [b, K, 3] (None: off) and the cores [b, S, 3].

        Refreshes what is re-picked every few steps (near object samples, near collision samples, near self
        pairs, active planes) in `run`.
        """
        cfg, union = self.cfg, geo.union
        refresh = it % cfg.refresh_every == 0
        # One forward kinematics per step: every point set below is moved by the same link frames.
        pos, rot = self.hand.forward_kinematics(x)
        surf = self._collision.transform(pos, rot) if self._collision is not None else None  # [b, C, 3]
        if refresh:
            run.near = self._near(pos.detach(), rot.detach(), geo.cloud)
            if surf is not None:
                run.near_c = self._near_collision(surf.detach(), union)
        surf_c = None
        if surf is not None:
            assert run.near_c is not None
            surf_c = torch.gather(surf, 1, run.near_c[..., None].expand(-1, -1, 3))
        core = self._skeleton.transform(pos, rot)  # [b, S, 3]
        if self._self_pairs is not None and refresh:
            run.self_pairs = self._near_self_pairs(core.detach())
        if refresh or it % cfg.plane_every == 0:
            # Between these, a sample keeps its plane: the hand moves a fraction of a millimetre per step.
            if surf_c is not None:
                run.planes_c = union.active_planes(surf_c)
            run.planes_s = run.core_planes(core)
        return pos, rot, surf_c, core

    def _penetration(
        self, run: _SettleRun, union: ConvexUnion, pos: Tensor, rot: Tensor, surf_c: Tensor | None, core: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The penetration term [b] and each core point's gap to the pieces [b, S] (for the contact term)."""
        margin = self.cfg.clearance - self.cfg.press
        assert run.near is not None and run.planes_s is not None
        # The hand's exact collision geometry (what the simulator and the penetration metric use).
        l_pen = self._hand_overlap(run.near, pos, rot, margin)
        # ... and the hand's collision surface against the pieces: the samples above miss a fingertip
        # poking into a piece's edge between them. Only the samples nearest the pieces can reach them
        # before the next refresh.
        if surf_c is not None:
            assert run.planes_c is not None
            d_c = union.plane_distance(surf_c, run.planes_c)
            l_pen = l_pen + torch.relu(margin - d_c).sum(1)
        # ... and each geom's core against the pieces: the overlap the simulator resolves, walls included.
        gap = union.plane_distance(core, run.planes_s) - self._skeleton_radius  # [b, S]
        l_pen = l_pen + torch.relu(margin - gap).sum(1)
        return l_pen, gap

    def _contact_terms(
        self, run: _SettleRun, geo: ObjectGeometry, obj: Any, x: Tensor, pos: Tensor, rot: Tensor, gap: Tensor, it: int
    ) -> tuple[Tensor, Tensor, Tensor]:
        """The contact, part and force-balance terms [b] of the settled fingers."""
        cfg, w = self.cfg, run.w
        part_pts = geo.part_pts
        a = self._link_points(pos, rot, run.a_link, run.a_off)  # [b, F, 3]
        # Contact-to-part-sample distances [b, F, N], for the soft normals (with a graph) and the part term.
        # torch.cdist, batched per grasp: one GEMM over the whole batch (faster in backward) rounds a row
        # differently with the batch size, and a flipped nearest sample then moves a grasp by millimetres.
        dp = torch.cdist(a if cfg.fc_tau > 0 else a.detach(), part_pts[None].expand(a.shape[0], -1, -1))
        if cfg.fc_tau > 0:
            n_a = soft_normals(a, part_pts, geo.part_nrm, cfg.fc_tau, dist=dp)
        else:
            _, n_a = obj.signed_distance(a)
        if cfg.contact == "core":
            # The finger's gap to the pieces: touching means gap 0, which is also where penetration starts,
            # so the two terms agree. Pulling a fixed anchor onto the surface instead pushes the rest of a
            # fingertip that is not square to it millimetres into the object.
            far = torch.full_like(gap, 1.0)
            d_a = torch.where(self._finger_core[None], gap[:, None, :], far[:, None, :]).amin(-1)  # [b, F]
        else:
            d_a = geo.union.signed_distance(a)
        l_contact = (w * (d_a + cfg.press) ** 2).sum(1) / 1e-4
        # Distance to the target part's samples stops a contact from sliding onto a neighbouring part.
        with torch.no_grad():
            nearest = torch.where(run.target_mask, dp, run.off_part).argmin(-1)  # [b, F]
        # Distance to the nearest sample of the part, with a graph only through that sample.
        dpart = (a - part_pts[nearest]).norm(dim=-1)
        l_part = (run.part_w * torch.relu(dpart - cfg.part_slack) ** 2).sum(1) / 1e-4
        if cfg.fc_weights == "squeeze":
            if it % cfg.refresh_every == 0:
                run.wf = self.squeeze_weights(x, run.anchor, n_a, w)
        else:
            run.wf = w
        wf = run.wf
        assert wf is not None
        f = (n_a * wf[..., None]).sum(1)
        tau = (torch.cross(a - a.mean(1, keepdim=True), n_a, dim=-1) * wf[..., None]).sum(1) / 0.05
        return l_contact, l_part, (f**2).sum(-1) + (tau**2).sum(-1)

    def _converged(self, run: _SettleRun, loss: Tensor) -> Tensor | None:
        """Early stopping: which rows [b] are done after this objective `loss` [b]; None while none is."""
        cfg = self.cfg
        # The lowest objective so far: Adam's steps make the objective itself jitter, its minimum does not.
        best = loss.detach() if not run.history else torch.minimum(run.history[-1], loss.detach())
        run.history = (run.history + [best])[-(cfg.stop_window + 1) :]
        if len(run.history) <= cfg.stop_window:
            return None
        # Converged: the lowest objective fell by less than stop_tol of itself over the window.
        finished = run.history[0] - run.history[-1] <= cfg.stop_tol * run.history[-1].abs()
        return finished if bool(finished.any()) else None

    def _step(self, run: _SettleRun, loss: Tensor) -> None:
        """One Adam step on the summed objective, then the joints back into their limits (and couplings)."""
        hand = self.hand
        run.opt.zero_grad(set_to_none=True)
        loss.sum().backward()
        run.opt.step()
        with torch.no_grad():
            run.q[:] = hand.clamp_joints(run.q)
            if self.cfg.couple and len(hand.couplings):
                run.q[:] = hand.couplings.project(run.q)


@dataclass
class _SettleRun:
    """What one `ContactSettler.settle` call carries between steps, per grasp still running (row)."""

    rows: Tensor  # [b] which grasp of the input each row is
    pose0: Tensor  # [b, 6 + J] the starting poses, which the regulariser pulls back to
    anchor: Tensor  # [b, F] each finger's settled anchor
    w: Tensor  # [b, F] 1 where the finger settles (has a part within reach), else 0
    part_w: Tensor  # [b, F] the part term's weights: w, times named_weight on a named part
    a_link: Tensor  # [b, F] those anchors' links
    a_off: Tensor  # [b, F, 3] and offsets
    target_mask: Tensor  # [b, F, N] the samples on each finger's target part
    off_part: Tensor  # [b, F, N] 1 m: the distance that stands in for samples off the part
    t: Tensor  # [b, 3] the optimised root translation,
    r: Tensor  # [b, 3] axis-angle
    q: Tensor  # [b, J] and joints (leaves)
    opt: torch.optim.Adam
    core_planes: PlaneTracker
    history: list[Tensor] = field(default_factory=list)  # the last stop_window + 1 lowest objectives [b]
    # Re-picked every refresh_every (plane_every) steps and kept in between.
    near: Tensor | None = None  # [b, K, 3] object samples nearest the hand
    near_c: Tensor | None = None  # [b, K] collision samples nearest the pieces
    planes_c: Tensor | None = None  # [b, K] their active planes
    planes_s: Tensor | None = None  # [b, S] the cores' active planes
    self_pairs: Tensor | None = None  # [2, P] core pairs near touching
    wf: Tensor | None = None  # [b, F] the balance term's finger weights

    def keep(self, keep: Tensor) -> None:
        """Keep rows `keep` of every per-grasp tensor, the caches and Adam's state (grasps leaving the batch)."""
        b = len(self.rows)
        self.core_planes.keep(keep, b)
        for name in (
            "rows",
            "pose0",
            "anchor",
            "w",
            "part_w",
            "a_link",
            "a_off",
            "target_mask",
            "off_part",
            "near",
            "near_c",
            "planes_c",
            "planes_s",
            "wf",
        ):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, value[keep])
        self.history = [h[keep] for h in self.history]
        self.t, self.r, self.q, self.opt = _compact_adam(self.opt, (self.t, self.r, self.q), keep, b)
