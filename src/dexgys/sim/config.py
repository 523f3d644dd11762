"""The simulation's parameters, read from one TOML file (default: `sim/configs/default.toml`).

Sections: the hands as built (`[actuation.<hand>]`), the faithful ports `[dgb_fc]` (DexGraspBench) and
`[dgn_gravity6]` (DexGraspNet's validator), and dexgys's own tests (`[physics]`, `[object]`, `[base]`,
`[grasp]`, `[dexgys_fc]`, `[dexgys_gravity6]`, `[settle]`). `[actuation.<hand>]` is the simulator's share of a
hand's facts; the hand itself is `dexgys/hands/configs/<hand>.toml` (why three files: `dexgys.hands.config`).
Tables are read by `dexgys.config`'s strict loader into the frozen dataclasses below.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from dexgys.config import from_dict, read_toml
from dexgys.errors import DexgysError


class SimConfigError(DexgysError, ValueError):
    """A simulation config file is missing or malformed."""


@dataclass(frozen=True)
class Physics:
    """MuJoCo options and contact parameters of dexgys's own tests."""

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
    """How the object is simulated in dexgys's own tests."""

    mass: float
    decomposition: str


@dataclass(frozen=True)
class Base:
    """The hand's floating base and its mocap weld (dexgys's own tests)."""

    weld_solref: tuple[float, float]
    weld_solimp: tuple[float, float, float]
    gravity_compensation: bool


@dataclass(frozen=True)
class GraspPhases:
    """dexgys's pregrasp/squeeze rule and the approach and squeeze phases."""

    backoff: float
    contact_margin: float
    damping: float
    approach_time: float
    squeeze_time: float
    max_penetration: float


@dataclass(frozen=True)
class DexgysFc:
    """dexgys-fc: DexGraspBench's six pushes after dexgys's own pregrasp/squeeze rule."""

    push_acceleration: float
    push_time: float
    max_translation: float
    max_rotation: float
    check_every: int


@dataclass(frozen=True)
class DexgysGravity6:
    """dexgys-gravity6: the paper's words (six gravity directions while the fingers contract), dexgys's rule."""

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
class Actuation:
    """How one hand is driven in every protocol: position actuators and joint dynamics, the hand as built.

    `coupled`: each coupling of the hand config (the Shadow's distal pairs) is simulated as the hand's MJCF
    does (a fixed tendon held within its range) and driven by ONE actuator on the pair's sum (as the real hand
    and DexGraspBench do); false drives every joint on its own with no coupling (DexGYSNet's poses ignore it).
    `forcerange` (N m) limits every actuator; None leaves them unlimited.
    """

    kp: float
    kv: float = 0.0
    forcerange: float | None = None
    armature: float | None = None
    damping: float | None = None
    frictionloss: float | None = None
    coupled: bool = True


@dataclass(frozen=True)
class DgbFc:
    """dgb-fc: DexGraspBench's evaluation, rule by rule (main @1e7a5a6; single-pose rule of `baseline` @9c961a4)."""

    timestep: float
    noslip_iterations: int
    impratio: float
    condim: int
    friction: tuple[float, float]
    hand_solref: tuple[float, float]
    hand_solimp: tuple[float, float, float]
    weld_solimp: tuple[float, float, float, float, float]
    object_mass: float
    decomposition: str
    pregrasp_scale: float
    squeeze_scale: float
    interp_steps: int
    interp_substeps: int
    push_acceleration: float
    push_checks: int
    push_check_steps: int
    max_translation: float
    max_rotation: float
    max_penetration: float
    contact_margin: float


@dataclass(frozen=True)
class DgnGravity6:
    """dgn-gravity6: DexGraspNet's Isaac validator (@bdb423c) ported to MuJoCo, rule by rule."""

    thres_cont: float
    dis_move: float
    grad_move: float
    surface_points: int
    gravity: float
    frame_dt: float
    substeps: int
    steps_per_substep: int
    sim_steps: int
    stiffness: float
    drive_damping: float
    friction: float
    condim: int
    density: float
    decomposition: str
    contact_offset: float
    penetration_check: str
    penetration_threshold: float
    penetration_points: int
    aggregate: str


@dataclass(frozen=True)
class SimConfig:
    """All parameters of the grasp tests."""

    physics: Physics
    object: ObjectSim
    base: Base
    grasp: GraspPhases
    dexgys_fc: DexgysFc
    dexgys_gravity6: DexgysGravity6
    settle: Settle
    dgb_fc: DgbFc
    dgn_gravity6: DgnGravity6
    actuation: dict[str, Actuation] = field(default_factory=dict)
    source: str = ""

    def actuation_for(self, hand: str) -> Actuation:
        """How `hand` is driven (the `default` entry for a hand the file does not list)."""
        if hand in self.actuation:
            return self.actuation[hand]
        if "default" in self.actuation:
            return self.actuation["default"]
        raise SimConfigError(f"{self.source}: no [actuation.{hand}] and no [actuation.default]")

    def steps(self, seconds: float) -> int:
        """Number of timesteps of dexgys's tests covering `seconds` (at least 1)."""
        return max(1, int(round(seconds / self.physics.timestep)))


# Sections and keys of earlier configs whose meaning changed: reading them under a new name would silently
# change the test.
_REPLACED_SECTIONS = {
    "fc": "[fc] is now [dexgys_fc]: dexgys's own pregrasp/squeeze rule with DexGraspBench's pushes is the "
    "protocol 'dexgys-fc'; DexGraspBench's own evaluation is 'dgb-fc' ([dgb_fc])",
    "gravity6": "[gravity6] is now [dexgys_gravity6] (protocol 'dexgys-gravity6'); DexGraspNet's validator "
    "is 'dgn-gravity6' ([dgn_gravity6])",
    "hands": "[hands.<hand>] is now [actuation.<hand>] (kp, kv, forcerange, armature, damping, frictionloss, "
    "coupled): every protocol drives the hand as built",
}
_REPLACED_KEYS: dict[tuple[str, str], str] = {
    # Before 2026-12-19 the push was force_factor x the weight, 10 x 9.81 x mass: ten times DexGraspBench's.
    ("dexgys_fc", "force_factor"): "force_factor (a multiple of the weight) was replaced by push_acceleration "
    "(m/s^2; force = push_acceleration x mass): DexGraspBench's push is "
    "push_acceleration = 10.0, i.e. 10 x mass newtons",
}


def _section(cls: type, raw: Any, name: str, source: str) -> Any:
    """One table through dexgys.config's strict loader, after refusing the keys whose meaning changed."""
    for key in raw if isinstance(raw, dict) else ():
        if (name, key) in _REPLACED_KEYS:
            raise SimConfigError(f"{source}: [{name}] {_REPLACED_KEYS[name, key]}")
    return from_dict(cls, raw, source=source, name=name, error=SimConfigError)


def _positive(src: str, where: str, **values: float) -> None:
    for k, v in values.items():
        if not isinstance(v, (int, float)) or not v > 0:
            raise SimConfigError(f"{src}: {where}.{k} must be > 0, got {v!r}")


def _check(cfg: SimConfig) -> None:
    src = cfg.source
    p = cfg.physics
    _positive(src, "physics", timestep=p.timestep)
    if p.integrator not in ("euler", "implicit", "implicitfast", "rk4"):
        raise SimConfigError(f"{src}: physics.integrator {p.integrator!r} is not euler/implicit/implicitfast/rk4")
    if p.cone not in ("pyramidal", "elliptic"):
        raise SimConfigError(f"{src}: physics.cone {p.cone!r} is not pyramidal/elliptic")
    for where, deco in (
        ("object", cfg.object.decomposition),
        ("dgb_fc", cfg.dgb_fc.decomposition),
        ("dgn_gravity6", cfg.dgn_gravity6.decomposition),
    ):
        if deco not in ("coacd", "hull"):
            raise SimConfigError(f"{src}: {where}.decomposition {deco!r} is not coacd/hull")
    _positive(src, "object", mass=cfg.object.mass)
    if cfg.dexgys_fc.push_acceleration < 0:
        raise SimConfigError(f"{src}: dexgys_fc.push_acceleration must be >= 0, got {cfg.dexgys_fc.push_acceleration}")
    for where, agg in (
        ("dexgys_gravity6", cfg.dexgys_gravity6.aggregate),
        ("dgn_gravity6", cfg.dgn_gravity6.aggregate),
    ):
        if agg not in ("any", "all"):
            raise SimConfigError(f"{src}: {where}.aggregate {agg!r} is not any/all")
    d = cfg.dgb_fc
    _positive(
        src,
        "dgb_fc",
        timestep=d.timestep,
        object_mass=d.object_mass,
        interp_steps=d.interp_steps,
        interp_substeps=d.interp_substeps,
        push_checks=d.push_checks,
        push_check_steps=d.push_check_steps,
    )
    g = cfg.dgn_gravity6
    _positive(
        src,
        "dgn_gravity6",
        frame_dt=g.frame_dt,
        substeps=g.substeps,
        steps_per_substep=g.steps_per_substep,
        sim_steps=g.sim_steps,
        stiffness=g.stiffness,
        density=g.density,
        surface_points=g.surface_points,
    )
    if g.penetration_check not in ("energy", "none"):
        raise SimConfigError(f"{src}: dgn_gravity6.penetration_check {g.penetration_check!r} is not energy/none")
    for name, a in cfg.actuation.items():
        if a.kp <= 0 or a.kv < 0:
            raise SimConfigError(f"{src}: actuation.{name}: kp must be > 0 and kv >= 0, got kp={a.kp} kv={a.kv}")
        if a.forcerange is not None and a.forcerange <= 0:
            raise SimConfigError(f"{src}: actuation.{name}.forcerange must be > 0, got {a.forcerange}")


def default_config_path() -> Path:
    """The packaged default config file."""
    return Path(str(resources.files("dexgys.sim") / "configs" / "default.toml"))


_SECTIONS: dict[str, type] = {
    "physics": Physics,
    "object": ObjectSim,
    "base": Base,
    "grasp": GraspPhases,
    "dexgys_fc": DexgysFc,
    "dexgys_gravity6": DexgysGravity6,
    "settle": Settle,
    "dgb_fc": DgbFc,
    "dgn_gravity6": DgnGravity6,
}


def load_sim_config(path: str | Path | None = None) -> SimConfig:
    """Read a simulation config (the packaged default when `path` is None)."""
    p = Path(path) if path is not None else default_config_path()
    raw = read_toml(p, SimConfigError, "simulation config")  # tuple lengths and types are checked there
    src = str(p)
    for old, msg in _REPLACED_SECTIONS.items():
        if old in raw:
            raise SimConfigError(f"{src}: {msg}")
    known = set(_SECTIONS) | {"actuation"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise SimConfigError(f"{src}: unknown sections {unknown}; known: {sorted(known)}")
    for name in _SECTIONS:
        if name not in raw:
            raise SimConfigError(f"{src}: missing section [{name}]")
    actuation = raw.get("actuation", {})
    if not isinstance(actuation, dict):
        raise SimConfigError(f"{src}: [actuation] must hold tables [actuation.<hand>]")
    cfg = SimConfig(
        **{name: _section(cls, raw[name], name, src) for name, cls in _SECTIONS.items()},
        actuation={k: _section(Actuation, v, f"actuation.{k}", src) for k, v in actuation.items()},
        source=src,
    )
    _check(cfg)
    return cfg
