"""The registry of per-category object builders (each category module registers into it)."""

from __future__ import annotations

from collections.abc import Callable

from ..parts import Assembly

Builder = Callable[[dict[str, float]], Assembly]
BUILDERS: dict[str, Builder] = {}


def register(name: str) -> Callable[[Builder], Builder]:
    """Decorator: register a builder under a DexGYSNet category name."""

    def deco(fn: Builder) -> Builder:
        BUILDERS[name] = fn
        return fn

    return deco
