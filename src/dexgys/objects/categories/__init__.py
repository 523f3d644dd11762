"""Per-category builders of part-labelled procedural objects.

Each builder takes the sampled parameters of one instance (a dict of floats in
metres or degrees, ranges in ``ranges.toml``) and returns an :class:`Assembly`.
"""

from __future__ import annotations

# The category modules register their builders on import.
from . import containers, devices, tools  # noqa: F401
from .registry import BUILDERS, Builder, register

__all__ = ["BUILDERS", "Builder", "register"]
