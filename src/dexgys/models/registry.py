"""Model kinds: every network `dexgys train` can train, export and `Generator` can load, by name.

A training config's `[idgc] kind` picks the generator stage's network (default "idgc"; the baselines
"graspcvae", "grasptta", "scenediffuser", "dgtr", and "idgc_tta" for Table 2's IDGC + TTA) and `[qgc] kind` the
refiner stage's ("qgc", or "none" to train no refiner). Checkpoints and model folders record the kind.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import import_module
from typing import Any

from dexgys.errors import DexgysError
from dexgys.models._config import strict_from_dict
from dexgys.models.baselines.dgtr import GroupedTargets


class ModelKindError(DexgysError, ValueError):
    """A model kind that is not registered, or registered for another stage."""


@dataclass(frozen=True)
class ModelKind:
    """One registered network: where its class and config class live, and which stage it fills."""

    name: str
    stage: str  # "idgc" (the generator stage) or "qgc" (the refiner stage)
    module: str
    cls: str
    config_cls: str
    title: str  # how tables name it
    # Wraps the training (and validation) view of the data: (dataset, indices) -> dataset; "": a plain subset.
    dataset: str = ""
    # Fills config keys that depend on the training data: (table, wrapped training set) -> table.
    prepare: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def load(self, attr: str = "cls") -> Any:
        """The class (or config class with attr="config_cls", or a hook by its attribute name)."""
        mod = import_module(self.module)
        return getattr(mod, getattr(self, attr))

    def build(self, table: dict[str, Any], hand: Any, text_model_dir: str | None = None) -> Any:
        """An untrained network from its config table (unknown keys refused)."""
        cfg = strict_from_dict(self.load("config_cls"), dict(table))
        cls = self.load()
        return cls(cfg, hand) if self.stage == "qgc" else cls(cfg, hand, text_model_dir)


_B = "dexgys.models.baselines"
REGISTRY: dict[str, ModelKind] = {
    k.name: k
    for k in (
        ModelKind("idgc", "idgc", "dexgys.models.idgc", "IDGC", "IDGCConfig", "IDGC"),
        ModelKind("qgc", "qgc", "dexgys.models.qgc", "QGC", "QGCConfig", "QGC"),
        ModelKind("graspcvae", "idgc", f"{_B}.graspcvae", "GraspCVAE", "GraspCVAEConfig", "GraspCVAE"),
        ModelKind("grasptta", "idgc", f"{_B}.grasptta", "GraspTTA", "GraspTTAConfig", "GraspTTA"),
        ModelKind("idgc_tta", "idgc", f"{_B}.grasptta", "IDGCTTA", "IDGCTTAConfig", "IDGC + TTA"),
        ModelKind(
            "scenediffuser", "idgc", f"{_B}.scenediffuser", "SceneDiffuser", "SceneDiffuserConfig", "SceneDiffuser"
        ),
        ModelKind(
            "dgtr", "idgc", f"{_B}.dgtr", "DGTR", "DGTRConfig", "DGTR", dataset="grouped_targets", prepare="fill_groups"
        ),
    )
}
NONE = "none"  # `[qgc] kind = "none"`: no refiner


def kinds(stage: str | None = None) -> list[str]:
    """Registered kind names (of one stage when given)."""
    return sorted(k for k, v in REGISTRY.items() if stage is None or v.stage == stage)


def model_kind(name: str, stage: str | None = None) -> ModelKind:
    """The registered kind `name` (checked to fill `stage` when given)."""
    if name not in REGISTRY:
        raise ModelKindError(f"unknown model kind {name!r}; known: {', '.join(kinds(stage))}")
    k = REGISTRY[name]
    if stage is not None and k.stage != stage:
        raise ModelKindError(
            f"model kind {name!r} is a {k.stage} network, not a {stage} one; "
            f"the {stage} stage takes: {', '.join(kinds(stage))}"
        )
    return k


def dataset_view(kind: ModelKind) -> Callable[[Any, Sequence[int]], Any] | None:
    """The kind's own training view, (dataset, indices) -> dataset, or None when a plain subset serves."""
    # The plain subset belongs to the training package; models only name the views they need themselves.
    hooks: dict[str, Callable[[Any, Sequence[int]], Any]] = {"grouped_targets": _grouped_targets}
    return hooks[kind.dataset] if kind.dataset else None


def prepare_table(kind: ModelKind, table: dict[str, Any], train_set: Any, total_steps: int) -> dict[str, Any]:
    """The config table with the keys the kind derives from its training set and run length filled in."""
    hooks: dict[str, Callable[[dict[str, Any], Any, int], dict[str, Any]]] = {"fill_groups": _fill_groups}
    return hooks[kind.prepare](dict(table), train_set, total_steps) if kind.prepare else dict(table)


def _grouped_targets(base: Any, indices: Sequence[int]) -> Any:
    """DGTR's view: items with their (object, intent) group's target set."""
    # Local: the registry names every kind without importing their modules (torch and the text encoder).

    return GroupedTargets(base, indices)


def _fill_groups(table: dict[str, Any], train_set: Any, total_steps: int) -> dict[str, Any]:
    """DGTR's `groups` from its training view, and its phase steps from their shares of the run."""
    # One stored assignment per training target set (DGTR's static matching), and the phases as steps.
    table["groups"] = int(train_set.groups)
    for frac, key in (("static_fraction", "static_after"), ("pen_fraction", "pen_after")):
        if float(table.get(frac, 0.0)) > 0:
            table[key] = max(1, round(float(table[frac]) * total_steps))
    return table
