"""The simulation's parameters, read from a TOML file (default: `sim/configs/default.toml`)."""

from __future__ import annotations

import tomllib
from dataclasses import MISSING, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any


class SimConfigError(ValueError):
    """A simulation config file is missing or malformed."""


@dataclass(frozen=True)
class Physics:
    """MuJoCo options and contact parameters."""

    timestep: float
    integrator: str
    cone: str
    noslip_iterations: int
    impratio: float
    iterations: int
    ls_iterations: int
    condim: int
    friction: tuple[float, float, float]
    solref: tuple[float, float]
    solimp: tuple[float, float, float]
    margin: float


@dataclass(frozen=True)
class ObjectSim:
    """How the object is simulated."""

    mass: float
    decomposition: str


@dataclass(frozen=True)
class Base:
    """The hand's floating base and its mocap weld."""

    weld_solref: tuple[float, float]
    weld_solimp: tuple[float, float, float]
    gravity_compensation: bool


@dataclass(frozen=True)
class GraspPhases:
    """Pregrasp/squeeze rule and the approach and squeeze phases."""

    backoff: float
    contact_margin: float
    damping: float
    approach_time: float
    squeeze_time: float
    max_penetration: float


@dataclass(frozen=True)
class FcTest:
    """DexGraspBench's force-closure test: six pushes of push_acceleration x mass (N), one at a time."""

    push_acceleration: float
    push_time: float
    max_translation: float
    max_rotation: float
    check_every: int


@dataclass(frozen=True)
class Gravity6Test:
    """DexGraspNet / DexGYS test: six gravity directions while the fingers contract."""

    gravity: float
    hold_time: float
    max_translation: float
    max_rotation: float
    check_every: int
    aggregate: str


@dataclass(frozen=True)
class Settle:
    """Early acceptance of a direction once the object is at rest (see `GraspSimulator._hold`)."""

    enabled: bool
    speed: float
    angular_speed: float
    time: float


@dataclass(frozen=True)
class HandGains:
    """Joint servo gains and joint dynamics of one hand."""

    kp: float
    kv: float
    armature: float | None = None
    damping: float | None = None


@dataclass(frozen=True)
class SimConfig:
    """All parameters of the grasp test."""

    physics: Physics
    object: ObjectSim
    base: Base
    grasp: GraspPhases
    fc: FcTest
    gravity6: Gravity6Test
    settle: Settle
    hands: dict[str, HandGains] = field(default_factory=dict)
    source: str = ""

    def gains(self, hand: str) -> HandGains:
        """The gains of `hand` (the `default` entry for a hand the file does not list)."""
        if hand in self.hands:
            return self.hands[hand]
        if "default" in self.hands:
            return self.hands["default"]
        raise SimConfigError(f"{self.source}: no [hands.{hand}] and no [hands.default] gains")

    def steps(self, seconds: float) -> int:
        """Number of timesteps covering `seconds` (at least 1)."""
        return max(1, int(round(seconds / self.physics.timestep)))


# Keys of earlier configs whose meaning changed: reading them under a new name would silently change the test.
_REPLACED_KEYS: dict[tuple[str, str], str] = {
    # Before 2026-12-19 the push was force_factor x the weight, 10 x 9.81 x mass: ten times DexGraspBench's.
    ("fc", "force_factor"): "force_factor (a multiple of the weight) was replaced by push_acceleration (m/s^2; "
                            "force = push_acceleration x mass): DexGraspBench's push is push_acceleration = "
                            "10.0, i.e. 10 x mass newtons",
}


def _section(cls: type, raw: dict[str, Any], name: str, source: str) -> Any:
    if not isinstance(raw, dict):
        raise SimConfigError(f"{source}: [{name}] must be a table")
    for key in raw:
        if (name, key) in _REPLACED_KEYS:
            raise SimConfigError(f"{source}: [{name}] {_REPLACED_KEYS[name, key]}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise SimConfigError(f"{source}: unknown keys {unknown} in [{name}]; known: {sorted(names)}")
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in raw:
            if f.default is not MISSING:
                continue
            raise SimConfigError(f"{source}: [{name}] lacks `{f.name}`")
        v = raw[f.name]
        kwargs[f.name] = tuple(float(x) for x in v) if isinstance(v, list) else v
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise SimConfigError(f"{source}: [{name}]: {exc}") from exc


def _check(cfg: SimConfig) -> None:
    src = cfg.source
    p = cfg.physics
    if p.timestep <= 0:
        raise SimConfigError(f"{src}: physics.timestep must be > 0, got {p.timestep}")
    if p.integrator not in ("euler", "implicit", "implicitfast", "rk4"):
        raise SimConfigError(f"{src}: physics.integrator {p.integrator!r} is not euler/implicit/implicitfast/rk4")
    if p.cone not in ("pyramidal", "elliptic"):
        raise SimConfigError(f"{src}: physics.cone {p.cone!r} is not pyramidal/elliptic")
    if len(p.friction) != 3 or len(p.solref) != 2 or len(p.solimp) != 3:
        raise SimConfigError(f"{src}: physics.friction needs 3 numbers, solref 2, solimp 3")
    if cfg.object.decomposition not in ("coacd", "hull"):
        raise SimConfigError(f"{src}: object.decomposition {cfg.object.decomposition!r} is not coacd/hull")
    if cfg.object.mass <= 0:
        raise SimConfigError(f"{src}: object.mass must be > 0, got {cfg.object.mass}")
    if cfg.fc.push_acceleration < 0:
        raise SimConfigError(f"{src}: fc.push_acceleration must be >= 0, got {cfg.fc.push_acceleration}")
    if cfg.gravity6.aggregate not in ("any", "all"):
        raise SimConfigError(f"{src}: gravity6.aggregate {cfg.gravity6.aggregate!r} is not any/all")
    for name, g in cfg.hands.items():
        if g.kp <= 0 or g.kv < 0:
            raise SimConfigError(f"{src}: hands.{name}: kp must be > 0 and kv >= 0, got kp={g.kp} kv={g.kv}")


def default_config_path() -> Path:
    """The packaged default config file."""
    return Path(str(resources.files("dexgys.sim") / "configs" / "default.toml"))


def load_sim_config(path: str | Path | None = None) -> SimConfig:
    """Read a simulation config (the packaged default when `path` is None)."""
    p = Path(path) if path is not None else default_config_path()
    try:
        raw = tomllib.loads(p.read_text())
    except FileNotFoundError as exc:
        raise SimConfigError(f"simulation config {p} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SimConfigError(f"{p}: not valid TOML ({exc})") from exc
    src = str(p)
    known = {"physics", "object", "base", "grasp", "fc", "gravity6", "settle", "hands"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise SimConfigError(f"{src}: unknown sections {unknown}; known: {sorted(known)}")
    for name in known - {"hands"}:
        if name not in raw:
            raise SimConfigError(f"{src}: missing section [{name}]")
    hands = {k: _section(HandGains, v, f"hands.{k}", src) for k, v in raw.get("hands", {}).items()}
    cfg = SimConfig(
        physics=_section(Physics, raw["physics"], "physics", src),
        object=_section(ObjectSim, raw["object"], "object", src),
        base=_section(Base, raw["base"], "base", src),
        grasp=_section(GraspPhases, raw["grasp"], "grasp", src),
        fc=_section(FcTest, raw["fc"], "fc", src),
        gravity6=_section(Gravity6Test, raw["gravity6"], "gravity6", src),
        settle=_section(Settle, raw["settle"], "settle", src),
        hands=hands,
        source=src,
    )
    _check(cfg)
    return cfg
