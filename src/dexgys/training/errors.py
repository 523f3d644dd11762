"""Errors of the training package (torch-free); defined beside the checkpoint code, which inference reads too."""

from __future__ import annotations

from dexgys.models.errors import ExportError, TrainConfigError, TrainError

__all__ = ["ExportError", "TrainConfigError", "TrainError"]
