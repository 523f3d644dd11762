"""The `--ray [ADDRESS]` option that `data build` and `evaluate-model` share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dexgys.cli.checks import InputError
from dexgys.cluster import RayPool, ray_available

# One declaration for both commands, so their help cannot drift apart.
ray_option: Callable[[Any], Any] = click.option(
    "--ray",
    "ray_address",
    is_flag=False,
    flag_value="",
    default=None,
    metavar="[ADDRESS]",
    help="Run the per-object / per-query work as Ray tasks: on the cluster at ADDRESS (e.g. ray://head:10001 or "
    "auto), or alone a local Ray instance; needs the `cluster` extra. Same files as a local run.",
)


def check_ray(address: str | None) -> None:
    """Before any work: --ray needs the optional ray package (InputError naming the extra)."""
    if address is not None and not ray_available():
        raise InputError("--ray needs the optional `cluster` extra (Ray): pip install 'dexgys[cluster]'")


def ray_pool(address: str, threads: int = 1) -> RayPool:
    """A RayPool for --ray's value ('' starts or joins a local instance)."""
    return RayPool(address or None, threads=threads)
