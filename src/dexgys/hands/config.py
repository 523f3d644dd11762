"""Per-hand configuration files (one TOML per hand, in the spirit of dex-retargeting).

A hand's facts live in three files, each with one owner and one reader, on purpose:

- `dexgys/hands/configs/<hand>.toml` (this module): the hand itself, what its MJCF/URDF does not say: fingers
  and their words, palm frame, penetration keypoints, contact anchors, joint couplings, the real robot's joint
  and actuator names. Every package reads it through `HandModel.config`.
- `dexgys/synthesis/configs/<hand>.toml` (`dexgys.synthesis.hoir.JointMapping`): how human grasps map onto the
  hand (HOIR's step-1 joint table) and HOIR's per-hand tuning. Only dataset synthesis reads it.
- `[actuation.<hand>]` of `dexgys/sim/configs/default.toml` (`dexgys.sim.config`): how the simulator drives the
  hand (gains, force range, armature, damping), beside every other simulation parameter.

They stay apart because the dataset builder's stage keys hash the second and third as they are (the retargeting
table with its file name, the simulation config byte for byte): moving a fact between them would redo built
datasets, and a change to one owner's file redoes only the stages that depend on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path

from dexgys.config import check_keys, parse_toml
from dexgys.errors import DexgysError


class HandConfigError(DexgysError, ValueError):
    """A hand configuration file is missing or malformed."""


@dataclass(frozen=True)
class FingerConfig:
    """One finger: its chain of links (base to tip), words for language, and its tip point."""

    name: str
    words: str
    links: tuple[str, ...]
    tip_link: str | None = None
    tip_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tip_site: str | None = None


@dataclass(frozen=True)
class RobotJoint:
    """One joint of the real robot: its name, and the dexgys joint it is (robot angle = sign * ours + offset)."""

    name: str
    joint: str
    sign: float = 1.0
    offset: float = 0.0
    range: tuple[float, float] | None = None  # the robot's own limits (rad), when they differ from ours


@dataclass(frozen=True)
class RobotActuator:
    """One actuator of the real robot and the robot joints it drives (several: it drives their sum)."""

    name: str
    joints: tuple[str, ...]


@dataclass(frozen=True)
class RobotNaming:
    """The `[robot]` table: the real hand's joint and actuator names, and the frame our root body is."""

    description: str
    source: str
    root_frame: str
    joints: tuple[RobotJoint, ...]
    actuators: tuple[RobotActuator, ...]

    @property
    def joint_names(self) -> list[str]:
        """The robot's joint names, in the table's order."""
        return [j.name for j in self.joints]

    @property
    def actuator_names(self) -> list[str]:
        """The robot's actuator names, in the table's order."""
        return [a.name for a in self.actuators]


@dataclass(frozen=True)
class HandConfig:
    """Everything about a hand that its MJCF/URDF does not say."""

    name: str
    description: str
    builder: str
    root: str
    palm_normal: tuple[float, float, float]
    fingers_axis: tuple[float, float, float]
    fingers: tuple[FingerConfig, ...]
    palm_links: tuple[str, ...]
    joint_order: tuple[str, ...] = ()
    open_pose: dict[str, float] = field(default_factory=dict)
    urdf: str | None = None
    hand_length: float | None = None
    keypoint_sites: tuple[str, ...] = ()
    penetration: dict = field(default_factory=dict)
    contact_anchors: dict = field(default_factory=dict)
    couplings: tuple[tuple[tuple[str, str], tuple[float, float], tuple[float, float]], ...] = ()
    robot: RobotNaming | None = None
    source: Path | None = None

    def finger(self, name: str) -> FingerConfig:
        """The finger called `name` ("thumb", "index", ...)."""
        for f in self.fingers:
            if f.name == name:
                return f
        raise KeyError(f"hand {self.name!r} has no finger {name!r}; it has {[f.name for f in self.fingers]}")


_REQUIRED = ("name", "description", "builder", "root", "palm_normal", "fingers_axis", "fingers", "palm_links")


def _vec3(value: object, where: str) -> tuple[float, float, float]:
    if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, (int, float)) for v in value)):
        raise HandConfigError(f"{where}: expected three numbers, got {value!r}")
    return tuple(float(v) for v in value)  # type: ignore[return-value]


def _pair(value: object, where: str, kind: type | tuple[type, ...], what: str) -> tuple:
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, kind) for v in value)):
        raise HandConfigError(f"{where}: expected two {what}, got {value!r}")
    return tuple(value)


def _coupling(entry: object, where: str) -> tuple[tuple[str, str], tuple[float, float], tuple[float, float]]:
    """One [[couplings]] table: joints (two names), coef (two numbers), range (low, high)."""
    if not isinstance(entry, dict) or set(entry) != {"joints", "coef", "range"}:
        raise HandConfigError(f"{where}: needs exactly the fields joints, coef and range")
    joints = _pair(entry["joints"], f"{where}.joints", str, "joint names")
    coef = tuple(float(v) for v in _pair(entry["coef"], f"{where}.coef", (int, float), "numbers"))
    rng = tuple(float(v) for v in _pair(entry["range"], f"{where}.range", (int, float), "numbers"))
    if rng[0] > rng[1]:
        raise HandConfigError(f"{where}.range: low {rng[0]} is above high {rng[1]}")
    return joints, coef, rng  # type: ignore[return-value]


def _number(value: object, where: str) -> float:
    """A finite number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise HandConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _robot(table: object, where: str) -> RobotNaming:
    """The [robot] table: description, source, root_frame, joints (name, joint, sign, offset), actuators."""
    if not isinstance(table, dict):
        raise HandConfigError(f"{where}: expected a table")
    for k in ("description", "source", "root_frame", "joints", "actuators"):
        if k not in table:
            raise HandConfigError(f"{where}: missing field {k!r}")
    extra = set(table) - {"description", "source", "root_frame", "joints", "actuators"}
    if extra:
        raise HandConfigError(f"{where}: unknown field(s) {sorted(extra)}")
    for k in ("description", "source", "root_frame"):
        if not isinstance(table[k], str) or not table[k].strip():
            raise HandConfigError(f"{where}.{k}: expected a non-empty string, got {table[k]!r}")
    if not isinstance(table["joints"], list) or not table["joints"]:
        raise HandConfigError(f"{where}.joints: expected a non-empty list of tables")
    joints = []
    for i, j in enumerate(table["joints"]):
        jw = f"{where}.joints[{i}]"
        if (
            not isinstance(j, dict)
            or not {"name", "joint"} <= set(j)
            or set(j) - {"name", "joint", "sign", "offset", "range"}
        ):
            raise HandConfigError(f"{jw}: needs name and joint (and optionally sign, offset, range), got {j!r}")
        if not isinstance(j["name"], str) or not isinstance(j["joint"], str):
            raise HandConfigError(f"{jw}: name and joint must be strings")
        sign = _number(j.get("sign", 1.0), f"{jw}.sign")
        if sign not in (1.0, -1.0):
            raise HandConfigError(f"{jw}.sign: must be 1 or -1, got {sign!r}")
        rng = None
        if "range" in j:
            rng = tuple(_number(v, f"{jw}.range") for v in _pair(j["range"], f"{jw}.range", (int, float), "numbers"))
            if rng[0] > rng[1]:
                raise HandConfigError(f"{jw}.range: low {rng[0]} is above high {rng[1]}")
        joints.append(RobotJoint(j["name"], j["joint"], sign, _number(j.get("offset", 0.0), f"{jw}.offset"), rng))  # type: ignore[arg-type]
    for what in ("name", "joint"):
        seen = [getattr(j, what) for j in joints]
        dup = sorted({x for x in seen if seen.count(x) > 1})
        if dup:
            raise HandConfigError(f"{where}.joints: {what} {dup} named twice")
    robot_names = {j.name for j in joints}
    if not isinstance(table["actuators"], list) or not table["actuators"]:
        raise HandConfigError(f"{where}.actuators: expected a non-empty list of tables")
    actuators = []
    driven: dict[str, str] = {}
    for i, a in enumerate(table["actuators"]):
        aw = f"{where}.actuators[{i}]"
        if not isinstance(a, dict) or set(a) != {"name", "joints"} or not isinstance(a["name"], str):
            raise HandConfigError(f"{aw}: needs exactly name (a string) and joints (robot joint names), got {a!r}")
        js = a["joints"]
        if not isinstance(js, list) or not js or not all(isinstance(x, str) for x in js):
            raise HandConfigError(f"{aw}.joints: expected a non-empty list of robot joint names, got {js!r}")
        for x in js:
            if x not in robot_names:
                raise HandConfigError(f"{aw}.joints: {x!r} is not a robot joint of {where}.joints")
            if x in driven:
                raise HandConfigError(f"{aw}.joints: {x!r} is driven by {driven[x]!r} already")
            driven[x] = a["name"]
        actuators.append(RobotActuator(a["name"], tuple(js)))
    names = [a.name for a in actuators]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise HandConfigError(f"{where}.actuators: name {dup} given twice")
    undriven = [j.name for j in joints if j.name not in driven]
    if undriven:
        raise HandConfigError(f"{where}.actuators: no actuator drives robot joint(s) {undriven}")
    return RobotNaming(table["description"], table["source"], table["root_frame"], tuple(joints), tuple(actuators))


def parse_config(data: dict, source: Path | None = None) -> HandConfig:
    """Validate a parsed TOML document and build a HandConfig; errors name the file and field."""
    where = str(source) if source else "<hand config>"
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise HandConfigError(f"{where}: missing field(s) {missing}")
    check_keys(data, [f.name for f in fields(HandConfig) if f.name != "source"], "", where, HandConfigError)
    fingers = []
    for i, f in enumerate(data["fingers"]):
        fw = f"{where}: fingers[{i}]"
        if isinstance(f, dict):
            check_keys(f, [x.name for x in fields(FingerConfig)], f"fingers[{i}]", where, HandConfigError)
        for k in ("name", "words", "links"):
            if k not in f:
                raise HandConfigError(f"{fw}: missing field {k!r}")
        if "tip_site" not in f and "tip_link" not in f:
            raise HandConfigError(f"{fw}: needs tip_link (+ tip_offset) or tip_site")
        fingers.append(
            FingerConfig(
                name=f["name"],
                words=f["words"],
                links=tuple(f["links"]),
                tip_link=f.get("tip_link"),
                tip_offset=_vec3(f.get("tip_offset", [0.0, 0.0, 0.0]), f"{fw}.tip_offset"),
                tip_site=f.get("tip_site"),
            )
        )
    pen = dict(data.get("penetration", {}))
    if pen.get("mode", "explicit") not in ("explicit", "auto"):
        raise HandConfigError(f"{where}: penetration.mode must be 'explicit' or 'auto', got {pen.get('mode')!r}")
    anchors = dict(data.get("contact_anchors", {}))
    if anchors.get("mode", "sampled") not in ("explicit", "sampled"):
        raise HandConfigError(f"{where}: contact_anchors.mode must be 'explicit' or 'sampled'")
    couplings = tuple(_coupling(c, f"{where}: couplings[{i}]") for i, c in enumerate(data.get("couplings", [])))
    return HandConfig(
        name=data["name"],
        description=data["description"],
        builder=data["builder"],
        root=data["root"],
        palm_normal=_vec3(data["palm_normal"], f"{where}: palm_normal"),
        fingers_axis=_vec3(data["fingers_axis"], f"{where}: fingers_axis"),
        fingers=tuple(fingers),
        palm_links=tuple(data["palm_links"]),
        joint_order=tuple(data.get("joint_order", ())),
        open_pose={str(k): float(v) for k, v in data.get("open_pose", {}).items()},
        urdf=data.get("urdf"),
        hand_length=data.get("hand_length"),
        keypoint_sites=tuple(data.get("keypoint_sites", ())),
        penetration=pen,
        contact_anchors=anchors,
        couplings=couplings,
        robot=_robot(data["robot"], f"{where}: robot") if "robot" in data else None,
        source=source,
    )


def config_names() -> list[str]:
    """Names of the hands that ship a config."""
    folder = resources.files("dexgys.hands").joinpath("configs")
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def load_config(name_or_path: str | Path) -> HandConfig:
    """Load a shipped hand config by name, or any config file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.is_file():
        source = p
        text = p.read_bytes()
    else:
        res = resources.files("dexgys.hands").joinpath("configs", f"{name_or_path}.toml")
        if not res.is_file():
            raise HandConfigError(f"unknown hand {str(name_or_path)!r}; available: {config_names()}")
        source = Path(str(res))
        text = res.read_bytes()
    return parse_config(parse_toml(text.decode(), str(source), HandConfigError), source)
