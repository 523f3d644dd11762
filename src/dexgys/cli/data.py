"""`dexgys data ...`: DexGYSNet-format datasets."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.group()
def data() -> None:
    """DexGYSNet-format datasets: statistics (and, later, building)."""


@data.command("stats")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="PNG figure to write (default: ROOT/stats.png)")
@click.option("--json", "as_json", is_flag=True, help="print the statistics as JSON")
def stats(root: Path, out: Path | None, as_json: bool) -> None:
    """Counts by category, intent and hand, guidance length and vocabulary, quality summary."""
    from dexgys.data.stats import dataset_stats, format_stats, plot_stats

    s = dataset_stats(root)
    click.echo(json.dumps(s, indent=2) if as_json else format_stats(s))
    fig = plot_stats(s, out or root / "stats.png")
    click.echo(f"wrote {fig}")
