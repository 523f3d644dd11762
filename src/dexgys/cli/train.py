"""`dexgys train idgc|qgc|all|export` and `dexgys export`: train DexGYSGrasp and export a model folder."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import click

from dexgys.cli.checks import (
    FiniteRange,
    InputError,
    check_dataset,
    check_output_dir,
    check_shape_folder,
    read_json_file,
)
from dexgys.cli.options import dataset_objects_option, device_option
from dexgys.inference.generator import PRETRAINED_DIR
from dexgys.models.checkpoint import DEFAULT_SAMPLER, MODEL_FILE, export_model
from dexgys.training.config import TrainConfig, from_dict, load_train_config
from dexgys.training.run import CONFIG_FILE, train_all, train_idgc, train_qgc

_DEVICE_HELP = "auto (CUDA when available), cpu, cuda or cuda:N [default: the config's]"


def _is_main() -> bool:
    """Only the first process under torchrun prints (every process trains)."""
    return os.environ.get("RANK", "0") == "0"


def _config(
    config: str | None,
    out: Path,
    resume: bool,
    data: Path | None,
    objects: Path | None,
    device: str | None,
    max_steps: int | None,
    num_workers: int | None,
    init: str | None = None,
) -> TrainConfig:
    """The config to train with: --config, else (on --resume) the run's saved one, else cpu_small."""
    check_output_dir(out, "--out")
    saved = out / CONFIG_FILE
    if config is None and resume and saved.is_file():
        doc = read_json_file(saved, "training config")
        if not isinstance(doc, dict):
            raise InputError(f"{saved}: expected a JSON object (the run's config)")
        cfg = from_dict(doc, source=str(saved))
    else:
        cfg = load_train_config(config or "cpu_small")
    if data is not None:
        check_dataset(data, "--data", need=("train",))
    if objects is not None:
        check_shape_folder(objects)
    if init is not None and init != "pretrained" and not Path(init).exists():
        raise InputError(f"--init {init}: no such model folder, run folder or checkpoint")
    # Absolute paths: a resumed run may start from another working folder.
    cfg = cfg.with_overrides(
        root=data.resolve() if data else None,
        objects=objects.resolve() if objects else None,
        device=device,
        max_steps=max_steps,
        num_workers=num_workers,
        init=_init_path(init),
    )
    if _is_main():
        click.echo(f"config {cfg.source}", err=True)
    return cfg


def _init_path(init: str | None) -> str | None:
    """--init as an absolute path; `pretrained` names the shipped model folder."""
    if init is None:
        return None
    if init == "pretrained":
        return str(PRETRAINED_DIR)
    return str(Path(init).resolve())


def _common(f: Any) -> Any:
    """The options every `train` stage command takes (applied last to first: --help lists --data first)."""
    f = click.option(
        "--init",
        default=None,
        metavar="PATH",
        help="Fine-tune: start from these weights (a model folder, `pretrained` for the shipped one, "
        "a run or trainer folder, or a checkpoint) [default: the config's stage init].",
    )(f)
    f = click.option("--no-progress", is_flag=True, help="No progress bar.")(f)
    f = click.option(
        "--num-workers", type=click.IntRange(min=0), default=None, help="DataLoader workers [default: the config's]."
    )(f)
    f = click.option(
        "--max-steps",
        type=click.IntRange(min=1),
        default=None,
        help="Train this many steps per stage (the cosine schedule spans them).",
    )(f)
    f = device_option(_DEVICE_HELP)(f)
    f = click.option("--resume", is_flag=True, help="Continue the run in --out from its latest checkpoint.")(f)
    f = click.option(
        "--out",
        type=click.Path(file_okay=False, path_type=Path),
        required=True,
        help="Run folder (must be empty unless --resume).",
    )(f)
    f = click.option(
        "--config",
        "config",
        default=None,
        help="Training config: a TOML file or a preset (paper, cpu_small) [default: cpu_small; "
        "on --resume the run's own].",
    )(f)
    f = dataset_objects_option("objects")(f)
    f = click.option(
        "--data",
        type=click.Path(exists=True, file_okay=False, path_type=Path),
        default=None,
        help="DexGYSNet folder with train.json [default: the config's data.root].",
    )(f)
    return f


def _report(name: str, s: dict[str, Any]) -> None:
    """One line: how a stage's training ended, its best validation loss and its checkpoint (first process)."""
    if not _is_main():
        return
    state = "finished" if s["finished"] else "stopped"
    best = f", best validation loss {s['best_val']:.5g}" if s.get("best_val") is not None else ""
    click.echo(f"{name}: {state} at step {s['step']} of {s['total_steps']}{best}; checkpoint {s['checkpoint']}")


@click.group("train")
def train() -> None:
    """Train DexGYSGrasp: IDGC (diffusion), then QGC (refinement) on IDGC's coarse grasps.

    Runs are resumable (--resume). On several GPUs: torchrun --nproc_per_node N -m dexgys.cli.main train all ...
    """


@train.command("idgc")
@_common
def train_idgc_cmd(data, objects, config, out, resume, device, max_steps, num_workers, no_progress, init) -> None:
    """Train IDGC into OUT."""
    cfg = _config(config, out, resume, data, objects, device, max_steps, num_workers, init)
    _report("idgc", train_idgc(cfg, out, resume=resume, progress=not no_progress))


@train.command("qgc")
@_common
@click.option(
    "--idgc",
    "idgc",
    type=click.Path(exists=True, path_type=Path),
    required=True,
    help="Trained IDGC: a checkpoint file or its run folder (best.pt is used when present).",
)
def train_qgc_cmd(data, objects, config, out, resume, device, max_steps, num_workers, no_progress, init, idgc) -> None:
    """Make QGC's training pairs with a trained IDGC, then train QGC into OUT."""
    cfg = _config(config, out, resume, data, objects, device, max_steps, num_workers, init)
    _report("qgc", train_qgc(cfg, out, idgc, resume=resume, progress=not no_progress))


@train.command("all")
@_common
def train_all_cmd(data, objects, config, out, resume, device, max_steps, num_workers, no_progress, init) -> None:
    """IDGC, QGC pairs, QGC: into OUT/idgc, OUT/qgc_pairs.pt, OUT/qgc."""
    cfg = _config(config, out, resume, data, objects, device, max_steps, num_workers, init)
    s = train_all(cfg, out, resume=resume, progress=not no_progress)
    _report("idgc", s["idgc"])
    if s["qgc"] is not None:
        _report("qgc", s["qgc"])
    if s["finished"] and _is_main():
        click.echo(f"export it with: dexgys export {out} --out MODEL_DIR")


@click.command("export")
@click.argument("run_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Model folder to write.")
@click.option(
    "--dtype",
    type=click.Choice(["auto", "float16", "float32"]),
    default="auto",
    show_default=True,
    help="Weight precision; auto = float32 unless that exceeds --max-mb.",
)
@click.option(
    "--which",
    type=click.Choice(["best", "last"]),
    default="best",
    show_default=True,
    help="best = lowest validation loss (best.pt), last = the latest checkpoint.",
)
@click.option("--max-mb", type=FiniteRange(min=0.1), default=50.0, show_default=True)
@click.option(
    "--refine-step",
    type=FiniteRange(0.0, 2.0),
    default=1.0,
    show_default=True,
    help="The QGC residual scale the model generates with by default (1: as trained; choose another "
    "with `dexgys evaluate-model --split heldout --refine-step S`).",
)
@click.option(
    "--guidance-scale",
    type=FiniteRange(0.0, 20.0),
    default=1.0,
    show_default=True,
    help="The classifier-free guidance scale the model generates with by default (1: none; meaningful "
    "for a model trained with cond_dropout; choose with `dexgys evaluate-model --split heldout "
    "--guidance-scale S`).",
)
def export(
    run_dir: Path, out: Path, dtype: str, which: str, max_mb: float, refine_step: float, guidance_scale: float
) -> None:
    """Export RUN_DIR (from `dexgys train all`) into a compact model folder for `dexgys generate --model`."""
    check_output_dir(out, "--out", [("run folder", run_dir)])
    if out.is_dir() and any(out.iterdir()) and not (out / MODEL_FILE).is_file():
        raise InputError(
            f"--out {out}: holds other files and no {MODEL_FILE}; export into an empty folder or an "
            "earlier model folder"
        )
    if not (run_dir / "idgc").is_dir():
        raise InputError(f"{run_dir}: no idgc/ folder; not a `dexgys train all` run folder")
    sampler = {**DEFAULT_SAMPLER, **({"guidance_scale": guidance_scale} if guidance_scale != 1.0 else {})}
    doc = export_model(run_dir, out, dtype=dtype, which=which, max_mb=max_mb, refine_step=refine_step, sampler=sampler)
    stages = "IDGC + QGC" if doc.get("qgc") else "IDGC only"
    click.echo(f"wrote {out} ({stages}, {doc['dtype']}, {doc['weights_bytes'] / 1e6:.1f} MB of weights)")
    if "warning" in doc:
        click.echo(f"warning: {doc['warning']}", err=True)


train.add_command(export)
