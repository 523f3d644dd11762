"""Strict construction of the model config dataclasses from plain dicts (checkpoints, TOML tables)."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

T = TypeVar("T")


def strict_from_dict(cls: type[T], d: dict[str, Any]) -> T:
    """`cls(**d)`, refusing unknown keys: a typo must not silently fall back to a default."""
    extra = sorted(set(d) - {f.name for f in fields(cls)})  # type: ignore[arg-type]
    if extra:
        raise ValueError(f"unknown {cls.__name__} keys: {extra}")
    return cls(**d)
