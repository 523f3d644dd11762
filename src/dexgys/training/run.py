"""The training pipeline: IDGC, then QGC's pairs, then QGC; each step resumable.

Layout of a `train_all` run folder::

    RUN_DIR/train_config.json   the config the run was started with (a resume must agree with it)
    RUN_DIR/idgc/               IDGC's trainer folder (step_*.pt, best.pt, metrics.csv, tb/)
    RUN_DIR/qgc_pairs.pt        IDGC's coarse grasps of every training record, matched to ground truth
    RUN_DIR/qgc/                QGC's trainer folder
    RUN_DIR/summary.json        written when both stages are done
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

import torch
from torch import nn

from dexgys.atomic import write_json_atomic
from dexgys.data.dataset import DexGYSDataset
from dexgys.models.checkpoint import (
    build_model,
    latest_checkpoint,
    load_checkpoint,
    load_initial_weights,
    load_stage_model,
    pick_checkpoint,
    resolve_device,
    weights_digest,
)
from dexgys.models.registry import ModelKind, dataset_view, model_kind, prepare_table
from dexgys.training.config import RESUME_FREE_KEYS, TrainConfig, from_dict
from dexgys.training.errors import TrainConfigError, TrainError
from dexgys.training.pairs import QGCPairDataset, load_pairs, make_pairs, pairs_identity, pairs_ready
from dexgys.training.split import IndexSubset, ObjectSplit, split_objects
from dexgys.training.trainer import Trainer, dist_info, init_process_group, mix_seed, steps_per_epoch

CONFIG_FILE = "train_config.json"
_STAGE_TAG = {"idgc": 0x1D6C, "qgc": 0x06C}


# ----- building blocks -----------------------------------------------------------------------------------------
def model_table(cfg: TrainConfig, stage: str) -> dict[str, Any]:
    """The stage's model table with the data's hand filled in."""
    table = cfg.stage(stage).model_dict()
    table.setdefault("hand", cfg.data.hand)
    return table


def stage_kind(cfg: TrainConfig, stage: str) -> ModelKind:
    """The registered ModelKind a stage of the config trains."""
    return model_kind(cfg.stage(stage).kind_of(stage), stage)


def _datasets(cfg: TrainConfig) -> tuple[Any, Any, ObjectSplit]:
    """The training file twice (train and validation views keep separate epochs) and the object split."""
    d = cfg.data
    if not d.root:
        raise TrainConfigError(f"{cfg.source or 'config'}: no data folder: set `data.root` or pass --data DIR")
    objects = d.objects_dir()
    if objects is not None and not objects.is_dir():
        if d.objects:
            raise TrainConfigError(f"{cfg.source or 'config'}: key `data.objects` = {d.objects!r}: no such folder")
        objects = None  # procedural obj_ids (P...) are rebuilt from their id

    def make() -> DexGYSDataset:
        return DexGYSDataset(
            d.root,
            "train",
            objects=objects,
            n_points=d.n_points,
            hand=d.hand,
            seed=cfg.run.seed,
            partial_share=d.partial_share if d.observation == "partial" else 0.0,
        )

    train, val = make(), make()
    return train, val, split_objects(train.records, d.val_fraction, cfg.run.seed)


def _prepare_dir(out: Path, cfg: TrainConfig, resume: bool) -> None:
    """Refuse a fresh start in a used folder; on resume, refuse a config that changes the training."""
    if dist_info().is_main:
        used = out.is_dir() and any(out.iterdir())
        if used and not resume:
            raise TrainError(f"{out} is not empty; pass --resume to continue the run there, or choose another --out")
        saved = out / CONFIG_FILE
        if saved.is_file():
            old = from_dict(json.loads(saved.read_text()), source=str(saved))
            diff = old.differences(cfg, ignore=RESUME_FREE_KEYS)
            if diff:
                raise TrainError(
                    f"{out}: the config differs from the run's ({saved}) in {', '.join(diff)}; "
                    "resume with the same config or start a new run"
                )
        write_json_atomic(saved, cfg.to_dict(), indent=1)


def _trained_anything(out: Path) -> bool:
    """Whether a run folder holds anything a training step made (a checkpoint, pairs, metrics)."""
    if not out.is_dir():
        return False
    return any(p.suffix == ".pt" or p.name == "metrics.csv" for p in out.rglob("*") if p.is_file())


@contextmanager
def _undo_failed_start(out: Path) -> Iterator[None]:
    """If what runs inside fails before a training step saved anything, remove what this start wrote.

    A start that failed (bad data, bad config, no device) must not leave train_config.json: the corrected command
    would then be refused as "not empty; pass --resume", and on --resume as "the config differs".
    """
    existed = out.exists()
    had = {p for p in out.rglob("*")} if existed else set()
    try:
        yield
    except BaseException:
        if dist_info().is_main and not _trained_anything(out) and out.is_dir():
            made = sorted((p for p in out.rglob("*") if p not in had), key=lambda p: len(p.parts), reverse=True)
            for p in made:
                if p.is_file() and p.name == CONFIG_FILE:
                    p.unlink(missing_ok=True)
                elif p.is_dir() and not any(p.iterdir()):
                    p.rmdir()
            if not existed and not any(out.iterdir()):
                shutil.rmtree(out, ignore_errors=True)
        raise


def _meta(cfg: TrainConfig, stage: str, model: nn.Module, split: ObjectSplit, **extra: Any) -> dict[str, Any]:
    kind = cfg.stage(stage).kind_of(stage)
    config_dict = cast(Callable[[], dict[str, Any]], model.config_dict)  # every stage model has one
    return {
        "stage": stage,
        "model_config": config_dict(),
        "hand": cfg.data.hand,
        "train_config": cfg.to_dict(),
        "split": split.summary(),
        **({"kind": kind} if kind != stage else {}),
        **extra,
    }


def _build(
    cfg: TrainConfig, stage: str, device: torch.device, train_set: Any = None
) -> tuple[nn.Module, dict[str, Any]]:
    """The stage's network with its initial weights, and the metadata that says where they came from.

    `train_set`: the stage's training view, for kinds whose config depends on it (DGTR's target sets).
    """
    from dexgys.hands import load_hand  # local: dexgys.hands costs about 2.5 s to import (trimesh)

    kind = stage_kind(cfg, stage)
    table = model_table(cfg, stage)
    if train_set is not None:
        optim = cfg.stage(stage).optim
        total = optim.total_steps(steps_per_epoch(len(train_set), optim.batch_size))
        table = prepare_table(kind, table, train_set, total)
    # Seeded construction: the same config gives the same initial weights on every process and rerun.
    torch.manual_seed(mix_seed(cfg.run.seed, _STAGE_TAG[stage]))
    model = build_model(stage, table, load_hand(cfg.data.hand, device=device), kind.name)
    init = cfg.stage(stage).init
    if getattr(model, "needs_init", False) and not init:
        raise TrainConfigError(
            f"{cfg.source or 'config'}: [{stage}.model] trains part of the network only "
            f"(w_base = 0): start it from trained weights with --init (or `{stage}.init`)"
        )
    # A resumed run's checkpoint replaces these weights later; loading them anyway keeps the check of the source.
    return model, ({"init": load_initial_weights(model, init, stage)} if init else {})


# ----- stages --------------------------------------------------------------------------------------------------
def train_idgc(
    cfg: TrainConfig, out: str | Path, resume: bool = False, progress: bool = True, stop_after: int | None = None
) -> dict[str, Any]:
    """Train the generator stage (IDGC, or the `[idgc] kind` baseline) into `out`; returns the trainer's summary."""
    out = Path(out)
    with _undo_failed_start(out):
        _prepare_dir(out, cfg, resume)
        device = resolve_device(cfg.run.device, dist_info().local_rank)
        train, val, split = _datasets(cfg)
        kind = stage_kind(cfg, "idgc")
        train_view, val_view = _view(kind, train, split.train), _view(kind, val, split.val)
        model, init = _build(cfg, "idgc", device, train_view)
        trainer = Trainer(
            model,
            train_view,
            out,
            cfg.idgc.optim,
            cfg.run,
            val_view,
            name="idgc",
            num_workers=cfg.data.num_workers,
            resume=True,
            find_unused_parameters=bool(getattr(model, "has_unused_parameters", False)),
            device=device,
            stop_after=stop_after,
            progress=progress,
            meta=_meta(cfg, "idgc", model, split, **init),
        )
        return trainer.fit()


def _view(kind: ModelKind, base: Any, indices: list[int]) -> Any:
    """The kind's training (or validation) view of `base` restricted to `indices`; a plain IndexSubset unless
    the kind has its own (DGTR's grouped target sets)."""
    view = dataset_view(kind)
    return view(base, indices) if view is not None else IndexSubset(base, indices)


def _wait_for_pairs(path: Path, identity: dict[str, Any], poll: float = 5.0) -> None:
    while not pairs_ready(path, identity):
        time.sleep(poll)


def train_qgc(
    cfg: TrainConfig,
    out: str | Path,
    idgc_checkpoint: str | Path,
    pairs: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict[str, Any]:
    """Make QGC's pairs with a trained generator (checkpoint or trainer folder of any generator kind: QGC as a
    plug-in for a baseline), then train QGC into `out`."""
    out = Path(out)
    with _undo_failed_start(out):
        _prepare_dir(out, cfg, resume)
        info = dist_info()
        device = resolve_device(cfg.run.device, info.local_rank)
        train, val, split = _datasets(cfg)
        pairs_path = Path(pairs) if pairs is not None else out / "qgc_pairs.pt"
        idgc_file = pick_checkpoint(idgc_checkpoint, "best")
        idgc, ck = load_stage_model(idgc_file, device)
        identity = {
            "idgc": weights_digest(ck["model"]),
            "idgc_step": ck["step"],
            "data": str(train.path),
            "n_points": cfg.data.n_points,
            "seed": cfg.run.seed,
        }
        previous = latest_checkpoint(out)
        if previous is not None:
            made_with = (load_checkpoint(previous).get("meta") or {}).get("idgc_digest")
            if made_with != identity["idgc"]:
                raise TrainError(
                    f"{out}: this QGC run was trained on pairs of another IDGC ({made_with}, now "
                    f"{identity['idgc']}, from {idgc_file}); remove {out} to retrain QGC on the new IDGC"
                )
        if info.is_main:
            make_pairs(idgc, train, pairs_path, cfg.pairs, device, identity, progress=progress)
        else:  # rank 0 makes the pairs once; the others wait for its file (an older one does not count)
            _wait_for_pairs(pairs_path, pairs_identity(identity, cfg.pairs, len(train)))
        del idgc
        doc = load_pairs(pairs_path)
        model, init = _build(cfg, "qgc", device)
        trainer = Trainer(
            model,
            QGCPairDataset(train, doc, split.train),
            out,
            cfg.qgc.optim,
            cfg.run,
            QGCPairDataset(val, doc, split.val),
            name="qgc",
            num_workers=cfg.data.num_workers,
            resume=True,
            device=device,
            stop_after=stop_after,
            progress=progress,
            meta=_meta(
                cfg,
                "qgc",
                model,
                split,
                idgc_checkpoint=str(idgc_file),
                idgc_digest=identity["idgc"],
                pairs=str(pairs_path),
                **init,
            ),
        )
        return trainer.fit()


def train_all(
    cfg: TrainConfig, run_dir: str | Path, resume: bool = False, progress: bool = True, stop_after: int | None = None
) -> dict[str, Any]:
    """IDGC, then pairs, then QGC, in RUN_DIR/idgc, RUN_DIR/qgc_pairs.pt, RUN_DIR/qgc; resumable at every step."""
    run_dir = Path(run_dir)
    with _undo_failed_start(run_dir):
        _prepare_dir(run_dir, cfg, resume)
        joined = init_process_group(resolve_device(cfg.run.device, dist_info().local_rank))
        try:
            idgc = train_idgc(cfg, run_dir / "idgc", resume=True, progress=progress, stop_after=stop_after)
            if not idgc["finished"]:
                return {"idgc": idgc, "qgc": None, "finished": False}
            if cfg.qgc.kind_of("qgc") == "none":  # a generator alone (a baseline without the plug-in QGC)
                qgc = None
            else:
                qgc = train_qgc(
                    cfg,
                    run_dir / "qgc",
                    run_dir / "idgc",
                    pairs=run_dir / "qgc_pairs.pt",
                    resume=True,
                    progress=progress,
                    stop_after=stop_after,
                )
        finally:
            if joined and torch.distributed.is_initialized():
                torch.distributed.destroy_process_group()
    finished = bool(qgc["finished"]) if qgc is not None else bool(idgc["finished"])
    summary = {"idgc": idgc, "qgc": qgc, "finished": finished}
    if finished and dist_info().is_main:
        write_json_atomic(run_dir / "summary.json", summary, indent=1)
    if progress and dist_info().is_main:
        name = stage_kind(cfg, "idgc").title
        tail = f", QGC {qgc['step']} steps" if qgc is not None else ""
        print(f"trained {run_dir}: {name} {idgc['step']} steps{tail}", file=sys.stderr)
    return summary
