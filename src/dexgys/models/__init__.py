"""Networks of DexGYSGrasp: point and text encoders, pose denoiser (IDGC) and refiner (QGC)."""

from __future__ import annotations

from importlib import import_module
from typing import Any

# Loaded on first use: `import dexgys.models` stays cheap, and the text encoder's transformers import only
# happens for code that needs it.
_EXPORTS = {
    "IDGC": "idgc",
    "IDGCConfig": "idgc",
    "idgc_preset": "idgc",
    "Condition": "idgc",
    "QGC": "qgc",
    "QGCConfig": "qgc",
    "qgc_preset": "qgc",
    "PoseCodec": "pose",
    "GaussianDiffusion": "diffusion",
    "PointNet2Encoder": "pointnet2",
    "SAConfig": "pointnet2",
    "encoder_preset": "pointnet2",
    "TextEncoder": "text",
    "TextEncoderError": "text",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(f"dexgys.models.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'dexgys.models' has no attribute {name!r}")
