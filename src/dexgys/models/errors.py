"""Errors of training runs, checkpoints and model folders (torch-free, so that importing them stays cheap).

They live at the models layer because `dexgys.models.checkpoint`, which training and inference both use, raises
them; `dexgys.training.errors` re-exports them under the names training code has always used.
"""

from __future__ import annotations

from dexgys.errors import DexgysError


class TrainConfigError(DexgysError, ValueError):
    """A training config file is missing or malformed; the message names the file, the key and the value."""


class TrainError(DexgysError, RuntimeError):
    """A training run cannot start or go on (non-empty run folder, missing checkpoint, non-finite loss...)."""


class ExportError(TrainError):
    """A run cannot be exported into a model folder, or a model folder cannot be read."""
