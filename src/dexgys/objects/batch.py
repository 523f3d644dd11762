"""The objects a batch of grasps names, checked and made ready before any simulation.

`check_objects` loads and checks every object of a shape folder a batch needs, one at a time (an object that is
missing, broken or in the wrong units is refused, with the reason); `decompose_new` computes the CoACD pieces of
those that have none in the disk cache yet, in worker processes when asked. A refusal refuses that object only:
the batch goes on with the others.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, NamedTuple

from dexgys.objects.asset import ObjectAsset
from dexgys.objects.decompose import is_cached
from dexgys.objects.errors import ObjectError
from dexgys.objects.loaders import check_units, load_object, read_meta

Progress = Callable[[int], None]  # called with the number of objects just finished (tqdm's `update`)


class Refusal(NamedTuple):
    """Why an object cannot be used: `missing` (it or its mesh is not there) or broken, and the message."""

    missing: bool
    why: str


class ObjectChecks(NamedTuple):
    """What `check_objects` found, by object id."""

    assets: dict[str, ObjectAsset]  # the usable objects, when they were kept (else empty)
    refused: dict[str, Refusal]
    info: dict[str, tuple[str, list[str]]]  # usable ones: (size line, repairs loading made)
    new: list[str]  # usable ids whose CoACD pieces are not cached yet


def load_checked(objects_dir: str | Path, obj_id: str, repair: str = "auto") -> ObjectAsset:
    """One object of a shape folder, loaded with `repair` and unit-checked against its category (ObjectError)."""
    asset = load_object(obj_id, root=objects_dir, repair=repair)
    check_units(asset.mesh, f"object {obj_id} ({asset.source})", asset.category)
    return asset


def _check_one(
    objects_dir: Path, oid: str, listed: dict[str, Any], names: set[str], repair: str
) -> ObjectAsset | Refusal:
    """One object loaded and checked, or why it is refused."""
    if oid not in listed and oid not in names:
        return Refusal(True, f"object {oid!r} is not in {objects_dir} (its metaV2/ lists {len(listed)} objects)")
    try:
        return load_checked(objects_dir, oid, repair)
    except ObjectError as exc:
        return Refusal("no .obj/.ply mesh" in str(exc), str(exc))
    except Exception as exc:  # a mesh no reader survives: the object is refused, the batch goes on
        return Refusal(False, f"object {oid!r}: cannot be loaded ({type(exc).__name__}: {exc})")


def check_objects(
    objects_dir: Path, wanted: list[str], repair: str, keep: bool, progress: Progress | None = None
) -> ObjectChecks:
    """Load and check every object of `wanted` (ids or names in the shape folder), one at a time.

    With `keep` the usable assets are returned; without, no mesh stays in memory (the simulation's workers load
    their own objects, the same way). `progress(1)` is called after each object.
    """
    meta = read_meta(objects_dir)
    names = {rec["name"] for rec, _ in meta.values()}
    found = ObjectChecks({}, {}, {}, [])
    for oid in wanted:
        got = _check_one(objects_dir, oid, meta, names, repair)
        if isinstance(got, Refusal):
            found.refused[oid] = got
        else:
            found.info[oid] = (got.size_line(), list(got.repairs))
            if not is_cached(got.mesh):
                found.new.append(oid)
            if keep:
                found.assets[oid] = got
        if progress is not None:
            progress(1)
    return found


def _decompose_one(objects_dir: str, oid: str, repair: str) -> None:
    """Load one object and compute its CoACD pieces into the disk cache (a worker's job: nothing comes back)."""
    load_object(oid, root=objects_dir, repair=repair).convex_parts()


def _failed(oid: str, exc: Exception) -> Refusal:
    return Refusal(False, f"object {oid!r}: convex decomposition failed ({type(exc).__name__}: {exc})")


def decompose_new(
    objects_dir: Path,
    todo: list[str],
    repair: str,
    workers: int,
    assets: dict[str, ObjectAsset],
    progress: Progress | None = None,
) -> dict[str, Refusal]:
    """Compute (and cache) the CoACD pieces of the objects `todo`; returns those CoACD failed on, as refusals.

    An object in `assets` is decomposed there; the others are loaded again (in `workers` processes when more
    than one). A failed object is dropped from `assets`. `progress(1)` is called after each object.
    """
    refused: dict[str, Refusal] = {}
    tick = progress if progress is not None else (lambda _n: None)
    if workers <= 1 or len(todo) <= 1:
        for oid in todo:
            try:
                if oid in assets:
                    assets[oid].convex_parts()
                else:
                    _decompose_one(str(objects_dir), oid, repair)
            except Exception as exc:  # CoACD failing on one object refuses that object only
                refused[oid] = _failed(oid, exc)
            tick(1)
    else:
        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
            jobs = {pool.submit(_decompose_one, str(objects_dir), oid, repair): oid for oid in todo}
            for fut in as_completed(jobs):
                try:
                    fut.result()
                except Exception as exc:
                    refused[jobs[fut]] = _failed(jobs[fut], exc)
                tick(1)
    for oid in refused:
        assets.pop(oid, None)
    return refused
