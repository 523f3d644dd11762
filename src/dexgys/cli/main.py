"""The `dexgys` command line."""

from __future__ import annotations

import sys

import click

from dexgys.cli.data import data
from dexgys.cli.errors import run_guarded
from dexgys.cli.hands import hands


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dexgys")
def cli() -> None:
    """Language-guided dexterous grasping (Grasp as You Say)."""


cli.add_command(hands)
cli.add_command(data)

try:  # the objects commands live with the objects package
    from dexgys.cli.objects import objects

    cli.add_command(objects)
except ImportError:  # pragma: no cover - only while that package is absent
    pass

# The group is also importable as `main` for registering further command groups.
main_group = cli


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning known errors into one clear line and exit code 2."""
    return run_guarded(cli, argv if argv is not None else sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
