"""MuJoCo grasp tests for every hand: the references' (dgb-fc, dgn-gravity6) and dexgys's own (dexgys-*)."""

from dexgys.sim.config import SimConfig, SimConfigError, load_sim_config
from dexgys.sim.protocol import DIRECTIONS, GraspSimulator
from dexgys.sim.protocols import (
    DEFAULT_PROTOCOL,
    DESCRIPTIONS,
    PROTOCOLS,
    ProtocolError,
    check_protocol,
    legacy_protocol,
    make_simulator,
)
from dexgys.sim.result import SimResult
from dexgys.sim.runner import GraspTask, evaluate_tasks
from dexgys.sim.scene import SceneError, build_scene

__all__ = [
    "DEFAULT_PROTOCOL",
    "DESCRIPTIONS",
    "DIRECTIONS",
    "PROTOCOLS",
    "GraspSimulator",
    "GraspTask",
    "ProtocolError",
    "SceneError",
    "SimConfig",
    "SimConfigError",
    "SimResult",
    "build_scene",
    "check_protocol",
    "evaluate_tasks",
    "legacy_protocol",
    "load_sim_config",
    "make_simulator",
]
