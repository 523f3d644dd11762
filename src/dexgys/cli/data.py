"""`dexgys data ...`: DexGYSNet-format datasets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
from tqdm import tqdm

from dexgys.build.builder import PRESETS, QUALITY, BuildConfig, BuildError, DatasetBuilder, write_objects
from dexgys.build.filter import filter_dataset
from dexgys.build.stats import dataset_stats, format_stats, plot_stats
from dexgys.build.verify import verify_dataset
from dexgys.cli.checks import (
    InputError,
    check_dataset,
    check_json_list,
    check_output_dir,
    check_output_file,
    check_shape_folder,
)
from dexgys.cli.cluster_options import check_ray, ray_option, ray_pool
from dexgys.cli.options import protocol_option, robot_hand_option, seed_option, sim_workers_option
from dexgys.data.records import RecordError
from dexgys.hands import load_hand
from dexgys.objects import categories as known_categories


def _categories(text: str | None) -> list[str] | None:
    """--categories as a list, every name a known category (InputError naming the unknown ones)."""
    if text is None:
        return None
    names = [c.strip() for c in text.split(",") if c.strip()]
    known = known_categories()
    bad = [c for c in names if c not in known]
    if bad or not names:
        raise InputError(f"--categories: unknown categories {bad or [text]}; known: {', '.join(known)}")
    return names


@click.group()
def data() -> None:
    """DexGYSNet-format datasets: build them, summarise them, verify them."""


@data.command("stats")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="PNG figure to write (default: ROOT/stats.png)",
)
@click.option("--json", "as_json", is_flag=True, help="print the statistics as JSON")
def stats(root: Path, out: Path | None, as_json: bool) -> None:
    """Counts by category, intent and hand, guidance length and vocabulary, quality summary."""
    files = check_dataset(root)
    out = out or root / "stats.png"
    check_output_file(out, "--out", [(f"{split} records", p) for split, p in files.items()], suffixes=(".png",))
    s = dataset_stats(root)
    click.echo(json.dumps(s, indent=2) if as_json else format_stats(s))
    fig = plot_stats(s, out)
    click.echo(f"wrote {fig}")


@data.command("verify")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--objects",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    default=None,
    help="Object folder [default: ROOT/objects].",
)
@click.option("--limit", type=click.IntRange(min=1), default=None, help="Check only the first records.")
@click.option("--no-sim", is_flag=True, help="Skip re-simulating (contact information only).")
@sim_workers_option
def verify(root: Path, objects: Path | None, limit: int | None, no_sim: bool, workers: int) -> None:
    """Recompute each kept record's verdict and contact information from the files, and compare."""
    check_dataset(root, need=("train", "test"), splits=("train", "test"))
    if not (root / "build_summary.json").is_file():
        raise InputError(f"{root}: no build_summary.json; verify checks datasets made by `dexgys data build`")
    check_shape_folder(
        objects if objects is not None else root / "objects",
        "--objects" if objects is not None else f"ROOT {root} (its objects/)",
    )
    bar = tqdm(desc="records", unit="rec", leave=False)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        rep = verify_dataset(root, objects, limit=limit, simulate=not no_sim, progress=progress, workers=workers)
    finally:
        bar.close()  # an error then prints on a line of its own, not after the bar
    r = rep.rates()
    click.echo(f"records {rep.records}: stored metrics pass {rep.stored_pass} ({r['stored_pass']:.1%})")
    if not no_sim:
        click.echo(f"  re-simulated verdict equals the stored one: {rep.verdict_same} ({r['verdict_same']:.1%})")
    click.echo(f"  recomputed contact information agrees: {rep.contacts_same} ({r['contacts_same']:.1%})")
    for split, i, what in rep.mismatches[:20]:
        click.echo(f"  {split}[{i}]: {what}")
    if len(rep.mismatches) > 20:
        click.echo(f"  ... {len(rep.mismatches) - 20} more")


def _parse_shard(value: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in value.split("/"))
    except ValueError:
        raise click.BadParameter(f"expected i/n (e.g. 0/4), got {value!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise click.BadParameter(f"shard {value!r}: need 0 <= i < n")
    return i, n


# The sizes of a build (dexgys.build.builder.PRESETS).
preset_option = click.option("--preset", type=click.Choice(list(PRESETS)), default="small", show_default=True)


@data.command("objects")
@preset_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
@seed_option
@click.option("--categories", default=None, help="comma-separated categories (default: the preset's)")
def objects(preset: str, out: Path, seed: int, categories: str | None) -> None:
    """Write the objects of a build (the same preset, seed and categories) as an OakInk-style shape folder."""
    cats = _categories(categories)
    check_output_dir(out, "--out")
    cfg = BuildConfig(out=out, preset=preset, seed=seed, categories=cats)
    try:
        objs = write_objects(cfg, out)
    except BuildError as e:
        raise click.UsageError(str(e)) from None
    click.echo(f"{len(objs)} objects in {out}")


@data.command("build")
@robot_hand_option
@preset_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
@seed_option
@click.option("--shard", default="0/1", show_default=True, help="do the i-th of n shares of the objects")
@click.option(
    "--guidance",
    type=click.Choice(["grounded", "offline", "llm"]),
    default="grounded",
    show_default=True,
    help="grounded: sentences from facts measured on each grasp (approach, grasp type, contacts, parts "
    "kept away from); offline: the finger/part templates of earlier builds; llm: a language model",
)
@click.option("--categories", default=None, help="comma-separated categories (default: the preset's)")
@protocol_option(
    "simulated success test of the quality filter (dgb-fc and dgn-gravity6 are the references' tests, "
    "dexgys-* dexgys's own: docs/evaluation.md; dgb-fc keeps too few grasps to train on)",
    default="dexgys-gravity6",
)
@click.option(
    "--quality",
    type=click.Choice(QUALITY),
    default="sim",
    show_default=True,
    help="keep grasps that pass the simulation and the penetration bound, or the bound only",
)
@click.option("--no-settle", is_flag=True, help="skip contact settling after HOIR")
@click.option(
    "--human-oversample",
    type=click.IntRange(min=1),
    default=2,
    show_default=True,
    help="human grasps synthesised per grasp kept (the best by Q1 go on to HOIR)",
)
@ray_option
def build(
    hand: str,
    preset: str,
    out: Path,
    seed: int,
    shard: str,
    guidance: str,
    categories: str | None,
    protocol: str,
    quality: str,
    no_settle: bool,
    human_oversample: int,
    ray_address: str | None,
) -> None:
    """Build a DexGYSNet-format dataset: objects, human grasps, HOIR, quality filter, guidance."""
    part = _parse_shard(shard)
    cats = _categories(categories)
    if ray_address is not None and part != (0, 1):
        raise click.UsageError("--ray does every object of the build: drop --shard")
    check_ray(ray_address)
    check_output_dir(out, "--out")
    cfg = BuildConfig(
        out=out,
        hand=hand,
        preset=preset,
        seed=seed,
        shard=part,
        guidance=guidance,
        categories=cats,
        protocol=protocol,
        quality=quality,
        settle=not no_settle,
        human_oversample=human_oversample,
    )
    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            bars[stage] = tqdm(total=total, desc=stage, unit="obj")
        bars[stage].n = done
        bars[stage].refresh()
        if done == total:
            bars[stage].close()

    summary: dict[str, Any] | None
    if ray_address is not None:
        with ray_pool(ray_address) as pool:
            summary = DatasetBuilder(cfg, progress).run_ray(pool)
    else:
        summary = DatasetBuilder(cfg, progress).run()
    if summary is None:
        click.echo(f"shard {shard} done; other shards still have objects to do (rerun any shard to assemble)")
        return
    c = summary["counts"]
    click.echo(
        f"objects {c['objects']} -> human grasps {c['human']} -> robot grasps {c['robot']} -> "
        f"passed quality {c['passed_quality']} -> with guidance {c['described']}"
    )
    click.echo(f"wrote {out / 'train.json'} ({summary['train']}) and {out / 'test.json'} ({summary['test']})")


@data.command("filter")
@click.argument("root", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option(
    "--scores",
    "scores",
    multiple=True,
    required=True,
    metavar="SPLIT=FILE",
    help="evaluate-grasps results of a split (e.g. train=train.eval.json); repeatable",
)
@robot_hand_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
def filter_cmd(root: Path, scores: tuple[str, ...], hand: str, out: Path) -> None:
    """Keep only the records that passed a simulated test; other splits are copied, objects linked."""
    table: dict[str, str | Path] = {}
    for item in scores:
        split, sep, file = item.partition("=")
        if not sep or split not in ("train", "test", "val") or not file:
            raise click.BadParameter(
                f"expected SPLIT=FILE with SPLIT train, test or val, got {item!r}", param_hint="--scores"
            )
        table[split] = file
        path = Path(file)
        if not path.is_file():
            raise InputError(f"--scores {item}: no such file {file}")
        check_json_list(path, "evaluate-grasps results")
    check_dataset(root)
    check_output_dir(out, "--out", [("dataset", root)] + [(f"{k} scores", Path(v)) for k, v in table.items()])
    try:
        res = filter_dataset(root, out, table, dof=load_hand(hand).dof)
    except RecordError as e:
        raise click.UsageError(str(e)) from None
    for split, (k, n) in res.kept.items():
        click.echo(f"{split}: kept {k} of {n} records ({k / max(n, 1):.1%})")
    click.echo(f"wrote {out}")
