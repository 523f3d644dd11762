"""Contact settling of generated grasps: the dataset pipeline's last stage, run on a model's output.

A model's grasps come out a few millimetres to centimetres off the surface: fingers inside the object (the
simulator pushes it away) or hovering next to it (nothing holds it). `dexgys.synthesis.settle` puts a
retargeted grasp onto the surface the simulator collides with, with force-closure normals and a pull
towards the starting pose; the same optimisation, with fingers gathered from further away, finishes a
generated grasp. It needs the object's mesh (its parts and convex pieces), not only points. The paper has no
such stage; its effect on intent (CD) and success is measured in docs/grasping.md.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.config import with_overrides
from dexgys.language import ParsedGuidance, parse_guidance
from dexgys.metrics.intent import approach_of
from dexgys.synthesis.settle import ContactSettler, SettleConfig, settle_preset

# Presets (their files say why each value): dexgys/synthesis/settle_presets/generated*.toml.
BEFORE_ISSUE_31 = settle_preset("generated_before_issue_31")
GENERATED_SETTLE = settle_preset("generated")
# Faster still (about 0.7x the time of GENERATED_SETTLE): half the samples, re-read less often. Within the
# issue's time goals by estimate, but lower gravity6 success and named-contact share on the same queries
# (docs/benchmarks.md), so not the default; `--settle-set` takes these.
FAST_SETTLE_OVERRIDES = {
    "near_points": 256,
    "object_points": 2048,
    "part_points": 1024,
    "refresh_every": 10,
    "plane_every": 5,
}


def settle_config(overrides: Mapping[str, Any] | None = None) -> SettleConfig:
    """GENERATED_SETTLE with `overrides` (field name -> value; strings are parsed as the field's type)."""
    return with_overrides(GENERATED_SETTLE, overrides, what="settling setting")


class GraspSettler:
    """Settles batches of generated grasps of one hand; keeps the hand's collision cores between calls."""

    def __init__(self, hand: Any, config: SettleConfig | None = None) -> None:
        self.config = config or GENERATED_SETTLE
        self._settler = ContactSettler(hand, self.config)
        self.hand = hand

    @property
    def fingers(self) -> list[str]:
        """The fingers settling puts onto parts, in the order of `named`'s columns."""
        return list(self._settler.fingers)

    def __call__(
        self,
        poses: Tensor,
        asset: Any,
        seed: int = 0,
        batch_size: int = 64,
        return_energy: bool = False,
        named: Tensor | None = None,
    ) -> Any:
        """Settled poses [M, 6 + J] (the hand's dtype and device) for grasps `poses` [M, 6 + J] of `asset`.

        With `return_energy`, (poses, energy [M]): what settling left of its objective at each settled pose
        (`ContactSettler.settle`), the score `select_lowest` ranks candidates by. `named` [M, F]: per grasp
        the part index its sentence names for each of `fingers` (-1: none; `named_parts`), which settling
        puts that finger onto when the config's `named_threshold` > 0.
        """
        if poses.ndim != 2 or poses.shape[1] != 6 + self.hand.dof:
            raise ValueError(f"poses must be [M, {6 + self.hand.dof}], got {tuple(poses.shape)}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        poses = poses.detach().to(self.hand.device, self.hand.dtype)
        if len(poses) == 0:
            return (poses.clone(), poses.new_zeros(0)) if return_energy else poses.clone()
        # Settling optimises the pose: gradients are needed even when the caller generates under no_grad.
        with torch.enable_grad():
            chunks = named.split(batch_size) if named is not None else [None] * len(poses.split(batch_size))
            parts = [
                self._settler.settle(chunk, asset, seed=seed, return_energy=return_energy, named=want)
                for chunk, want in zip(poses.split(batch_size), chunks)
            ]
        if not return_energy:
            return torch.cat(parts)
        return torch.cat([p for p, _ in parts]), torch.cat([e for _, e in parts])


def named_parts(fingers: Sequence[str], sentences: Sequence[str], asset: Any) -> Tensor:
    """Per sentence [S, F]: the index into `asset.part_names` of the part it names for each finger (-1: none).

    The sentence is read by `dexgys.language.parse_guidance` (the words a user wrote; nothing from a dataset);
    a finger named on two parts keeps the first.
    """
    out = torch.full((len(sentences), len(fingers)), -1, dtype=torch.long)
    for i, text in enumerate(sentences):
        for part, named in _read(text, asset).mentions:
            if part not in asset.part_names:
                continue
            for finger in named:
                if finger in fingers and out[i, list(fingers).index(finger)] < 0:
                    out[i, list(fingers).index(finger)] = asset.part_names.index(part)
    return out


SELECTIONS = ("energy", "intent")  # how candidates are ranked (`Generator.generate(selection=)`)
# Chosen on 20 held-out training-object queries x 16 (docs/grasping.md, "Named settling and intent selection"):
# where the sentence states an approach, 60.4 -> 78.1 % of the kept grasps come from it, for dgb-fc 35.0 -> 33.8 %
# and dexgys-gravity6 68.1 -> 65.0 % (with named settling in both).
DEFAULT_SELECTION = "intent"
INTENT_RANK = 1e6  # added to the energy of a grasp that misses its sentence's approach: it ranks after every other


def stated_approaches(sentences: Sequence[str], asset: Any) -> list[str | None]:
    """Per sentence, the approach it states ("above", "below", "side"; None: none), as `parse_guidance` reads it."""
    return [_read(t, asset).approach for t in sentences]


@functools.lru_cache(maxsize=1024)
def _parse(text: str, part_names: tuple[str, ...], category: str | None) -> ParsedGuidance:
    return parse_guidance(text, part_names, category)


def _read(text: str, asset: Any) -> ParsedGuidance:
    """`parse_guidance` of `text` for `asset`'s parts, read once per (sentence, parts, category): settling and
    selection both read each sentence of a call, and an evaluation reads a query's sentence again."""
    return _parse(text, tuple(asset.part_names), getattr(asset, "category", None))


def intent_rank(energy: Tensor, hand: Any, poses: Tensor, approaches: Sequence[str | None]) -> Tensor:
    """Selection keys [M] (float64): the settling energy, plus INTENT_RANK where the grasp does not come from the
    approach its sentence states (`approaches`, one per grasp; None: any approach is right)."""
    if len(approaches) != len(poses) or len(energy) != len(poses):
        raise ValueError(f"one energy and approach per grasp: {len(energy)}, {len(approaches)}, {len(poses)}")
    comes = approach_of(hand, poses)
    miss = torch.tensor([a is not None and c != a for a, c in zip(approaches, comes)], dtype=torch.float64)
    return energy.double().cpu() + INTENT_RANK * miss


def select_lowest(energy: Tensor, groups: int, keep: int) -> Tensor:
    """Indices [groups * keep] of the `keep` lowest energies in each of `groups` equal consecutive blocks.

    Each block's picks come lowest first; ties keep the sampling order, so the choice is deterministic.
    """
    if energy.ndim != 1 or groups < 1 or len(energy) % groups:
        raise ValueError(
            f"energy must be [groups * candidates] with groups >= 1, got {tuple(energy.shape)} for {groups} groups"
        )
    per = len(energy) // groups
    if not 1 <= keep <= per:
        raise ValueError(f"keep must be between 1 and the {per} candidates per group, got {keep}")
    order = torch.argsort(energy.reshape(groups, per).cpu(), dim=1, stable=True)[:, :keep]
    return (order + torch.arange(groups)[:, None] * per).reshape(-1)


_SETTLERS: dict[tuple[str, tuple[tuple[str, str], ...]], GraspSettler] = {}


@dataclass(frozen=True)
class SettleStep:
    """Settling as a picklable step before a simulated test (`dexgys.sim.runner.evaluate_tasks(prepare=...)`).

    `overrides` are `settle_config`'s (field, value) pairs; `seed` fixes the object samples settling uses.
    """

    overrides: tuple[tuple[str, str], ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        settle_config(dict(self.overrides))  # a bad setting fails where the step is made, not in a worker

    def __call__(self, hand: Any, asset: Any, poses: np.ndarray) -> np.ndarray:
        """Settled poses [M, 6 + J] (float64) of grasps `poses` [M, 6 + J] of `asset`."""
        key = (hand.name, self.overrides)
        # One settler per worker and hand: building the hand's collision cores costs about a second.
        if key not in _SETTLERS or _SETTLERS[key].hand is not hand:
            _SETTLERS[key] = GraspSettler(hand, settle_config(dict(self.overrides)))
        x = torch.as_tensor(np.asarray(poses, dtype=float), dtype=hand.dtype, device=hand.device)
        return _SETTLERS[key](x, asset, seed=self.seed).double().cpu().numpy()
