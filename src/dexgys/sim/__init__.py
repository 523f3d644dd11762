"""MuJoCo grasp tests (DexGraspBench's `fc`, DexGraspNet/DexGYS's `gravity6`) for every hand."""

from dexgys.sim.config import SimConfig, SimConfigError, load_sim_config
from dexgys.sim.protocol import DIRECTIONS, PROTOCOLS, GraspSimulator, SimResult
from dexgys.sim.runner import GraspTask, evaluate_tasks
from dexgys.sim.scene import SceneError, build_scene

__all__ = ["DIRECTIONS", "PROTOCOLS", "GraspSimulator", "GraspTask", "SceneError", "SimConfig", "SimConfigError",
           "SimResult", "build_scene", "evaluate_tasks", "load_sim_config"]
