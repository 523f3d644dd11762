"""The `--settle-set KEY=VALUE` option that evaluate-model and evaluate-grasps share."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dexgys.config import ConfigError, parse_assignments

# One declaration for both commands, so their help cannot drift apart.
settle_set_option: Callable[[Any], Any] = click.option(
    "--settle-set", "settle_set", multiple=True, metavar="KEY=VALUE",
    help="Change a setting of the settling (a SettleConfig field, e.g. contact_threshold=0.04); repeat it; "
         "implies --settle.")


def parse_settle_set(items: tuple[str, ...]) -> dict[str, str]:
    """{field: value} from --settle-set items; a malformed item is a usage error that names it."""
    try:
        return parse_assignments(items)
    except ConfigError as exc:
        raise click.BadParameter(str(exc), param_hint="--settle-set") from None
