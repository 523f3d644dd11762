"""Grasp record files: human grasps (synthesised or captured) in, DexGYSNet-format robot records out."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.atomic import write_json_atomic as _write_json
from dexgys.errors import DexgysError
from dexgys.geometry import matrix_to_axis_angle
from dexgys.hands import HandModel, load_hand


class RecordError(DexgysError, ValueError):
    """A malformed grasp record (the message names the file, the record and the field)."""


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """Write compact JSON to a temp file beside `path`, then os.replace it into place."""
    return _write_json(path, data, compact=True, newline=False)


def read_json_list(path: str | Path) -> list[dict[str, Any]]:
    """A JSON file holding a list of records (or {"grasps": [...]})."""
    p = Path(path)
    if not p.is_file():
        raise RecordError(f"{p}: file not found")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise RecordError(f"{p}: not valid JSON ({exc})") from exc
    if isinstance(doc, dict) and "grasps" in doc:
        doc = doc["grasps"]
    if not isinstance(doc, list):
        raise RecordError(f"{p}: expected a list of grasp records")
    return doc


@dataclass
class HumanBatch:
    """Human grasps ready for HOIR: poses of the `human` model [B, 27], MANO keypoints [B, 21, 3]."""

    records: list[dict[str, Any]]
    poses: Tensor
    keypoints: Tensor
    vertices: list[np.ndarray | None]


def _array(rec: dict, key: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(rec[key], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"{where}: field {key!r} is not numeric ({exc})") from exc
    if a.shape != shape and not (len(shape) == 2 and shape[0] == -1 and a.ndim == 2 and a.shape[1] == shape[1]):
        raise RecordError(f"{where}: field {key!r} has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise RecordError(f"{where}: field {key!r} has non-finite values")
    return a


def load_human_records(path: str | Path, human: HandModel | None = None, fit_iterations: int = 300) -> HumanBatch:
    """Read human grasps: dexgys synthesis output, or captured data (21 MANO-order keypoints, metres).

    Each record needs obj_id, cate_id, action_id and `keypoints` [21][3]; `pose` [27] (the `human` model) is
    optional — without it the pose is fitted to the keypoints; `vertices` [778][3] (MANO) are optional.
    """
    return human_batch(read_json_list(path), path, human, fit_iterations)


def human_batch(
    recs: list[dict[str, Any]],
    source: str | Path = "records",
    human: HandModel | None = None,
    fit_iterations: int = 300,
) -> HumanBatch:
    """Human grasp records (as `load_human_records` reads them) checked and stacked for HOIR; errors name `source`."""
    human = human if human is not None else load_hand("human")
    poses, kps, verts, missing = [], [], [], []
    for i, r in enumerate(recs):
        where = f"{source}: record {i}"
        if not isinstance(r, dict):
            raise RecordError(f"{where}: expected an object")
        for key in ("obj_id", "cate_id", "action_id", "keypoints"):
            if key not in r:
                raise RecordError(f"{where}: missing field {key!r}")
        kps.append(_array(r, "keypoints", (21, 3), where))
        if "pose" in r and r["pose"] is not None:
            poses.append(_array(r, "pose", (6 + human.dof,), where))
        else:
            poses.append(np.zeros(6 + human.dof))
            missing.append(i)
        verts.append(_array(r, "vertices", (-1, 3), where) if r.get("vertices") is not None else None)
    kp = torch.tensor(np.array(kps), dtype=human.dtype).reshape(-1, 21, 3)
    pose = torch.tensor(np.array(poses), dtype=human.dtype).reshape(-1, 6 + human.dof)
    if missing:
        idx = torch.tensor(missing)
        pose[idx] = fit_human_pose(human, kp[idx], iterations=fit_iterations)
    return HumanBatch(recs, pose, kp, verts)


def _keypoint_frame(kp: Tensor) -> Tensor:
    """Rotation [B, 3, 3] whose columns are the human model's (x = thumb side, y, z = fingers) seen in keypoints."""
    z = kp[:, 9] - kp[:, 0]
    z = z / z.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    x = kp[:, 5] - kp[:, 17]
    x = x - (x * z).sum(-1, keepdim=True) * z
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    y = torch.cross(z, x, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def fit_human_pose(human: HandModel, keypoints: Tensor, iterations: int = 300, lr: float = 0.02) -> Tensor:
    """Fit the `human` model's pose [B, 27] to MANO-order keypoints [B, 21, 3] (least squares, Adam)."""
    kp = keypoints.to(human.device, human.dtype)
    b = kp.shape[0]
    with torch.no_grad():
        rest = human.keypoints(human.open_pose(1))
        r_model = _keypoint_frame(rest)[0]
        r = _keypoint_frame(kp) @ r_model.T
        aa = matrix_to_axis_angle(r)
        t = kp[:, 0] - (r @ rest[0, 0])
    lo, hi = (v.to(human.dtype) for v in human.joint_limits)
    z = torch.zeros(b, human.dof, dtype=human.dtype, device=human.device)
    mid = ((0.0 - lo) / (hi - lo)).clamp(0.05, 0.95)
    z += torch.logit(mid)
    params = [t.clone().requires_grad_(), aa.clone().requires_grad_(), z.requires_grad_()]
    opt = torch.optim.Adam(
        [
            {"params": [params[0]], "lr": lr * 0.1},
            {"params": [params[1]], "lr": lr},
            {"params": [params[2]], "lr": lr * 4},
        ]
    )
    for it in range(iterations):
        q = lo + (hi - lo) * torch.sigmoid(params[2])
        pose = torch.cat([params[0], params[1], q], 1)
        loss = ((human.keypoints(pose) - kp) ** 2).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        for g in opt.param_groups:
            g["lr"] = g["lr"] * (0.5 ** (1.0 / max(iterations / 2, 1))) if it > iterations // 2 else g["lr"]
    with torch.no_grad():
        q = lo + (hi - lo) * torch.sigmoid(params[2])
        return torch.cat([params[0], params[1], q], 1)


def robot_record(
    human_rec: dict[str, Any], hand: str, pose: list[float], contacts: dict[str, str | None], index: int
) -> dict[str, Any]:
    """A DexGYSNet-format record of a retargeted grasp (guidance left empty for the annotation step)."""
    return {
        "cate_id": human_rec["cate_id"],
        "obj_id": human_rec["obj_id"],
        "action_id": human_rec["action_id"],
        "guidance": "",
        "dex_grasp": [round(float(v), 6) for v in pose],
        "hand": hand,
        "contacts": contacts,
        "human_index": index,
        "intent": human_rec.get("intent"),
        "variant": human_rec.get("variant"),
    }
