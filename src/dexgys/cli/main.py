"""The `dexgys` command line."""

from __future__ import annotations

import sys

import click

from dexgys.cli.data import data
from dexgys.cli.errors import run_guarded
from dexgys.cli.evaluate import evaluate_grasps
from dexgys.cli.evaluate_model import evaluate_model
from dexgys.cli.generate import generate
from dexgys.cli.hands import hands
from dexgys.cli.objects import objects
from dexgys.cli.synth import retarget, synth
from dexgys.cli.train import export, train


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dexgys")
def cli() -> None:
    """Language-guided dexterous grasping (Grasp as You Say)."""


for command in (hands, objects, synth, retarget, evaluate_grasps, data):
    cli.add_command(command)
for command in (train, export, generate, evaluate_model):
    cli.add_command(command)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning known errors into one clear line and exit code 2."""
    return run_guarded(cli, argv if argv is not None else sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
