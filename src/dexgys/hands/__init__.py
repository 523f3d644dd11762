"""Hand models: Shadow (DexGYSNet), Allegro, LEAP and a MANO-layout human hand."""

from dexgys.hands.config import HandConfig, HandConfigError, load_config
from dexgys.hands.model import HandModel
from dexgys.hands.points import PointLayout
from dexgys.hands.registry import available_hands, build_spec, load_hand

__all__ = [
    "HandConfig",
    "HandConfigError",
    "HandModel",
    "PointLayout",
    "available_hands",
    "build_spec",
    "load_config",
    "load_hand",
]
