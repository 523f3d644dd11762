"""Training DexGYSGrasp (IDGC, then QGC on IDGC's coarse grasps): configs, splits, a resumable trainer, export."""

from dexgys.training.config import (
    DataConfig,
    OptimConfig,
    PairsConfig,
    RunConfig,
    StageConfig,
    TrainConfig,
    load_train_config,
    preset_names,
)
from dexgys.training.errors import ExportError, TrainConfigError, TrainError

__all__ = [
    "DataConfig",
    "ExportError",
    "OptimConfig",
    "PairsConfig",
    "RunConfig",
    "StageConfig",
    "TrainConfig",
    "TrainConfigError",
    "TrainError",
    "load_train_config",
    "preset_names",
]
