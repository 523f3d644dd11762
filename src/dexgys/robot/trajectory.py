"""A grasp as a timed trajectory in the robot's world frame: approach, reach, pregrasp, grasp, squeeze.

The grasp is first put on the hand as built (`dexgys.sim.coupled.map_onto_hand`: joint limits, couplings), then
takes dgb-fc's rule (the evaluation's default test): the pregrasp and the squeeze keep the grasp's wrist, with
the joints scaled by `[dgb_fc] pregrasp_scale` (0.9) and `squeeze_scale` (1.1) of the simulation config. Every
waypoint is clipped to the robot's joint limits (the model's, narrowed by the robot's own ranges in the `[robot]`
table: the simulation presses a limit, a robot's controller would refuse the command) and each clip is reported
in the grasp's `clipped` list, by the robot's joint names. The hand comes in open (its config's `open_pose`):
the approach starts `approach_distance` behind the grasp's wrist, against the palm's facing direction, and moves
straight in (the reach); only then do the fingers take the pregrasp shape. A hand shaped before it comes in
sweeps its fingertips through the object on the way (a wrap's fingers reach past the object's far side).

Between waypoints the wrist moves on a straight line with its orientation slerped and the joints move linearly,
as DexGraspBench's `control_hand_with_interp` does; `GraspTrajectory.sample` gives that motion at any time.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation, Slerp

from dexgys.hands import HandModel
from dexgys.robot.naming import RobotMap, TrajectoryError, robot_map
from dexgys.sim.coupled import map_onto_hand

FORMAT = "dexgys-trajectory/1"
PHASES = ("approach", "reach", "pregrasp", "grasp", "squeeze")
LIMIT_TOLERANCE = 1e-9  # rad: a grasp on its limit after map_onto_hand's clip is on it, not past it


@dataclass(frozen=True)
class TrajectoryConfig:
    """Timing and approach of the exported trajectories (SI: metres, seconds)."""

    approach_distance: float = 0.10  # m behind the pregrasp, against the palm's facing direction
    approach_time: float = 2.0  # s from the approach start to the reach (open hand at the grasp's wrist)
    preshape_time: float = 1.0  # s from the reach to the pregrasp (the fingers shaped, not touching yet)
    close_time: float = 1.0  # s from the pregrasp to the grasp
    squeeze_time: float = 0.5  # s from the grasp to the squeeze
    pregrasp_scale: float = 0.9  # joints of the pregrasp (dgb-fc's rule)
    squeeze_scale: float = 1.1  # joints of the squeeze (dgb-fc's rule)

    def __post_init__(self) -> None:
        for name in (
            "approach_distance",
            "approach_time",
            "preshape_time",
            "close_time",
            "squeeze_time",
            "pregrasp_scale",
            "squeeze_scale",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise TrajectoryError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("approach_time", "preshape_time", "close_time", "squeeze_time"):
            if getattr(self, name) <= 0:
                raise TrajectoryError(f"{name} must be > 0 s, got {getattr(self, name)!r}")

    @classmethod
    def from_sim_config(cls, sim_cfg: Any, **kwargs: Any) -> TrajectoryConfig:
        """The config with dgb-fc's pregrasp and squeeze scales of a simulation config."""
        return cls(pregrasp_scale=sim_cfg.dgb_fc.pregrasp_scale, squeeze_scale=sim_cfg.dgb_fc.squeeze_scale, **kwargs)


def pose_matrix(position: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """A 4x4 homogeneous transform of a position (m) and a unit quaternion (w, x, y, z)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(np.asarray(quat_wxyz, dtype=float), scalar_first=True).as_matrix()
    out[:3, 3] = position
    return out


def check_object_pose(matrix: np.ndarray) -> np.ndarray:
    """A 4x4 rigid transform, checked (finite, rotation orthonormal with det +1, last row 0 0 0 1)."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise TrajectoryError(f"the object pose must be a finite 4x4 matrix, got shape {m.shape}")
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise TrajectoryError("the object pose's rotation is not a rotation (not orthonormal, or a reflection)")
    if not np.allclose(m[3], [0, 0, 0, 1]):
        raise TrajectoryError(f"the object pose's last row must be 0 0 0 1, got {m[3].tolist()}")
    return m


@dataclass
class Waypoint:
    """One phase's end: the wrist (hand root) in the world frame and the hand's joints."""

    phase: str
    time: float  # s from the trajectory's start
    position: np.ndarray  # [3] m, world frame
    quat_wxyz: np.ndarray  # [4] world frame
    q: np.ndarray  # [J] our joint angles (rad), hand order


@dataclass
class GraspTrajectory:
    """One grasp's trajectory: waypoints, the robot's names for them, and what the limits check found."""

    rmap: RobotMap
    waypoints: list[Waypoint]
    index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)
    clipped: list[dict[str, Any]] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Time of the last waypoint (s)."""
        return self.waypoints[-1].time

    def waypoint(self, phase: str) -> Waypoint:
        """The waypoint that ends `phase`."""
        for w in self.waypoints:
            if w.phase == phase:
                return w
        raise KeyError(phase)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position [3], quaternion wxyz [4], our joints [J]) at time t: lines, slerp and linear joints."""
        ws = self.waypoints
        if t <= ws[0].time:
            w = ws[0]
            return w.position.copy(), w.quat_wxyz.copy(), w.q.copy()
        for a, b in zip(ws, ws[1:]):
            if t <= b.time:
                u = (t - a.time) / (b.time - a.time)
                rot = Slerp([0.0, 1.0], Rotation.from_quat([a.quat_wxyz, b.quat_wxyz], scalar_first=True))(u)
                return ((1 - u) * a.position + u * b.position, rot.as_quat(scalar_first=True), (1 - u) * a.q + u * b.q)
        w = ws[-1]
        return w.position.copy(), w.quat_wxyz.copy(), w.q.copy()

    def to_dict(self) -> dict[str, Any]:
        """The grasp's entry of a trajectory file: waypoints with wrist pose, robot joints and actuators."""
        points = []
        for w in self.waypoints:
            rq = self.rmap.joints(w.q)
            points.append(
                {
                    "phase": w.phase,
                    "time_from_start": round(float(w.time), 9),
                    "wrist": {
                        "position": [float(x) for x in w.position],
                        "quaternion_wxyz": [float(x) for x in w.quat_wxyz],
                    },
                    "joints": [float(x) for x in rq],
                    "actuators": [float(x) for x in self.rmap.actuators(rq)],
                }
            )
        return {
            "index": self.index,
            **self.meta,
            "duration": float(self.duration),
            "clipped": self.clipped,
            "points": points,
        }


def _check_limits(
    rmap: RobotMap, q: np.ndarray, phase: str, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """`q` clipped to the limits, and one note per joint that had to be clipped (robot names and convention)."""
    out = np.clip(q, lo, hi)
    notes = []
    for j in np.nonzero(np.abs(out - q) > LIMIT_TOLERANCE)[0]:
        r = int(np.nonzero(rmap.joint_matrix[:, j])[0][0])
        s, off = rmap.joint_matrix[r, j], rmap.joint_offset[r]
        notes.append(
            {
                "phase": phase,
                "joint": rmap.joint_names[r],
                "wanted": float(s * q[j] + off),
                "sent": float(s * out[j] + off),
                "lower": float(rmap.lower[r]),
                "upper": float(rmap.upper[r]),
            }
        )
    return out, notes


def build_trajectory(
    hand: HandModel,
    pose: np.ndarray,
    object_pose: np.ndarray,
    cfg: TrajectoryConfig,
    actuation: Any,
    index: int = 0,
    meta: dict[str, Any] | None = None,
) -> GraspTrajectory:
    """The trajectory of one grasp pose [6 + J] (object frame) with the object at `object_pose` (4x4, world)."""
    rmap = robot_map(hand)
    pose = np.asarray(pose, dtype=float).reshape(-1)
    if pose.shape != (6 + hand.dof,) or not np.isfinite(pose).all():
        raise TrajectoryError(f"grasp {index}: pose must be {6 + hand.dof} finite numbers for hand {hand.name!r}")
    world_obj = check_object_pose(object_pose)
    mapped, coupling_error = map_onto_hand(hand, pose, actuation)
    # The robot's limits: the model's, narrowed by the robot's own ranges of its [robot] table.
    lo, hi = rmap.our_limits()
    clipped: list[dict[str, Any]] = []
    coupled = bool(actuation.coupled and len(hand.couplings))
    phases = {}
    for phase, scale in (("pregrasp", cfg.pregrasp_scale), ("grasp", 1.0), ("squeeze", cfg.squeeze_scale)):
        qs, notes = _check_limits(rmap, mapped[6:] * scale, phase, lo, hi)
        clipped += notes
        # A clip can move one joint of a coupled pair alone: the pair goes back onto its coupling (the hand's
        # one actuator drives the pair's sum; its joints follow the coupling), within the limits.
        phases[phase] = np.clip(hand.couplings.project(qs), lo, hi) if coupled and notes else qs
    q_pre, q, q_sq = phases["pregrasp"], phases["grasp"], phases["squeeze"]
    obj_hand = pose_matrix(mapped[:3], Rotation.from_rotvec(mapped[3:6]).as_quat(scalar_first=True))
    world_hand = world_obj @ obj_hand
    facing = world_hand[:3, :3] @ np.asarray(hand.config.palm_normal, dtype=float)
    facing /= np.linalg.norm(facing)
    quat = Rotation.from_matrix(world_hand[:3, :3]).as_quat(scalar_first=True)
    quat = quat if quat[0] >= 0 else -quat  # one of the two: w >= 0
    at = world_hand[:3, 3]
    q_open = np.clip(hand.open_pose(1, dtype=torch.float64)[0, 6:].detach().cpu().numpy(), lo, hi)
    t1 = cfg.approach_time
    t2 = t1 + cfg.preshape_time
    t3 = t2 + cfg.close_time
    t4 = t3 + cfg.squeeze_time
    ws = [
        Waypoint("approach", 0.0, at - cfg.approach_distance * facing, quat, q_open.copy()),
        Waypoint("reach", t1, at.copy(), quat, q_open.copy()),
        Waypoint("pregrasp", t2, at.copy(), quat, q_pre),
        Waypoint("grasp", t3, at.copy(), quat, q.copy()),
        Waypoint("squeeze", t4, at.copy(), quat, q_sq),
    ]
    info = dict(meta or {})
    info["coupling_error_deg"] = float(np.degrees(coupling_error))
    return GraspTrajectory(rmap, ws, index=index, meta=info, clipped=clipped)


def trajectory_document(
    hand: HandModel,
    trajectories: list[GraspTrajectory],
    object_pose: np.ndarray,
    cfg: TrajectoryConfig,
    source: str = "",
    skipped: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The JSON document of `dexgys export-trajectory`: the robot's names and limits, then one entry per grasp."""
    rmap = robot_map(hand)
    lo_a, hi_a = rmap.actuator_limits()
    rot = Rotation.from_matrix(object_pose[:3, :3]).as_quat(scalar_first=True)
    return {
        "format": FORMAT,
        "source": source,
        "hand": hand.name,
        "units": {"position": "m", "angle": "rad", "time": "s", "quaternion": "w, x, y, z"},
        "robot": {
            "description": rmap.naming.description,
            "naming_source": rmap.naming.source,
            "wrist_frame": rmap.naming.root_frame,
            "world_frame": "the frame --object-pose is given in",
            "joint_names": rmap.joint_names,
            "joint_limits": {"lower": rmap.lower.tolist(), "upper": rmap.upper.tolist()},
            "actuator_names": rmap.actuator_names,
            "actuator_joints": {a.name: list(a.joints) for a in rmap.naming.actuators},
            "actuator_limits": {"lower": lo_a.tolist(), "upper": hi_a.tolist()},
        },
        "object_pose": {"position": [float(x) for x in object_pose[:3, 3]], "quaternion_wxyz": [float(x) for x in rot]},
        "timing": {
            "approach_distance": cfg.approach_distance,
            "approach_time": cfg.approach_time,
            "preshape_time": cfg.preshape_time,
            "close_time": cfg.close_time,
            "squeeze_time": cfg.squeeze_time,
            "pregrasp_scale": cfg.pregrasp_scale,
            "squeeze_scale": cfg.squeeze_scale,
            "interpolation": "wrist: straight line and slerp; joints: linear (between waypoints)",
        },
        "grasps": [t.to_dict() for t in trajectories],
        "skipped": skipped or [],
    }


def read_trajectory(doc: dict[str, Any], hand: HandModel, index: int = 0) -> GraspTrajectory:
    """The `index`-th grasp of a trajectory document, back as a GraspTrajectory (robot joints -> ours)."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise TrajectoryError(f"not a {FORMAT} document")
    rmap = robot_map(hand)
    try:
        if doc.get("hand") != hand.name or doc["robot"]["joint_names"] != rmap.joint_names:
            raise TrajectoryError(f"the document is for hand {doc.get('hand')!r} with other joint names")
        entry = doc["grasps"][index]
        ws = []
        for p in entry["points"]:
            q = np.asarray(p["joints"], dtype=float)
            if q.shape != (len(rmap.joint_names),):
                raise TrajectoryError(f"grasp {index}: a point has {q.size} joints, the hand {len(rmap.joint_names)}")
            ws.append(
                Waypoint(
                    p["phase"],
                    float(p["time_from_start"]),
                    np.asarray(p["wrist"]["position"], dtype=float),
                    np.asarray(p["wrist"]["quaternion_wxyz"], dtype=float),
                    rmap.ours(q),
                )
            )
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise TrajectoryError(f"not a readable {FORMAT} document: grasp {index}: {type(exc).__name__}: {exc}") from None
    if not ws:
        raise TrajectoryError(f"grasp {index} has no points")
    meta = {k: v for k, v in entry.items() if k not in ("index", "points", "clipped", "duration")}
    return GraspTrajectory(rmap, ws, index=int(entry["index"]), meta=meta, clipped=list(entry.get("clipped", [])))


def parse_object_pose(text: str) -> np.ndarray:
    """--object-pose: "x,y,z" (m), "x,y,z,qw,qx,qy,qz", or a JSON file {"position", "quaternion_wxyz"} or
    {"matrix": 4x4}; returns the 4x4 transform (object frame -> world frame)."""
    p = Path(text)
    if p.suffix.lower() == ".json" or p.is_file():
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise TrajectoryError(f"--object-pose {text}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TrajectoryError(f"--object-pose {text}: not a readable JSON file ({exc})") from None
        if not isinstance(doc, dict):
            raise TrajectoryError(
                f"--object-pose {text}: expected a JSON object with position and quaternion_wxyz, or matrix"
            )
        if "matrix" in doc:
            try:
                m = np.asarray(doc["matrix"], dtype=float)
            except (TypeError, ValueError):
                raise TrajectoryError(f"--object-pose {text}: matrix must be 4 rows of 4 numbers") from None
            return check_object_pose(m)
        try:
            values = [*doc["position"], *doc.get("quaternion_wxyz", [1.0, 0.0, 0.0, 0.0])]
        except (KeyError, TypeError):
            raise TrajectoryError(
                f"--object-pose {text}: needs position (3 numbers, m) and optionally "
                "quaternion_wxyz (4 numbers), or matrix (4x4)"
            ) from None
    else:
        values = [v for v in text.replace(" ", ",").split(",") if v.strip()]
    try:
        nums = np.asarray([float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"--object-pose {text!r}: not numbers; give x,y,z (m) or x,y,z,qw,qx,qy,qz") from None
    if len(nums) not in (3, 7):
        raise TrajectoryError(f"--object-pose {text!r}: {len(nums)} numbers; give x,y,z (m) or x,y,z,qw,qx,qy,qz")
    if not np.isfinite(nums).all():
        raise TrajectoryError(f"--object-pose {text!r}: holds non-finite numbers")
    quat = nums[3:] if len(nums) == 7 else np.array([1.0, 0.0, 0.0, 0.0])
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise TrajectoryError(f"--object-pose {text!r}: the quaternion (w, x, y, z) has norm {norm:.4g}, not 1")
    return pose_matrix(nums[:3], quat / norm)
