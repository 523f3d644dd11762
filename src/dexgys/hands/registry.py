"""Loading hands by name."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

import mujoco
import torch

from dexgys.hands.builders.common import finalize
from dexgys.hands.builders.human import build_human
from dexgys.hands.builders.shadow import build_shadow
from dexgys.hands.builders.urdf import build_urdf
from dexgys.hands.config import HandConfig, HandConfigError, config_names, load_config
from dexgys.hands.model import HandModel


def _builders() -> dict[str, Callable[[HandConfig], mujoco.MjSpec]]:
    return {"shadow": build_shadow, "urdf": build_urdf, "human": build_human}


def available_hands() -> list[str]:
    """Names of the hands that ship with dexgys."""
    return config_names()


def build_spec(cfg: HandConfig) -> mujoco.MjSpec:
    """The finalised MjSpec of a hand config (fresh each call: specs are mutable)."""
    builders = _builders()
    if cfg.builder not in builders:
        raise HandConfigError(f"{cfg.source}: unknown builder {cfg.builder!r}; known: {sorted(builders)}")
    return finalize(builders[cfg.builder](cfg), cfg)


@lru_cache(maxsize=32)
def _cached(name: str, device: str, dtype: torch.dtype) -> HandModel:
    cfg = load_config(name)
    return HandModel(cfg, build_spec(cfg), device=device, dtype=dtype)


def load_hand(name: str | Path, device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32) -> HandModel:
    """Load a hand by name ("shadow", "allegro", "leap", "human") or from a config file path."""
    return _cached(str(name), str(torch.device(device)), dtype)
