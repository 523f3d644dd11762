"""The `dexgys` command line."""

from __future__ import annotations

import os
import sys

import click

from dexgys.cli.data import data
from dexgys.cli.errors import run_guarded
from dexgys.cli.evaluate import evaluate_grasps
from dexgys.cli.evaluate_model import evaluate_model
from dexgys.cli.generate import generate
from dexgys.cli.hands import hands
from dexgys.cli.objects import objects
from dexgys.cli.replay import replay
from dexgys.cli.report import report
from dexgys.cli.robot import export_trajectory
from dexgys.cli.synth import retarget, synth
from dexgys.cli.train import export, train
from dexgys.cli.view import view


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dexgys")
def cli() -> None:
    """Language-guided dexterous grasping (Grasp as You Say)."""


for command in (hands, objects, synth, retarget, evaluate_grasps, data):
    cli.add_command(command)
for command in (train, export, generate, evaluate_model, export_trajectory, view, replay, report):
    cli.add_command(command)


MUJOCO_LOG = "MUJOCO_LOG.TXT"


def _mujoco_log_size() -> int | None:
    """Size of MuJoCo's warning log in the working folder (None: there is none)."""
    try:
        return os.path.getsize(MUJOCO_LOG)
    except OSError:
        return None


def _tidy_mujoco_log(before: int | None) -> None:
    """MuJoCo appends its warnings to MUJOCO_LOG.TXT in the working folder, in every process: report what this
    run added on stderr, one line, and put the folder back as it was (the file gone, or cut back to its size)."""
    after = _mujoco_log_size()
    if after is None or (before is not None and after <= before):
        return
    try:
        with open(MUJOCO_LOG, "rb") as f:
            f.seek(before or 0)
            added = f.read().decode("utf-8", "replace")
        if before is None:
            os.unlink(MUJOCO_LOG)
        else:
            os.truncate(MUJOCO_LOG, before)
    except OSError:
        return
    lines = [ln.split(": ", 1)[-1].strip() for ln in added.splitlines() if ln.strip()]
    if lines:
        click.echo(f"note: MuJoCo warned {len(lines)} time(s) (first: {lines[0]})", err=True)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI; known errors become one line with the exit codes of dexgys.cli.errors."""
    before = _mujoco_log_size()
    try:
        return run_guarded(cli, argv if argv is not None else sys.argv[1:])
    finally:
        _tidy_mujoco_log(before)


if __name__ == "__main__":
    sys.exit(main())
