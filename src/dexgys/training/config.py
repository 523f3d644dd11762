"""Training configs: a TOML file (or a shipped preset) -> frozen dataclasses, every key and value checked.

Layout::

    [data]          root, objects, hand, n_points, val_fraction, num_workers, observation, partial_share
    [run]           seed, device, checkpoint_every, log_every, val_every, val_batches, keep_checkpoints, tensorboard
    [idgc.model]    passed through to dexgys.models.IDGCConfig (keys checked against it), or to the config class
                    of the stage's kind
    [idgc]          init: weights to start from ("" = a fresh, seeded initialisation); kind: the generator
                    network (dexgys.models.registry: "idgc" by default, or a baseline such as "graspcvae")
    [idgc.optim]    lr, lr_min, weight_decay, batch_size, epochs, max_steps, grad_clip, warmup_steps
    [qgc.model]     passed through to dexgys.models.QGCConfig
    [qgc.optim]     as [idgc.optim]
    [qgc]           kind: "qgc" (default) or "none" (no refiner: `train all` stops after the generator)
    [pairs]         how QGC's training pairs are made (sampler, steps, batch_size, seed, w_r, w_q, match)

Presets ship in `dexgys/training/configs/` (`paper`, `cpu_small`). TOML has no null: 0 means "unset" where a
key says so (max_steps, pairs.steps, val_every, val_batches).
"""

from __future__ import annotations

import copy
import dataclasses
import re
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from dexgys.config import Rule, check_keys, merge, read_toml_extending
from dexgys.config import from_dict as config_from_dict
from dexgys.models.registry import ModelKindError, model_kind
from dexgys.training.errors import TrainConfigError

STAGES = ("idgc", "qgc")
_DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?|mps)$")


@dataclass(frozen=True)
class DataConfig:
    """Where the data is and how items are made; `root` and `objects` are usually given on the command line."""

    root: str = ""  # DexGYSNet folder holding train.json (CLI --data)
    objects: str = ""  # OakInk-style shape folder; "" -> <root>/objects
    hand: str = "shadow"
    n_points: int = 4096  # object points per item (the release's 4096)
    val_fraction: float = 0.1  # share of each category's training objects held out for validation
    num_workers: int = 0  # DataLoader worker processes
    observation: str = "full"  # "full": points of the whole surface; "partial": a share of the items (below) is
    # the single view of a seeded random camera (dexgys.objects.views, depth buffer), as a depth camera gives
    partial_share: float = 1.0  # with observation "partial": the share of items seen from one camera

    RULES: ClassVar[dict[str, Rule]] = {
        "observation": (lambda v: v in ("full", "partial"), "must be 'full' or 'partial'"),
        "partial_share": (lambda v: 0.0 <= v <= 1.0, "must be in [0, 1]"),
        "hand": (lambda v: bool(v.strip()), "must be a hand name"),
        "n_points": (lambda v: v >= 16, "must be >= 16"),
        "val_fraction": (lambda v: 0.0 <= v < 1.0, "must be in [0, 1)"),
        "num_workers": (lambda v: v >= 0, "must be >= 0"),
    }

    def objects_dir(self) -> Path | None:
        """The objects folder: `objects`, else `<root>/objects` (the builder's layout), else None."""
        if self.objects:
            return Path(self.objects)
        if self.root:
            return Path(self.root) / "objects"
        return None


@dataclass(frozen=True)
class OptimConfig:
    """Adam with a per-step cosine decay from lr to lr_min, optional linear warm-up and gradient clipping."""

    lr: float = 2e-4
    lr_min: float = 2e-5
    weight_decay: float = 5e-6
    batch_size: int = 64  # global batch (split over processes under torchrun)
    epochs: int = 100
    max_steps: int = 0  # > 0: train this many steps instead of `epochs` epochs
    grad_clip: float = 0.0  # max gradient norm; 0 = no clipping
    warmup_steps: int = 0

    RULES: ClassVar[dict[str, Rule]] = {
        "lr": (lambda v: v > 0, "must be > 0"),
        "lr_min": (lambda v: v >= 0, "must be >= 0"),
        "weight_decay": (lambda v: v >= 0, "must be >= 0"),
        "batch_size": (lambda v: v >= 1, "must be >= 1"),
        "epochs": (lambda v: v >= 0, "must be >= 0"),
        "max_steps": (lambda v: v >= 0, "must be >= 0 (0 = use epochs)"),
        "grad_clip": (lambda v: v >= 0, "must be >= 0 (0 = off)"),
        "warmup_steps": (lambda v: v >= 0, "must be >= 0"),
    }

    def total_steps(self, steps_per_epoch: int) -> int:
        """Optimiser steps of the whole run: max_steps when set, else epochs x steps_per_epoch."""
        return self.max_steps if self.max_steps > 0 else self.epochs * steps_per_epoch


@dataclass(frozen=True)
class RunConfig:
    """Seeding, device and the cadence of logs, validation and checkpoints (all in optimiser steps)."""

    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda | cuda:N | mps
    checkpoint_every: int = 1000
    log_every: int = 50
    val_every: int = 1000  # 0 = validate only at the end
    val_batches: int = 0  # 0 = the whole validation set
    keep_checkpoints: int = 3  # periodic checkpoints kept (best.pt is kept apart)
    tensorboard: bool = True

    RULES: ClassVar[dict[str, Rule]] = {
        "seed": (lambda v: v >= 0, "must be >= 0"),
        "device": (lambda v: bool(_DEVICE.match(v)), "must be auto, cpu, cuda, cuda:N or mps"),
        "checkpoint_every": (lambda v: v >= 1, "must be >= 1"),
        "log_every": (lambda v: v >= 1, "must be >= 1"),
        "val_every": (lambda v: v >= 0, "must be >= 0 (0 = only at the end)"),
        "val_batches": (lambda v: v >= 0, "must be >= 0 (0 = all)"),
        "keep_checkpoints": (lambda v: v >= 1, "must be >= 1"),
    }


@dataclass(frozen=True)
class PairsConfig:
    """QGC's training pairs: one IDGC run over every training record, matched to the nearest ground truth."""

    sampler: str = "ddpm"
    steps: int = 0  # sampler steps; 0 = the sampler's default (all T for DDPM)
    batch_size: int = 64
    samples_per_record: int = 1
    seed: int = 0
    w_r: float = 0.05  # metres per radian of geodesic rotation angle in the matching cost
    w_q: float = 0.01  # metres per radian of joint-space distance (L2) in the matching cost
    match: str = "pose"  # "pose" (the cost above) or "chamfer" (hand surface chamfer, as the CD metric)
    match_points: int = 1024  # surface points per hand for match = "chamfer"

    RULES: ClassVar[dict[str, Rule]] = {
        "sampler": (lambda v: v in ("ddpm", "ddim"), "must be 'ddpm' or 'ddim'"),
        "steps": (lambda v: v >= 0, "must be >= 0 (0 = default)"),
        "batch_size": (lambda v: v >= 1, "must be >= 1"),
        "samples_per_record": (lambda v: v >= 1, "must be >= 1"),
        "seed": (lambda v: v >= 0, "must be >= 0"),
        "w_r": (lambda v: v >= 0, "must be >= 0"),
        "w_q": (lambda v: v >= 0, "must be >= 0"),
        "match": (lambda v: v in ("pose", "chamfer"), "must be 'pose' or 'chamfer'"),
        "match_points": (lambda v: v >= 1, "must be >= 1"),
    }


@dataclass(frozen=True)
class StageConfig:
    """One network's training: its model table (passed through to the model's config) and its optimiser."""

    model: dict[str, Any] = field(default_factory=dict)
    optim: OptimConfig = field(default_factory=OptimConfig)
    init: str = ""  # start from these weights: a model folder, run folder, trainer folder or checkpoint
    kind: str = ""  # the network (dexgys.models.registry); "" = the stage's own (idgc, qgc)

    def model_dict(self) -> dict[str, Any]:
        """A deep copy of the model table (the config itself stays unchanged)."""
        return copy.deepcopy(self.model)

    def kind_of(self, stage: str) -> str:
        """The registered kind this stage trains ("none" for a skipped refiner)."""
        return self.kind or stage


@dataclass(frozen=True)
class TrainConfig:
    """A whole training config: data, run settings, IDGC and QGC stages, QGC pair making."""

    data: DataConfig = field(default_factory=DataConfig)
    run: RunConfig = field(default_factory=RunConfig)
    idgc: StageConfig = field(default_factory=StageConfig)
    qgc: StageConfig = field(default_factory=StageConfig)
    pairs: PairsConfig = field(default_factory=PairsConfig)
    source: str = field(default="", compare=False)

    def stage(self, name: str) -> StageConfig:
        """The `idgc` or `qgc` stage."""
        if name not in STAGES:
            raise TrainConfigError(f"unknown stage {name!r}; known: {', '.join(STAGES)}")
        return getattr(self, name)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain data (what `from_dict` reads back); `source` is left out."""
        out = {}
        for name in ("data", "run", "pairs"):
            out[name] = dataclasses.asdict(getattr(self, name))
        for name in STAGES:
            st = getattr(self, name)
            out[name] = {"model": copy.deepcopy(st.model), "optim": dataclasses.asdict(st.optim), "init": st.init}
            if st.kind:  # only when set: configs of IDGC/QGC runs read and compare as before kinds existed
                out[name]["kind"] = st.kind
        return out

    def with_overrides(
        self,
        root: str | Path | None = None,
        objects: str | Path | None = None,
        device: str | None = None,
        max_steps: int | None = None,
        num_workers: int | None = None,
        init: str | Path | None = None,
    ) -> TrainConfig:
        """A copy with command-line overrides applied (max_steps and init to both stages), values checked."""
        d = self.to_dict()
        if root is not None:
            d["data"]["root"] = str(root)
        if objects is not None:
            d["data"]["objects"] = str(objects)
        if device is not None:
            d["run"]["device"] = device
        if num_workers is not None:
            d["data"]["num_workers"] = num_workers
        if max_steps is not None:
            for st in STAGES:
                d[st]["optim"]["max_steps"] = max_steps
        if init is not None:
            for st in STAGES:
                d[st]["init"] = str(init)
        return from_dict(d, source=self.source or "<overrides>")

    def differences(self, other: TrainConfig, ignore: tuple[str, ...] = ()) -> list[str]:
        """Dotted keys whose values differ between two configs (keys in `ignore`, or under them, skipped)."""
        a, b = _flatten(self.to_dict()), _flatten(other.to_dict())
        keys = sorted(set(a) | set(b))
        return [
            k
            for k in keys
            if a.get(k, _MISSING) != b.get(k, _MISSING) and not any(k == i or k.startswith(i + ".") for i in ignore)
        ]


_MISSING = object()
# What may change between a run and its resumption without breaking exactness.
RESUME_FREE_KEYS = (
    "data.root",
    "data.objects",
    "data.num_workers",
    "run.device",
    "run.checkpoint_every",
    "run.log_every",
    "run.keep_checkpoints",
    "run.tensorboard",
    "idgc.optim.max_steps",
    "idgc.optim.epochs",
    "qgc.optim.max_steps",
    "qgc.optim.epochs",
)


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


# ----- parsing (dexgys.config's strict loader; the sections and stages checked here) ---------------------------
def _table(cls: type, raw: Any, name: str, source: str) -> Any:
    """Build one config dataclass from a TOML table: unknown keys, wrong types and bad values are errors."""
    return config_from_dict(cls, raw, source=source, name=name, error=TrainConfigError)


def _model_class(kind: str) -> type | None:
    """The config class of a registered model kind when dexgys.models provides it (keys are checked against it)."""
    try:
        return model_kind(kind).load("config_cls")
    except ImportError:  # the models package is optional at config time (e.g. a partial install)
        return None


def check_model_table(stage: str, table: dict[str, Any], source: str, kind: str = "") -> None:
    """Check a [<stage>.model] table against the config dataclass of the stage's kind: unknown keys, bad values."""
    cls = _model_class(kind or stage)
    if cls is None:
        return
    if dataclasses.is_dataclass(cls):
        check_keys(table, sorted(f.name for f in fields(cls)), f"{stage}.model", source, TrainConfigError)
    try:
        cls(**copy.deepcopy(table))
    except (TypeError, ValueError) as exc:
        raise TrainConfigError(f"{source}: [{stage}.model]: {exc}") from exc


def _stage(raw: Any, name: str, source: str) -> StageConfig:
    st = _table(StageConfig, raw, name, source)
    _check_kind(name, st.kind, source)
    optim = st.optim
    if optim.lr_min > optim.lr:
        raise TrainConfigError(
            f"{source}: key `{name}.optim.lr_min` = {optim.lr_min!r}: must not exceed `{name}.optim.lr` = {optim.lr!r}"
        )
    if optim.epochs == 0 and optim.max_steps == 0:
        raise TrainConfigError(f"{source}: key `{name}.optim.epochs` = 0: set epochs >= 1 or max_steps >= 1")
    if st.kind != "none":
        check_model_table(name, st.model, source, st.kind)
    return dataclasses.replace(st, model=copy.deepcopy(st.model))


def _check_kind(stage: str, kind: str, source: str) -> None:
    """Refuse a kind the registry does not have for this stage ("none" is the refiner stage's "no refiner")."""
    if not kind or (stage == "qgc" and kind == "none"):
        return
    try:
        model_kind(kind, stage)
    except ModelKindError as exc:
        extra = '; or "none" for no refiner' if stage == "qgc" else ""
        raise TrainConfigError(f"{source}: key `{stage}.kind` = {kind!r}: {exc}{extra}") from None


def from_dict(raw: dict[str, Any], source: str = "<dict>") -> TrainConfig:
    """Build and check a TrainConfig from plain data (a parsed TOML file or a saved `to_dict()`)."""
    if not isinstance(raw, dict):
        raise TrainConfigError(f"{source}: expected a table of sections, got {type(raw).__name__}")
    known = ("data", "run", "idgc", "qgc", "pairs")
    for k, v in raw.items():
        if k not in known:
            raise TrainConfigError(f"{source}: unknown key `{k}` = {v!r}; sections: {', '.join(known)}")
    data = _table(DataConfig, raw.get("data", {}), "data", source)
    stages = {name: _stage(raw.get(name, {}), name, source) for name in STAGES}
    for name, st in stages.items():
        hand = st.model.get("hand", data.hand)
        if hand != data.hand:
            raise TrainConfigError(
                f"{source}: key `{name}.model.hand` = {hand!r}: differs from `data.hand` = {data.hand!r}"
            )
    return TrainConfig(
        data=data,
        run=_table(RunConfig, raw.get("run", {}), "run", source),
        idgc=stages["idgc"],
        qgc=stages["qgc"],
        pairs=_table(PairsConfig, raw.get("pairs", {}), "pairs", source),
        source=source,
    )


def preset_names() -> list[str]:
    """Names of the shipped configs (`paper`, `cpu_small`, ...)."""
    folder = resources.files("dexgys.training") / "configs"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_path(name: str) -> Path:
    """The file of a shipped config."""
    return Path(str(resources.files("dexgys.training") / "configs" / f"{name}.toml"))


def _config_file(path_or_preset: str | Path, relative_to: Path | None = None) -> Path:
    """The file of a config: a path (relative to `relative_to`'s folder when given and not absolute) or a preset."""
    p = Path(path_or_preset)
    if relative_to is not None and not p.is_absolute():
        p = relative_to.parent / p
    if p.is_file():
        return p
    if str(path_or_preset) in preset_names():
        return preset_path(str(path_or_preset))
    where = f" (from `extends` in {relative_to})" if relative_to is not None else ""
    raise TrainConfigError(
        f"{path_or_preset}: no such config file{where}, and not a preset (presets: {', '.join(preset_names())})"
    )


def _read_raw(p: Path) -> dict[str, Any]:
    """The plain data of config file `p`, with the file it `extends` (a preset name or a path) underneath."""
    return read_toml_extending(
        p,
        lambda base, p: _config_file(base, relative_to=p),
        TrainConfigError,
        "training config",
        lambda under, raw: merge(_drop_replaced_models(under, raw), raw),
    )


def _drop_replaced_models(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`base` without the model tables `over` replaces: a stage whose `kind` changes and that gives its own
    [stage.model] table is another network, so the base's keys (another config class's) do not carry over."""
    out = copy.deepcopy(base)
    for stage in STAGES:
        mine, theirs = over.get(stage), out.get(stage)
        if not isinstance(mine, dict) or not isinstance(theirs, dict) or "model" not in mine or "kind" not in mine:
            continue
        if (mine.get("kind") or stage) != (theirs.get("kind") or stage):
            theirs.pop("model", None)
    return out


def load_train_config(path_or_preset: str | Path) -> TrainConfig:
    """Read a training config from a TOML file or a preset name (`paper`, `cpu_small`).

    A top-level `extends = "PRESET_OR_FILE"` reads that config first (a relative path from this file's folder)
    and lays this file's keys over it, table by table: a variant names only what it changes. A variant that
    changes a stage's `kind` and gives its `[stage.model]` table replaces the base's model table instead.
    """
    p = _config_file(path_or_preset)
    return from_dict(_read_raw(p), source=str(p))
