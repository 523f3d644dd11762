"""Per-category builders of part-labelled procedural objects.

Each builder takes the sampled parameters of one instance (a dict of floats in
metres or degrees, ranges in ``ranges.toml``) and returns an :class:`Assembly`.
"""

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


from . import containers, devices, tools  # noqa: E402,F401  (registration side effect)
