"""Grasp-type templates of the human hand: an initial finger posture and a placement rule around a part."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

from dexgys.geometry import matrix_to_axis_angle

if TYPE_CHECKING:
    from dexgys.hands import HandModel  # annotations only: this module does not load dexgys.hands

LONG_FINGERS = ("index", "middle", "ring", "little")


@dataclass(frozen=True)
class GraspTemplate:
    """Initial posture (joint name -> radians), the hand point placed at the target, and how to orient it."""

    name: str
    posture: dict[str, float]
    ref: tuple[str, ...]  # "palm" or fingertip names whose centroid goes to the target point
    standoff: float  # metres between the target surface point and the reference point, along the normal
    align: str  # "perp": fingers across the part's long axis; "any": random roll about the normal
    force_closure: bool  # opposing contact normals expected (not for hooks and presses)


def _fingers(mcp: float, pip: float, dip: float, names=LONG_FINGERS, abd: float = 0.0) -> dict[str, float]:
    out = {}
    for f in names:
        out[f"{f}_mcp_flex"] = mcp
        out[f"{f}_pip"] = pip
        out[f"{f}_dip"] = dip
        out[f"{f}_mcp_abd"] = abd
    return out


def _thumb(cmc_flex: float, cmc_abd: float, mcp_flex: float, ip: float, mcp_abd: float = 0.0) -> dict[str, float]:
    return {
        "thumb_cmc_flex": cmc_flex,
        "thumb_cmc_abd": cmc_abd,
        "thumb_mcp_flex": mcp_flex,
        "thumb_mcp_abd": mcp_abd,
        "thumb_ip": ip,
    }


TEMPLATES: dict[str, GraspTemplate] = {
    # Fingers curled about 60 % around the part, thumb opposed; the palm rests near the surface.
    "power_wrap": GraspTemplate(
        "power_wrap", {**_fingers(0.5, 0.6, 0.3), **_thumb(0.35, 0.5, 0.2, 0.2)}, ("palm",), 0.02, "perp", True
    ),
    # Thumb and index pads opposed; the other fingers tucked out of the way.
    "precision_pinch": GraspTemplate(
        "precision_pinch",
        {
            **_fingers(0.95, 1.3, 0.8, ("middle", "ring", "little")),
            **_fingers(0.55, 0.7, 0.35, ("index",)),
            **_thumb(0.35, 0.6, 0.25, 0.2),
        },
        ("thumb", "index"),
        0.012,
        "any",
        True,
    ),
    # Thumb, index and middle pads meeting around the part.
    "tripod": GraspTemplate(
        "tripod",
        {
            **_fingers(0.95, 1.3, 0.8, ("ring", "little")),
            **_fingers(0.5, 0.65, 0.35, ("index", "middle")),
            **_thumb(0.35, 0.6, 0.25, 0.2),
        },
        ("thumb", "index", "middle"),
        0.012,
        "any",
        True,
    ),
    # Fingers bent at the middle joints like a hook, thumb relaxed away from the part.
    "hook": GraspTemplate(
        "hook", {**_fingers(0.45, 1.35, 0.8), **_thumb(0.0, -0.2, 0.0, 0.0)}, ("index", "middle"), 0.012, "perp", False
    ),
    # Thumb pad pressing against the side of the curled index finger (key grip).
    "lateral_pinch": GraspTemplate(
        "lateral_pinch", {**_fingers(1.0, 1.2, 0.6), **_thumb(0.55, 0.15, 0.2, 0.1)}, ("thumb",), 0.012, "any", True
    ),
    # Index finger nearly straight to press; the other fingers curled around the body.
    "index_press": GraspTemplate(
        "index_press",
        {
            **_fingers(0.75, 0.95, 0.5, ("middle", "ring", "little")),
            **_fingers(0.35, 0.45, 0.2, ("index",)),
            **_thumb(0.4, 0.5, 0.25, 0.25),
        },
        ("index",),
        0.012,
        "any",
        False,
    ),
}


def template_q(hand: HandModel, template: GraspTemplate) -> Tensor:
    """The template posture as a joint vector [J] of the human hand, clipped to the limits."""
    q = torch.zeros(hand.dof, dtype=hand.dtype, device=hand.device)
    for name, v in template.posture.items():
        if name not in hand.joint_names:
            raise KeyError(f"template {template.name!r} names unknown joint {name!r}")
        q[hand.joint_names.index(name)] = v
    return hand.clamp_joints(q)


def reference_point(hand: HandModel, template: GraspTemplate, q: Tensor) -> Tensor:
    """The template's reference point in the root frame [B, 3] for joint vectors q [B, J]."""
    pose = torch.cat([torch.zeros(q.shape[0], 6, dtype=q.dtype, device=q.device), q], 1)
    if template.ref == ("palm",):
        palm = [i for i, f in enumerate(hand.anchor_fingers) if f == "palm"]
        pts = hand.contact_anchors(pose)[:, palm].mean(1)
        # The palm anchors lie on its surface; the reference sits on that surface.
        return pts
    idx = [hand.finger_names.index(f) for f in template.ref]
    return hand.fingertips(pose)[:, idx].mean(1)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True).clip(1e-12)


def approach_mask(normals: np.ndarray, approach: str) -> np.ndarray:
    """Which surface normals allow an approach from `approach` (any, side, top, bottom)."""
    nz = normals[:, 2]
    if approach == "top":
        return nz > 0.6
    if approach == "bottom":
        return nz < -0.6
    if approach == "side":
        return np.abs(nz) < 0.5
    return np.ones(len(normals), dtype=bool)


def place_templates(
    hand: HandModel,
    template: GraspTemplate,
    points: np.ndarray,
    normals: np.ndarray,
    part_points: np.ndarray,
    n: int,
    rng: np.random.Generator,
    q_jitter: float = 0.08,
) -> Tensor:
    """n initial human poses [n, 6 + J]: palm facing target surface points, reference point at a standoff.

    `points`, `normals`: candidate target surface samples on the placed part (already filtered by approach);
    `part_points`: samples of the whole part, for its local long axis.
    """
    pick = rng.integers(0, len(points), n)
    x, nrm = points[pick].astype(np.float64), _unit(normals[pick].astype(np.float64))
    palm = np.asarray(hand.config.palm_normal, dtype=np.float64)
    fingers = np.asarray(hand.config.fingers_axis, dtype=np.float64)
    side = np.cross(palm, fingers)  # completes the hand's right-handed frame (palm, fingers, side)
    local = np.stack([palm, fingers, side], axis=1)  # columns in the root frame
    rots = np.zeros((n, 3, 3))
    for i in range(n):
        want_palm = -nrm[i]
        if template.align == "perp":
            near = part_points[np.linalg.norm(part_points - x[i], axis=1) < 0.03]
            axis = None
            if len(near) >= 8:
                c = near - near.mean(0)
                w, v = np.linalg.eigh(c.T @ c)
                axis = v[:, -1]
                if w[-1] < 1.5 * max(w[-2], 1e-12):
                    axis = None
            if axis is not None:
                f = np.cross(want_palm, axis)
                if np.linalg.norm(f) < 0.3:
                    axis = None
        else:
            axis = None
        if axis is None:
            tmp = rng.normal(size=3)
            f = np.cross(want_palm, tmp)
        else:
            ang = rng.normal(scale=0.25)
            f = np.cross(want_palm, axis)
            f = _unit(f)
            g = np.cross(want_palm, f)
            f = np.cos(ang) * f + np.sin(ang) * g
        f = _unit(f - (f @ want_palm) * want_palm)
        if rng.random() < 0.5 and template.align == "perp":
            f = -f
        s = np.cross(want_palm, f)
        world = np.stack([want_palm, f, s], axis=1)
        rots[i] = world @ local.T
    q0 = template_q(hand, template).cpu().numpy()
    lo, hi = (v.cpu().numpy() for v in hand.joint_limits)
    q = np.clip(q0 + rng.normal(scale=q_jitter, size=(n, hand.dof)), lo, hi)
    qt = torch.as_tensor(q, dtype=hand.dtype, device=hand.device)
    ref = reference_point(hand, template, qt).double().cpu().numpy()
    standoff = template.standoff * (1.0 + 0.3 * rng.random(n))
    target = x + nrm * standoff[:, None]
    t = target - np.einsum("bij,bj->bi", rots, ref)
    rt = torch.as_tensor(rots, dtype=torch.float64)
    aa = matrix_to_axis_angle(rt).to(hand.dtype)
    return torch.cat([torch.as_tensor(t, dtype=hand.dtype), aa, qt.cpu()], 1).to(hand.device)
