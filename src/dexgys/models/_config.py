"""Strict construction of the model config dataclasses from plain dicts (checkpoints, TOML tables)."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

from dexgys.config import check_keys

T = TypeVar("T")


def strict_from_dict(cls: type[T], d: dict[str, Any]) -> T:
    """`cls(**d)`, refusing unknown keys: a typo must not silently fall back to a default.

    Only the keys go through dexgys.config's check: the values are taken as saved (a checkpoint's config must
    rebuild the network it was saved from, e.g. an int where the field says float), and the class checks them.
    """
    check_keys(d, [f.name for f in fields(cls)], cls.__name__, "model config")  # type: ignore[arg-type]
    return cls(**d)
