"""`dexgys report paper`: the paper's Tables 1, 2 and 5 from trained models, with the published numbers beside."""

from __future__ import annotations

from pathlib import Path

import click

from dexgys.cli.options import (
    grasps_per_query_option,
    max_queries_option,
    no_sim_option,
    protocol_option,
    sim_workers_option,
)
from dexgys.inference.evaluate import EvalConfig
from dexgys.report.paper import paper_report


@click.group("report")
def report() -> None:
    """Reports made from trained models."""


@report.command("paper")
@click.option(
    "--data",
    "data_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    required=True,
    help="DexGYSNet-format dataset folder (its test split is scored).",
)
@click.option(
    "--runs",
    "runs_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    required=True,
    help="One model folder (or `train all` run folder) per method, named as dexgys.report.paper.MODELS.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Report folder: scores/, tables.md, cd_vs_success.png (finished score files are reused).",
)
@grasps_per_query_option
@max_queries_option
@protocol_option("Simulated success test (the first is the tables' success).", multiple=True)
@no_sim_option
@sim_workers_option
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
def paper(
    data_dir: Path,
    runs_dir: Path,
    out: Path,
    n: int,
    max_queries: int | None,
    protocols: tuple[str, ...],
    no_sim: bool,
    workers: int,
    seed: int,
) -> None:
    """Evaluate every model the paper's tables need (resumably) and write them in the paper's layout."""
    cfg = EvalConfig(
        n=n, max_queries=max_queries, protocols=tuple(protocols), simulate=not no_sim, workers=workers, seed=seed
    )
    res = paper_report(data_dir, runs_dir, out, cfg, log=lambda s: click.echo(s, err=True))
    click.echo(f"wrote {res['tables']}" + (f" and {res['figure']}" if res["figure"] else ""))
    if res["missing"]:
        click.echo(f"not run (no model under {runs_dir}): {', '.join(res['missing'])}", err=True)
