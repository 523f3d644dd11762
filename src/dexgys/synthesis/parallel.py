"""Human grasp synthesis over many objects in worker processes, one torch thread each.

Each object's grasps depend only on (object, seed, settings), so the result is the same for any number of
workers and any completion order; callers receive every object's records with its index in the input.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from dexgys.objects import load_object
from dexgys.synthesis.human import HumanGraspSynthesizer, SynthesisConfig
from dexgys.synthesis.intents import load_intents
from dexgys.synthesis.pipeline import human_records


@dataclass(frozen=True)
class ObjectSpec:
    """An object by id: in an OakInk-style folder, or procedural (`objects.object_id`) when root is None."""

    obj_id: str
    root: str | None = None
    category: str | None = None

    def load(self) -> Any:
        """The ObjectAsset (`dexgys.objects.load_object`)."""
        return load_object(self.obj_id, root=self.root, category=self.category or None)


_STATE: dict[str, Any] = {}


def _init(config: SynthesisConfig, intents: str | None, one_thread: bool = True) -> None:
    if one_thread:
        # One thread per worker process: on a small machine, threads of several processes only contend.
        torch.set_num_threads(1)
    _STATE["synth"] = HumanGraspSynthesizer(config)
    _STATE["library"] = None
    if intents is not None:
        _STATE["library"] = load_intents(Path(intents))


def _one(spec: ObjectSpec, grasps: int, seed: int) -> list[dict[str, Any]]:
    return human_records(_STATE["synth"], spec.load(), grasps, seed, library=_STATE["library"])


def synthesize_objects(
    specs: Sequence[ObjectSpec],
    grasps: int,
    seed: int = 0,
    config: SynthesisConfig | None = None,
    workers: int = 1,
    intents: str | Path | None = None,
    on_done: Callable[[int, list[dict[str, Any]]], None] | None = None,
) -> list[list[dict[str, Any]]]:
    """Up to `grasps` accepted human grasp records per object, in input order; `on_done(i, records)` as each ends."""
    cfg = config or SynthesisConfig()
    lib = str(intents) if intents is not None else None
    out: list[list[dict[str, Any]]] = [[] for _ in specs]
    done = on_done or (lambda i, recs: None)
    if workers <= 1 or len(specs) <= 1:
        _init(cfg, lib, one_thread=False)
        for i, spec in enumerate(specs):
            out[i] = _one(spec, grasps, seed)
            done(i, out[i])
        return out
    ctx = mp.get_context("spawn")  # fork after torch has threads is unsafe
    with ProcessPoolExecutor(
        max_workers=min(workers, len(specs)), mp_context=ctx, initializer=_init, initargs=(cfg, lib)
    ) as pool:
        pending = {pool.submit(_one, spec, grasps, seed): i for i, spec in enumerate(specs)}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                i = pending.pop(fut)
                out[i] = fut.result()
                done(i, out[i])
    return out
