"""The `--settle-set KEY=VALUE` option that evaluate-model and evaluate-grasps share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

# One declaration for both commands, so their help cannot drift apart.
settle_set_option: Callable[[Any], Any] = click.option(
    "--settle-set", "settle_set", multiple=True, metavar="KEY=VALUE",
    help="Change a setting of the settling (a SettleConfig field, e.g. contact_threshold=0.04); repeat it; "
         "implies --settle.")


def parse_settle_set(items: tuple[str, ...]) -> dict[str, str]:
    """{field: value} from --settle-set items; a malformed item is a usage error that names it."""
    overrides: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="--settle-set")
        overrides[key.strip()] = value.strip()
    return overrides
