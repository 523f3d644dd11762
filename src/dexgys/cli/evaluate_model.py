"""``dexgys evaluate-model``: a trained model on a dataset split, IDGC alone against IDGC + QGC."""

from __future__ import annotations

import contextlib
import shlex
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click
import torch
from tqdm import tqdm

from dexgys.atomic import write_json_atomic
from dexgys.cli.checks import FiniteRange, InputError, check_json_list, check_output_file, check_shape_folder
from dexgys.cli.cluster_options import check_ray, ray_option, ray_pool
from dexgys.cli.options import (
    check_model_choice,
    check_sampler,
    dataset_objects_option,
    generator_from,
    grasps_per_query_option,
    max_queries_option,
    model_option,
    no_sim_option,
    protocol_option,
    run_option,
    sampler_options,
    seed_option,
    sim_workers_option,
)
from dexgys.cli.settle_options import check_candidates, check_selection, parse_settle_set, settle_options
from dexgys.data.dataset import split_path
from dexgys.data.records import RecordError
from dexgys.inference.evaluate import OBSERVATIONS, STAGE_NAMES, EvalConfig, format_table
from dexgys.inference.evaluate import evaluate_model as run_eval
from dexgys.inference.generator import Generator, check_memory
from dexgys.inference.query_log import drop_torn_log, partial_path


def _split_file(data_dir: Path, split: str) -> Path:
    """The record file a split reads (heldout: the training file); InputError naming what is missing."""
    try:
        return split_path(data_dir, "train" if split == "heldout" else split)
    except RecordError as exc:
        raise InputError(f"--data: {exc} (split {split!r})") from None


def _command_line(ctx: click.Context) -> str:
    """The command as given (options that differ from their defaults), to print with the table."""
    parts = ["dexgys", "evaluate-model"]
    for p in ctx.command.params:
        v = ctx.params.get(p.name)
        if v is None or v is False or v == p.default or not isinstance(p, click.Option):
            continue
        if v is True:
            parts.append(p.opts[-1])
        else:
            for item in v if isinstance(v, tuple) else (v,):  # a repeatable option, once per value
                parts += [p.opts[-1], shlex.quote(str(item))]
    return " ".join(parts)


def _check_usage(
    n: int,
    sampler: str,
    steps: int | None,
    eta: float | None,
    settle: bool,
    settle_set: tuple[str, ...],
    candidates: int | None,
    relax: bool,
    relax_rounds: int | None,
    observation: str,
    no_swap: bool,
    swap_queries: int | None,
) -> None:
    """Options that contradict each other: usage errors, before anything is loaded."""
    check_sampler(sampler, steps, eta)
    check_candidates(candidates, n)
    if relax_rounds is not None and not relax:
        raise click.UsageError("--relax-rounds counts the relaxations of --relax: give it too")
    if observation == "partial" and (settle or settle_set or relax or candidates is not None):
        raise click.UsageError(
            "--observation partial: settling, selection and relaxation use the object's whole "
            "surface, which a single view does not give; score the network's grasps alone"
        )
    if swap_queries is not None and no_swap:
        raise click.UsageError("--swap-queries sizes the swap test that --no-swap skips: give one of them")


def _check_inputs(data_dir: Path, split: str, objects_dir: Path | None, out: Path | None) -> None:
    """The split's record file, the object folder and --out (with its query log beside it), before any work."""
    records_file = _split_file(data_dir, split)
    check_json_list(records_file, "records")
    if objects_dir is not None or (data_dir / "objects").exists():
        check_shape_folder(
            objects_dir if objects_dir is not None else data_dir / "objects",
            "--objects" if objects_dir is not None else f"--data {data_dir} (its objects/)",
        )
    if out is not None:
        check_output_file(out, "--out", [("dataset file", records_file)], suffixes=(".json",))
        if partial_path(out).is_dir():
            raise InputError(f"--out {out}: {partial_path(out)}, where the finished queries are kept, is a folder")


def _check_model(gen: Generator, steps: int | None, refine_step: float | None) -> None:
    """Options the loaded model cannot honour: --steps past its diffusion steps, --refine-step without QGC."""
    total_steps = gen.diffusion_steps
    if steps is not None and steps > total_steps:
        raise click.BadParameter(
            f"{steps} is past the model's {total_steps} diffusion steps (1-{total_steps})", param_hint="--steps"
        )
    if refine_step is not None and gen.qgc is None:
        raise click.UsageError("--refine-step: this model has no QGC (refinement)")


def _query_log(out: Path | None) -> Path | None:
    """Where the finished queries are kept (with --out), so that the same command run again after a kill
    continues where it stopped; says so when it continues, and drops a log a kill cut off in its first line."""
    log = partial_path(out) if out is not None else None
    if log is not None and drop_torn_log(log):
        click.echo(
            f"removed {log}: a kill cut it off before its first line was whole (nothing to continue from)", err=True
        )
    if log is not None and log.exists():
        click.echo(f"continuing from {log} (the queries it holds are not generated again)", err=True)
    return log


@contextlib.contextmanager
def _progress_bars(enabled: bool) -> Iterator[Callable[[str, str], Any]]:
    """follow(name, unit): a `progress(done, total)` callback that draws bar `name` (None when not `enabled`)."""
    bars: dict[str, tqdm] = {}

    def follow(name: str, unit: str) -> Callable[[int, int], None] | None:
        if not enabled:
            return None

        def update(done: int, total: int) -> None:
            if name not in bars:
                bars[name] = tqdm(total=total, desc=name, unit=unit, leave=False)
            bars[name].update(done - bars[name].n)

        return update

    yield follow
    for bar in bars.values():
        bar.close()


@click.command("evaluate-model")
@click.option(
    "--data",
    "data_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    required=True,
    help="DexGYSNet-format dataset folder (train.json/test.json).",
)
@dataset_objects_option()
@model_option
@run_option
@click.option(
    "--split",
    type=click.Choice(["test", "train", "val", "heldout"]),
    default="test",
    show_default=True,
    help="heldout: the training objects the model held out for validation (tune settings there).",
)
@grasps_per_query_option
@sampler_options
@click.option(
    "--refine-step",
    type=FiniteRange(0.0, 2.0),
    default=None,
    help="Scale of QGC's residual (1: the trained refinement, 0: IDGC's grasps) [default: the model's].",
)
@protocol_option("Simulated success test; repeat it for several on the same grasps.", multiple=True)
@click.option("--grouping", type=click.Choice(["official", "paper"]), default="official", show_default=True)
@max_queries_option
@no_sim_option
@click.option(
    "--sim-stage",
    "sim_stages",
    type=click.Choice(list(STAGE_NAMES)),
    multiple=True,
    help="Simulate only this row (repeat it for several); the others keep every score but success "
    "[default: every row].",
)
@sim_workers_option
@seed_option
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the scores as JSON here; until then the finished queries are kept in OUT.partial.jsonl, "
    "and the same command run again after a kill continues from them.",
)
@settle_options(
    "Also score the refined grasps after contact settling.",
    candidates="Also score a selection: draw this many grasps per query, settle them, keep the -n with "
    "the lowest settling energy (the rows before score the first -n); implies --settle.",
    relax="Also score the settled grasps after simulated relaxation (MuJoCo closes the hand; "
    "dexgys.sim.relax); implies --settle.",
    settle_set=True,
)
@click.option(
    "--relax-rounds",
    type=click.IntRange(min=0),
    default=None,
    help="Relaxations tried per grasp after the first closing [default: dexgys.sim.relax.DEFAULT_ROUNDS, 3].",
)
@click.option(
    "--guidance-scale",
    type=FiniteRange(0.0, 20.0),
    default=None,
    help="Classifier-free guidance scale [default: the model's].",
)
@click.option("--no-swap", is_flag=True, help="Skip the swap test (the query's sentence against another one).")
@click.option(
    "--swap-queries",
    type=click.IntRange(min=1),
    default=None,
    help="Swap-test pairs at most, evenly spaced [default: every query with a partner sentence].",
)
@click.option(
    "--observation",
    type=click.Choice(OBSERVATIONS),
    default="full",
    show_default=True,
    help="What the model sees: full (points of the whole surface) or partial (the single view of a camera "
    "at a seeded random place, as a depth camera gives); success is simulated on the whole object.",
)
@click.option("--no-progress", is_flag=True, help="No progress bars (for logs).")
@ray_option
def evaluate_model(
    data_dir: Path,
    objects_dir: Path | None,
    model: Path | None,
    run_dir: Path | None,
    split: str,
    n: int,
    sampler: str,
    steps: int | None,
    eta: float | None,
    refine_step: float | None,
    protocols: tuple[str, ...],
    grouping: str,
    max_queries: int | None,
    no_sim: bool,
    sim_stages: tuple[str, ...],
    workers: int,
    seed: int,
    out: Path | None,
    settle: bool,
    settle_set: tuple[str, ...],
    candidates: int | None,
    selection: str,
    relax: bool,
    relax_rounds: int | None,
    guidance_scale: float | None,
    no_swap: bool,
    swap_queries: int | None,
    observation: str,
    no_progress: bool,
    ray_address: str | None,
) -> None:
    """Generate n grasps per (object, intent, guidance) of a split and score IDGC and IDGC + QGC."""
    # ---- inputs and outputs, before any work ----------------------------------------------------------------
    check_model_choice(model, run_dir)
    _check_usage(
        n, sampler, steps, eta, settle, settle_set, candidates, relax, relax_rounds, observation, no_swap, swap_queries
    )
    check_selection(selection, candidates)
    if sim_stages and no_sim:
        raise click.UsageError("--sim-stage chooses the rows to simulate, which --no-sim skips: give one of them")
    overrides = parse_settle_set(settle_set)
    check_ray(ray_address)
    check_memory(candidates if candidates is not None else n, "grasps per query")
    _check_inputs(data_dir, split, objects_dir, out)
    gen = generator_from(model, run_dir)
    _check_model(gen, steps, refine_step)
    cfg = EvalConfig(
        n=n,
        sampler=sampler,
        steps=steps,
        eta=eta,
        protocols=tuple(protocols),
        grouping=grouping,
        seed=seed,
        max_queries=max_queries,
        workers=workers,
        simulate=not no_sim,
        sim_stages=tuple(sim_stages) or None,
        refine_step=refine_step,
        settle=settle or bool(overrides) or relax or candidates is not None,
        settle_overrides=overrides or None,
        relax=relax,
        relax_rounds=relax_rounds,
        candidates=candidates,
        selection=selection,
        guidance_scale=guidance_scale,
        swap=not no_swap,
        swap_queries=swap_queries,
        observation=observation,
    )

    # ---- the work -------------------------------------------------------------------------------------------
    objects = objects_dir if objects_dir is not None else data_dir / "objects"
    log = _query_log(out)
    # Tasks run with this process's torch thread count: the poses of a local run, bit for bit.
    with (
        _progress_bars(not no_progress) as follow,
        (
            ray_pool(ray_address, threads=torch.get_num_threads())
            if ray_address is not None
            else contextlib.nullcontext()
        ) as pool,
    ):
        result = run_eval(
            gen,
            data_dir,
            split,
            objects=objects,
            cfg=cfg,
            progress=follow("queries", "query"),
            sim_progress=follow("simulations", "grasp"),
            checkpoint=log,
            pool=pool,
        )
    result["command"] = _command_line(click.get_current_context())
    click.echo(f"$ {result['command']}")
    click.echo(format_table(result))
    if out is not None:
        write_json_atomic(out, result, indent=1)
        assert log is not None
        log.unlink(missing_ok=True)
        click.echo(f"wrote {out}")
