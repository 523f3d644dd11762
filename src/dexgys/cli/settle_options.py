"""The settling options (`--settle`, `--settle-set`, `--candidates`, `--relax`) that generate, evaluate-grasps and
evaluate-model share, and their checks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from dexgys.config import ConfigError, parse_assignments
from dexgys.inference.contact import DEFAULT_SELECTION, SELECTIONS

# One declaration for every command, so their help cannot drift apart.
settle_set_option: Callable[[Any], Any] = click.option(
    "--settle-set",
    "settle_set",
    multiple=True,
    metavar="KEY=VALUE",
    help="Change a setting of the settling (a SettleConfig field, e.g. contact_threshold=0.04); repeat it; "
    "implies --settle.",
)


def settle_options(
    settle: str, candidates: str | None = None, relax: str | None = None, settle_set: bool = False
) -> Callable[[Any], Any]:
    """--settle, then --settle-set (when `settle_set`), --candidates and --relax (when their help is given).

    The help texts are the command's own: each command says what settling, selection and relaxation do there.
    """

    def apply(f: Any) -> Any:
        # Applied last to first, so that --help lists them in the order above.
        if relax is not None:
            f = click.option("--relax", is_flag=True, help=relax)(f)
        if candidates is not None:
            f = click.option(
                "--selection",
                type=click.Choice(SELECTIONS),
                default=DEFAULT_SELECTION,
                show_default=True,
                help="How --candidates are ranked: by settling energy, or (intent) those that miss the approach "
                "the sentence states (e.g. 'from above') after the others.",
            )(f)
            f = click.option("--candidates", type=click.IntRange(min=1), default=None, help=candidates)(f)
        if settle_set:
            f = settle_set_option(f)
        return click.option("--settle", is_flag=True, help=settle)(f)

    return apply


def check_candidates(candidates: int | None, n: int) -> None:
    """--candidates are drawn to keep -n of them: a usage error when they are fewer."""
    if candidates is not None and candidates < n:
        raise click.UsageError(
            f"--candidates {candidates} must be at least -n ({n}): the -n kept are chosen among them"
        )


def check_selection(selection: str, candidates: int | None) -> None:
    """--selection ranks --candidates: a usage error when it is changed without them."""
    if selection != DEFAULT_SELECTION and candidates is None:
        raise click.UsageError(f"--selection {selection} ranks the grasps of --candidates: give --candidates too")


def parse_settle_set(items: tuple[str, ...]) -> dict[str, str]:
    """{field: value} from --settle-set items; a malformed item is a usage error that names it."""
    try:
        return parse_assignments(items)
    except ConfigError as exc:
        raise click.BadParameter(str(exc), param_hint="--settle-set") from None
