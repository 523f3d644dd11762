"""A trained model on a dataset split: IDGC alone against IDGC + QGC, with the paper's metrics.

For every (object, intent, guidance) of the split, `n` grasps are generated and scored against the target
group of that query (the official grouping: same obj_id and action_id; or the paper's, which adds the contact
parts). Per grasp: CD (hand chamfer to the nearest target), Con. (contact-map distance to the nearest target),
max penetration, Q1 and the simulated success; per query: the diversity of its `n` grasps. The coarse grasps
of IDGC and the refined ones of QGC come from the same samples, so the two rows differ only by QGC. With
`settle`, a third row scores the refined grasps after contact settling (`dexgys.inference.contact`). With
`candidates` K, K grasps are drawn per query: the rows above score the first `n` of them, and a selection row
the `n` of the K with the lowest settling energy (`Generator.generate(candidates=K)`'s choice).
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.data.dataset import DexGYSDataset
from dexgys.inference.contact import (
    DEFAULT_SELECTION,
    SELECTIONS,
    intent_rank,
    select_lowest,
    settle_config,
    stated_approaches,
)
from dexgys.inference.generator import InferenceError, check_candidates
from dexgys.inference.intent_eval import intent_scores, query_intent, swap_test
from dexgys.inference.query_log import QueryLog, QueryLogError
from dexgys.metrics import contact_distance, contact_map, diversity_std, grasp_q1, hand_chamfer, max_penetration
from dexgys.metrics.features import Table1Features
from dexgys.models.registry import REGISTRY
from dexgys.objects.views import random_camera, single_view_points
from dexgys.sim.protocols import PROTOCOLS
from dexgys.sim.relax import DEFAULT_ROUNDS, relax_grasps
from dexgys.sim.runner import GraspTask, evaluate_tasks

STAGES = ("idgc", "idgc+qgc")
SETTLED = "idgc+qgc+settle"
SELECTED = "idgc+qgc+settle+select"
RELAXED = "idgc+qgc+settle+relax"
SELECTED_RELAXED = "idgc+qgc+settle+select+relax"
STAGE_NAMES = {
    "idgc": "IDGC",
    "idgc+qgc": "IDGC + QGC",
    SETTLED: "IDGC + QGC + settling",
    SELECTED: "IDGC + QGC + settling + selection",
    RELAXED: "IDGC + QGC + settling + sim relaxation",
    SELECTED_RELAXED: "IDGC + QGC + settling + selection + sim relaxation",
}


@dataclass
class EvalConfig:
    """What to generate and how to score it."""

    n: int = 8  # grasps per query (the paper's 8 samples per object and guidance)
    sampler: str = "ddim"
    steps: int | None = None  # None: the model's default for the sampler
    eta: float | None = None  # DDIM's noise (0: deterministic); None: the model's default
    protocols: tuple[str, ...] = ("dgb-fc",)  # simulated success tests (dexgys.sim); the first is "success"
    grouping: str = "official"  # target groups: "official" or "paper"
    seed: int = 0
    max_queries: int | None = None  # evaluate this many queries, evenly spaced over the sorted list
    hand_points: int = 1024  # hand surface samples for CD and contact maps
    object_points: int = 2048  # object samples for contact maps
    workers: int = 1  # simulation processes
    simulate: bool = True
    sim_stages: tuple[str, ...] | None = None  # simulate only these rows (None: every row); simulation dominates
    # the run's time, so a comparison can simulate the rows it reports and still score every row's geometry
    refine_step: float | None = None  # QGC residual scale (Generator.generate's; None: the model's)
    settle: bool = False  # also score the refined grasps after contact settling
    settle_overrides: dict[str, Any] | None = None  # changes to GENERATED_SETTLE (dexgys.inference.contact)
    relax: bool = False  # also score the settled grasps after simulated relaxation (dexgys.sim.relax)
    relax_rounds: int | None = None  # relaxations after the first closing (None: dexgys.sim.relax.DEFAULT_ROUNDS)
    candidates: int | None = None  # grasps drawn per query for the selection row (None: no selection)
    selection: str = DEFAULT_SELECTION  # how the selection row ranks candidates (Generator.generate's `selection`)
    guidance_scale: float | None = None  # classifier-free guidance (None: the model's default)
    swap: bool = True  # the swap test: the query's sentence against another of the same object
    swap_queries: int | None = None  # swap pairs at most (None: every query that has a partner)
    features: bool = True  # FID (dexgys CNN) and P-FID (dexgys PointNet) against the queries' targets
    observation: str = "full"  # "full": the model sees points of the whole surface; "partial": the single
    # view of a camera at a seeded random place (dexgys.objects.views); success is simulated on the whole object


OBSERVATIONS = ("full", "partial")


def _single_view(obj: Any, gen: Any, seed: int, k: int) -> np.ndarray:
    """What one depth camera sees of `obj` for query k: its visible surface from a seeded random camera (exact
    visibility by ray casting)."""
    rng = np.random.default_rng([seed, k, 32])
    return single_view_points(obj, random_camera(obj, rng), gen.n_points, seed=rng, method="rays")


def queries(ds: Any, grouping: str = "official") -> list[tuple[int, str, list[int]]]:
    """(first record index, guidance, target indices) of every distinct query of a DexGYSDataset, sorted."""
    out = []
    for _, idx in ds.target_groups(grouping).items():
        first: dict[str, int] = {}
        for i in idx:
            first.setdefault(ds.records[i].guidance, i)
        out += [(i, text, list(idx)) for text, i in first.items()]
    out.sort(key=lambda q: (ds.records[q[0]].obj_id, ds.records[q[0]].action_id, q[1]))
    return out


def subsample(items: list, m: int | None) -> list:
    """m items evenly spaced over the list (all of them when m is None or not smaller), in order."""
    if m is None or m >= len(items):
        return list(items)
    return [items[i * len(items) // m] for i in range(m)]


def _nearest_target(pred: Tensor, targets: Tensor, fn: Callable[[Tensor, Tensor], Tensor]) -> Tensor:
    """Per prediction [n, ...] the smallest fn over targets [T, ...]: [n]."""
    n, t = pred.shape[0], targets.shape[0]
    a = pred[:, None].expand(n, t, *pred.shape[1:]).reshape(n * t, *pred.shape[1:])
    b = targets[None].expand(n, t, *targets.shape[1:]).reshape(n * t, *targets.shape[1:])
    return fn(a, b).reshape(n, t).min(1).values


# Settings that only change how the run is carried out, not what a query's row holds.
_RESUMABLE = ("workers", "simulate", "sim_stages", "protocols", "swap", "swap_queries", "features")
_ROW_FORMAT = 2  # query-log rows: 2 adds the intent scores (named contacts, approach)


def _weights_digest(gen: Any) -> str:
    """SHA-256 of the generator's parameters and buffers (names, dtypes, shapes, values): which model ran."""
    h = hashlib.sha256()
    for part, net in (("idgc", gen.idgc), ("qgc", gen.qgc)):
        if net is None:
            continue
        for name, t in sorted(net.state_dict().items()):
            t = t.detach().cpu().contiguous()
            h.update(f"{part}.{name}:{t.dtype}:{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _selection_stages(hand: Any, obj: Any, res: Any, cfg: EvalConfig) -> tuple[Tensor, ...]:
    """Per active stage the grasps of one query drawn with candidates: the first n, then the selected n."""
    n = cfg.n
    assert res.unsettled is not None and res.settle_energy is not None
    key = res.settle_energy
    if cfg.selection == "intent":
        key = intent_rank(key, hand, res.poses, stated_approaches([res.guidance[0]], obj) * len(res.poses))
    picked = res.poses[select_lowest(key, 1, n)]
    out: tuple[Tensor, ...] = (res.coarse[:n], res.unsettled[:n], res.poses[:n], picked)
    if cfg.relax:
        rounds = DEFAULT_ROUNDS if cfg.relax_rounds is None else cfg.relax_rounds
        relaxed, _ = relax_grasps(hand, obj, picked.double().numpy(), rounds=rounds)
        out += (torch.as_tensor(relaxed, dtype=picked.dtype),)
    return out


def evaluate_model(
    gen: Any,
    root: str | Path,
    split: str = "test",
    objects: str | Path | None = None,
    cfg: EvalConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
    sim_progress: Callable[[int, int], None] | None = None,
    checkpoint: str | Path | None = None,
    pool: Any | None = None,
) -> dict[str, Any]:
    """Scores of `gen` (a dexgys Generator) on a split: {"config", "queries", "grasps", "stages": {stage: {...}}}.

    `split` is "test", "train", "val" (a file of the dataset) or "heldout": the records of the training file
    whose objects the model held out for validation (`Generator.held_out_objects`).

    With simulation, "failures" holds per stage and protocol the fraction of grasps failing for each reason.

    `progress(done, total)` follows the queries, `sim_progress(done, total)` the simulations after them.

    `checkpoint`: a file (`dexgys.inference.query_log`) that keeps every finished query; a run stopped during
    the queries and started again with the same file, settings, data and weights continues after the last
    one it finished and scores what an uninterrupted run does. The simulations, after the queries, rerun.

    `pool`: a `dexgys.cluster.RayPool`; the queries and the simulations run as its tasks (the swap test here),
    with the scores of a local run.
    """
    cfg, settle_cfg = _checked_config(cfg or EvalConfig())
    ds, all_qs, qs = _split_queries(gen, root, split, objects, cfg)
    active, refine = _active_stages(gen, cfg)
    absent = [s for s in cfg.sim_stages or () if s not in active]
    if absent:
        raise InferenceError(f"sim_stages {absent!r}: this run scores only the rows {list(active)!r}")
    threads = torch.get_num_threads()  # of the generation: poses are bit-reproducible for one count only
    log = None
    if checkpoint is not None:
        key = {
            "config": {k: v for k, v in asdict(cfg).items() if k not in _RESUMABLE},
            "rows": _ROW_FORMAT,
            "split": split,
            "root": str(root),
            "objects": None if objects is None else str(objects),
            "model": _weights_digest(gen),
            "torch_threads": threads,
            "queries": [[ds.records[first].obj_id, text] for first, text, _ in qs],
        }
        try:
            log = QueryLog(checkpoint, key)
        except QueryLogError as exc:
            raise InferenceError(str(exc)) from None
    rows = _Rows(active, log)
    assets = _score_queries(gen, ds, qs, cfg, settle_cfg, active, rows, progress, pool)
    features = _Table1Targets(gen.hand, ds, qs, assets) if cfg.features else None
    stages, failures = _stage_scores(gen.hand, assets, cfg, active, rows, features, sim_progress, pool)
    # Poses are bit-reproducible for one torch thread count only (summation order): a borderline verdict can
    # flip between runs with different counts, so the count is part of the record.
    kind = getattr(gen, "kind", "idgc")
    out = {
        "config": asdict(cfg),
        "split": split,
        "root": str(root),
        "queries": len(qs),
        **({"model_kind": kind} if kind != "idgc" else {}),
        "grasps": len(qs) * cfg.n,
        "sampling": rows.sampling,
        "torch_threads": threads,
        "stages": stages,
    }
    if cfg.swap:
        out["swap"] = _swap_scores(gen, ds, qs, all_qs, cfg, refine)
    if failures:
        out["failures"] = failures  # {stage: {protocol: {reason: fraction of all grasps}}}
    if features is not None:
        out["feature_nets"] = features.table1.weights_id  # FID / P-FID compare only among runs with the same networks
    return out


# ----- the pieces of `evaluate_model` --------------------------------------------------------------------------
def _checked_config(cfg: EvalConfig) -> tuple[EvalConfig, Any]:
    """(cfg with the relaxation rounds filled in, the SettleConfig or None); InferenceError for a bad setting."""
    if cfg.grouping not in ("official", "paper"):
        raise InferenceError(f"grouping must be 'official' or 'paper', got {cfg.grouping!r}")
    bad = [p for p in cfg.protocols if p not in PROTOCOLS]
    if bad or not cfg.protocols:
        raise InferenceError(f"protocols must be among {list(PROTOCOLS)}, got {list(cfg.protocols)!r}")
    if cfg.settle_overrides and not cfg.settle:
        raise InferenceError("settle_overrides are given but settle is off")
    if cfg.relax and not cfg.settle:
        raise InferenceError("relax scores the settled grasps: it needs settle on")
    check_candidates(cfg.candidates, cfg.n, cfg.settle)
    if cfg.selection not in SELECTIONS:
        raise InferenceError(f"selection must be one of {list(SELECTIONS)}, got {cfg.selection!r}")
    if cfg.sim_stages is not None:
        unknown = [s for s in cfg.sim_stages if s not in STAGE_NAMES]
        if unknown or not cfg.sim_stages:
            raise InferenceError(f"sim_stages must be among {list(STAGE_NAMES)}, got {list(cfg.sim_stages)!r}")
        if not cfg.simulate:
            raise InferenceError("sim_stages chooses the rows to simulate, but simulate is off")
    if cfg.relax and cfg.relax_rounds is None:
        cfg = replace(cfg, relax_rounds=DEFAULT_ROUNDS)  # the scores record the rounds that were run
    settle_cfg = None
    if cfg.settle:
        try:
            settle_cfg = settle_config(cfg.settle_overrides)
        except ValueError as exc:
            raise InferenceError(str(exc)) from None
    return cfg, settle_cfg


Query = tuple[int, str, list[int]]  # (first record index, guidance, target record indices)


def _split_queries(
    gen: Any, root: str | Path, split: str, objects: str | Path | None, cfg: EvalConfig
) -> tuple[Any, list[Query], list[Query]]:
    """(the dataset, every query of the split, the queries to score: `max_queries` of them)."""
    hand = gen.hand
    if split == "heldout":
        # The training file's objects that were held out for validation: a split to tune inference settings on
        # without reading the test split.
        held = set(gen.held_out_objects())
        if not held:
            raise InferenceError("split 'heldout': this model records no held-out training objects")
        ds = DexGYSDataset(root, "train", objects=objects, hand=hand.name)
        qs = [q for q in queries(ds, cfg.grouping) if ds.records[q[0]].obj_id in held]
    else:
        ds = DexGYSDataset(root, split, objects=objects, hand=hand.name)
        qs = queries(ds, cfg.grouping)
    all_qs = qs  # the swap test's partners come from every query of the split
    qs = subsample(qs, cfg.max_queries)
    if not qs:
        raise InferenceError(f"{ds.path}: no records to evaluate")
    return ds, all_qs, qs


def _active_stages(gen: Any, cfg: EvalConfig) -> tuple[tuple[str, ...], bool]:
    """(the rows the run scores, whether the model refines with a QGC)."""
    select = cfg.candidates is not None
    refine = gen.qgc is not None  # a generator alone (a baseline without the plug-in QGC) has the first row only
    if not refine and (cfg.settle or select):
        raise InferenceError("settling and selection rows score QGC's grasps: this model has no QGC")
    active = (
        (STAGES if refine else STAGES[:1])
        + ((SETTLED,) if cfg.settle else ())
        + ((SELECTED,) if select else ())
        + (((SELECTED_RELAXED if select else RELAXED),) if cfg.relax else ())
    )
    return active, refine


class _Rows:
    """The scored queries' rows, added up per stage (and logged when the run can resume), in query order."""

    def __init__(self, active: tuple[str, ...], log: QueryLog | None) -> None:
        self.active = active
        self.log = log
        self.per: dict[str, dict[str, list[float]]] = {
            s: {"cd_cm2": [], "con": [], "pen_cm": [], "q1": [], "named_share": [], "named_all": [], "approach_ok": []}
            for s in active
        }
        self.div: dict[str, dict[str, list[float]]] = {
            s: {"translation_cm": [], "rotation_deg": [], "joints_deg": []} for s in active
        }
        self.tasks: dict[str, list[GraspTask]] = {s: [] for s in active}
        # The sampling settings of the run: the first scored query's.
        self.sampling = log.rows[0]["sampling"] if log is not None and log.rows else None

    def absorb(self, row: dict[str, Any], obj_id: str) -> None:
        """Add one query's row (per-grasp metrics, diversity, poses to simulate)."""
        for stage in self.active:
            for m, v in row["per"][stage].items():
                self.per[stage][m] += v
            for m, v in row["div"][stage].items():
                self.div[stage][m].append(v)
            base = len(self.tasks[stage])
            self.tasks[stage] += [GraspTask(base + j, obj_id, p) for j, p in enumerate(row["poses"][stage])]

    def keep(self, row: dict[str, Any], used: dict[str, Any], obj_id: str) -> None:
        """Log and add up one newly scored query whose generation used the sampling settings `used`."""
        self.sampling = self.sampling if self.sampling is not None else used
        if row["query"] == 0:
            row["sampling"] = self.sampling
        if self.log is not None:
            self.log.append(row)
        self.absorb(row, obj_id)


def _score_queries(
    gen: Any,
    ds: Any,
    qs: list[Query],
    cfg: EvalConfig,
    settle_cfg: Any,
    active: tuple[str, ...],
    rows: _Rows,
    progress: Callable[[int, int], None] | None,
    pool: Any | None,
) -> dict[str, Any]:
    """Score every query into `rows` (taking the logged rows of a stopped run as they are); returns the objects
    by obj_id (their distance fields released: the simulation needs only the meshes)."""
    log = rows.log
    assets: dict[str, Any] = {}
    prev = None
    jobs: list[tuple[int, Any, tuple[Any, ...]]] = []  # queries still to score: (k, obj_id, score_query's args)
    for k, (first, text, idx) in enumerate(qs):
        rec = ds.records[first]
        obj = ds.object(rec.obj_id)
        if prev is not None and prev is not obj:
            # Queries come sorted by object: the previous one's distance field is done with, and 100 of them
            # would hold gigabytes until the simulation, which only needs the meshes.
            prev.release()
        assets[rec.obj_id] = prev = obj
        if log is not None and k < len(log.rows):
            rows.absorb(log.rows[k], rec.obj_id)  # finished before the run was stopped
            if progress:
                progress(k + 1, len(qs))
            continue
        # What the model sees: the object, or one seeded camera's view of it (success is still the whole object's).
        seen = obj if cfg.observation == "full" else _single_view(obj, gen, cfg.seed, k)
        args = (
            obj,
            seen,
            k,
            text,
            [ds.records[i].dex_grasp for i in idx],
            query_intent(ds, first),
            cfg,
            settle_cfg,
            active,
        )
        if pool is not None:
            jobs.append((k, rec.obj_id, args))
            continue
        row, used = score_query(gen, *args)
        rows.keep(row, used, rec.obj_id)
        if progress:
            progress(k + 1, len(qs))
    if pool is not None and jobs:
        _score_on_pool(gen, jobs, rows, pool, progress, len(qs))
    if prev is not None:
        prev.release()
    return assets


def _score_on_pool(
    gen: Any,
    jobs: list[tuple[int, Any, tuple[Any, ...]]],
    rows: _Rows,
    pool: Any,
    progress: Callable[[int, int], None] | None,
    total: int,
) -> None:
    """Score the queries of `jobs` as the pool's tasks into `rows`."""
    # Rows arrive in any order; the log and the sums take them in query order, as a local run does.
    gen_ref = pool.put(gen)
    ready: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
    nxt = 0
    for i, result in pool.map_unordered(score_query, [(gen_ref, *args) for _, _, args in jobs]):
        ready[i] = result
        while nxt in ready:
            row, used = ready.pop(nxt)
            rows.keep(row, used, jobs[nxt][1])
            nxt += 1
            if progress:
                progress(jobs[nxt - 1][0] + 1, total)


class _Table1Targets:
    """The Frechet distances of Table 1, with this project's own feature networks (dexgys.metrics.features):
    every stage's grasps against the targets of the same queries."""

    def __init__(self, hand: Any, ds: Any, qs: list[Query], assets: dict[str, Any]) -> None:
        self.table1 = Table1Features(hand)
        self.hand = hand
        self.target_idx = sorted({i for _, _, idx in qs for i in idx})
        self.target_poses = torch.tensor([ds.records[i].dex_grasp for i in self.target_idx], dtype=hand.dtype)
        self.target_objs = [assets[ds.records[i].obj_id] for i in self.target_idx]

    def distances(self, tasks: list[GraspTask], assets: dict[str, Any]) -> dict[str, Any]:
        """FID and P-FID of the grasps of `tasks` (None when there are fewer than two on either side)."""
        if len(self.target_idx) >= 2 and len(tasks) >= 2:  # a covariance needs two feature vectors
            poses = torch.tensor([t.pose for t in tasks], dtype=self.hand.dtype)
            return self.table1.distances(poses, [assets[t.obj_id] for t in tasks], self.target_poses, self.target_objs)
        return {"fid_dexgys": None, "pfid_dexgys": None}


def _stage_scores(
    hand: Any,
    assets: dict[str, Any],
    cfg: EvalConfig,
    active: tuple[str, ...],
    rows: _Rows,
    features: _Table1Targets | None,
    sim_progress: Callable[[int, int], None] | None,
    pool: Any | None,
) -> tuple[dict[str, dict[str, float | None]], dict[str, dict[str, dict[str, float]]]]:
    """(every stage's row of scores, the fractions of failing grasps by stage, protocol and reason)."""
    stages: dict[str, dict[str, float | None]] = {}
    protocols = list(dict.fromkeys(cfg.protocols))
    simulated = [s for s in active if cfg.sim_stages is None or s in cfg.sim_stages]
    sim_total, sim_done = sum(len(rows.tasks[s]) for s in simulated) * len(protocols), 0

    def sim_step(k: int) -> None:
        nonlocal sim_done
        sim_done += k
        if sim_progress:
            sim_progress(sim_done, sim_total)

    failures: dict[str, dict[str, dict[str, float]]] = {}
    for stage in active:
        row = {m: (float(np.mean(v)) if v else None) for m, v in rows.per[stage].items()}
        if features is not None:
            row.update(features.distances(rows.tasks[stage], assets))
        row.update({f"div_{m}": float(np.mean(v)) for m, v in rows.div[stage].items()})
        if cfg.simulate and (cfg.sim_stages is None or stage in cfg.sim_stages):
            for protocol in protocols:
                sims = evaluate_tasks(
                    hand.name,
                    rows.tasks[stage],
                    assets,
                    protocol=protocol,
                    workers=cfg.workers,
                    metrics=False,
                    progress=sim_step,
                    pool=pool,
                )
                row[f"success_{protocol}"] = float(np.mean([bool(r["success"]) for r in sims]))
                if protocol == protocols[0]:
                    # The deepest hand-into-object contact MuJoCo finds at the grasp (not bounded by a part's
                    # half thickness, as Pen. is).
                    depths = [r["sim_penetration"] for r in sims if r.get("sim_penetration") is not None]
                    row["depth_cm"] = 100 * float(np.mean(depths)) if depths else None
                # Why grasps fail (penetration, no contact, slip, unstable) says what a model lacks.
                reasons = Counter(str(r["failure_reason"]) for r in sims if not r["success"])
                failures.setdefault(stage, {})[protocol] = {k: v / len(sims) for k, v in reasons.most_common()}
            row["success"] = row[f"success_{cfg.protocols[0]}"]
        stages[stage] = row
    return stages, failures


def _swap_scores(
    gen: Any, ds: Any, qs: list[Query], all_qs: list[Query], cfg: EvalConfig, refine: bool
) -> dict[str, Any]:
    """The swap test (dexgys.inference.intent_eval) on `swap_queries` of the scored queries."""
    hand = gen.hand
    pairs = subsample(qs, cfg.swap_queries)
    kw = {
        "sampler": cfg.sampler,
        "steps": cfg.steps,
        "eta": cfg.eta,
        "refine_step": cfg.refine_step,
        "guidance_scale": cfg.guidance_scale,
        **({} if refine else {"refine": False}),
    }

    def chamfer(poses: Tensor, targets: Tensor) -> Tensor:
        a, b = hand.surface_points(poses, n=cfg.hand_points), hand.surface_points(targets, n=cfg.hand_points)
        return _nearest_target(a, b, lambda x, y: hand_chamfer(x, y, reduction="mean")) * 1e4

    def contact_gap(poses: Tensor, targets: Tensor, obj: Any) -> Tensor:
        pts, _, _ = obj.sample_points(cfg.object_points, 0)
        op = torch.as_tensor(np.asarray(pts), dtype=hand.dtype)
        ma = contact_map(op[None].expand(len(poses), -1, -1), hand.surface_points(poses, n=cfg.hand_points))
        mb = contact_map(op[None].expand(len(targets), -1, -1), hand.surface_points(targets, n=cfg.hand_points))
        return _nearest_target(ma, mb, lambda x, y: contact_distance(x, y, reduction="mean"))

    with torch.no_grad():
        swap = swap_test(gen, ds, pairs, cfg.n, cfg.seed, kw, chamfer, contact_gap, among=all_qs)
    swap.pop("rows", None)
    return swap


def score_query(
    gen: Any,
    obj: Any,
    seen: Any,
    k: int,
    text: str,
    targets: list[list[float]],
    intent: Any,
    cfg: EvalConfig,
    settle_cfg: Any,
    active: tuple[str, ...],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One query's row (per-grasp metrics, diversity and poses of every active stage) and its sampling settings.

    `seen` is what the model is given (`obj`, or a single-view cloud of it); the metrics use `obj`.
    """
    hand = gen.hand
    select = cfg.candidates is not None
    res = gen.generate(
        seen,
        text,
        n=cfg.candidates if select else cfg.n,
        seed=cfg.seed + k,
        sampler=cfg.sampler,
        steps=cfg.steps,
        eta=cfg.eta,
        refine_step=cfg.refine_step,
        settle=cfg.settle,
        settle_config=settle_cfg,
        relax=cfg.relax and not select,
        relax_rounds=cfg.relax_rounds,
        guidance_scale=cfg.guidance_scale,
        refine=gen.qgc is not None,
    )
    # What the model's defaults resolved to (cfg keeps None for "the model's"): the record of the run.
    sampling = {key: res.extra[key] for key in ("sampler", "steps", "eta", "refine_step", "guidance_scale")}
    if select:
        stage_poses = _selection_stages(hand, obj, res, cfg)
    else:
        # Each stage's grasps are the input of the next one; the last active stage's are res.poses.
        chain = (res.coarse, res.unsettled, res.unrelaxed)
        stage_poses = (*chain[: len(active) - 1], res.poses)
    row: dict[str, Any] = {"query": k, "per": {}, "div": {}, "poses": {}}
    with torch.no_grad():
        target = torch.tensor(targets, dtype=hand.dtype)
        t_pts = hand.surface_points(target, n=cfg.hand_points)
        pts, _, _ = obj.sample_points(cfg.object_points, 0)
        op = torch.as_tensor(np.asarray(pts), dtype=hand.dtype)
        t_maps = contact_map(op[None].expand(len(targets), -1, -1), t_pts)
        for stage, poses in zip(active, stage_poses):
            poses = poses.to(hand.dtype)
            h_pts = hand.surface_points(poses, n=cfg.hand_points)
            # Mean-reduced chamfer (m^2, each side averaged) in cm^2: independent of the sample counts.
            cd = _nearest_target(h_pts, t_pts, lambda a, b: hand_chamfer(a, b, reduction="mean")) * 1e4
            maps = contact_map(op[None].expand(len(poses), -1, -1), h_pts)
            con = _nearest_target(maps, t_maps, lambda a, b: contact_distance(a, b, reduction="mean"))
            pen = max_penetration(hand, poses, obj)
            q1 = grasp_q1(hand, poses, obj, penetration=pen)
            row["per"][stage] = {
                "cd_cm2": cd.tolist(),
                "con": con.tolist(),
                "pen_cm": (pen * 100).tolist(),
                "q1": q1.tolist(),
                **intent_scores(hand, poses, obj, intent),
            }
            d = diversity_std(poses)
            row["div"][stage] = {key: float(d[key]) for key in ("translation_cm", "rotation_deg", "joints_deg")}
            row["poses"][stage] = [[float(v) for v in p] for p in poses]
    return row, sampling


def stage_names(result: dict[str, Any]) -> dict[str, str]:
    """How tables name the rows of a score file: IDGC's, or the baseline's (`model_kind`) in place of IDGC."""
    kind = result.get("model_kind")
    if not kind or kind == "idgc":
        return dict(STAGE_NAMES)
    title = REGISTRY[kind].title if kind in REGISTRY else kind
    return {k: v.replace("IDGC", title, 1) for k, v in STAGE_NAMES.items()}


def compare(result: dict[str, Any], stage: str = "idgc+qgc", base: str = "idgc") -> dict[str, float]:
    """`stage` relative to `base` (default: IDGC + QGC against IDGC alone): penetration and CD change
    (fractions; -0.4 = 40 % lower)."""
    a, b = result["stages"][base], result["stages"][stage]

    def rel(key: str) -> float:
        return (b[key] - a[key]) / a[key] if a[key] else float("nan")

    return {"pen_change": rel("pen_cm"), "cd_change": rel("cd_cm2")}


def format_table(result: dict[str, Any]) -> str:
    """The rows (IDGC, IDGC + QGC[, + settling[, + sim relaxation]]) as a Markdown table, and the relative changes."""
    sims = [(f"success_{p}", f"Success ({p})", "{:.1%}") for p in dict.fromkeys(result["config"]["protocols"])]
    cols = [
        ("fid_dexgys", "FID (dexgys CNN)", "{:.3f}"),
        ("pfid_dexgys", "P-FID (dexgys PointNet)", "{:.3f}"),
        ("cd_cm2", "CD (cm^2)", "{:.3f}"),
        ("con", "Con.", "{:.4f}"),
        *sims,
        ("q1", "Q1", "{:.3f}"),
        ("pen_cm", "Pen. (cm)", "{:.3f}"),
        ("depth_cm", "Depth (cm)", "{:.3f}"),
        ("div_translation_cm", "dt (cm)", "{:.2f}"),
        ("div_rotation_deg", "dr (deg)", "{:.2f}"),
        ("div_joints_deg", "dq (deg)", "{:.2f}"),
        ("named_share", "Named (%)", "{:.1%}"),
        ("named_all", "All named (%)", "{:.1%}"),
        ("approach_ok", "Approach (%)", "{:.1%}"),
    ]
    cols = [c for c in cols if any(c[0] in row for row in result["stages"].values())]
    lines = ["| model | " + " | ".join(c[1] for c in cols) + " |", "| --- |" + " --- |" * len(cols)]
    present = [s for s in STAGE_NAMES if s in result["stages"]]
    names = stage_names(result)
    for stage in present:
        row = result["stages"][stage]
        cells = ["-" if row.get(k) is None else fmt.format(row[k]) for k, _, fmt in cols]
        lines.append(f"| {names[stage]} | " + " | ".join(cells) + " |")
    lines.append("")
    how, samp = "", result.get("sampling")  # absent from score files written before it was recorded
    if samp:
        ddim = samp["sampler"] == "ddim"
        how = f", DDIM-{samp['steps']} eta {samp['eta']:g}" if ddim else f", {samp['sampler'].upper()}"
    if result["config"].get("observation", "full") == "partial":
        lines.append(
            "observation: partial (the model saw one seeded random camera's view of each object; success "
            "simulated on the whole object)"
        )
    head = f"{result['queries']} queries x {result['config']['n']} grasps ({result['split']} split{how})"
    if "idgc+qgc" in result["stages"]:
        c = compare(result)
        head += f"; QGC vs IDGC: penetration {c['pen_change']:+.1%}, CD {c['cd_change']:+.1%}"
    lines.append(head)
    if SETTLED in result["stages"]:
        c = compare(result, SETTLED, "idgc+qgc")
        lines.append(f"settling vs QGC: penetration {c['pen_change']:+.1%}, CD {c['cd_change']:+.1%}")
    if SELECTED in result["stages"]:
        c = compare(result, SELECTED, SETTLED)
        lines.append(
            f"selection ({result['config']['candidates']} candidates) vs settling: "
            f"penetration {c['pen_change']:+.1%}, CD {c['cd_change']:+.1%}"
        )
    for relaxed, before, name in ((RELAXED, SETTLED, "settling"), (SELECTED_RELAXED, SELECTED, "selection")):
        if relaxed in result["stages"]:
            c = compare(result, relaxed, before)
            lines.append(f"sim relaxation vs {name}: penetration {c['pen_change']:+.1%}, CD {c['cd_change']:+.1%}")
    swap = result.get("swap")
    if swap and swap.get("pairs"):
        lines.append(
            f"swap test ({swap['pairs']} pairs, {names['idgc+qgc' if 'idgc+qgc' in result['stages'] else 'idgc']}): "
            "own sentence nearer its targets "
            f"{swap['own_nearer_cd']:.1%} by CD, {swap['own_nearer_con']:.1%} by Con.; the two sentences' "
            f"grasps {swap['set_translation_cm']:.2f} cm / {swap['set_rotation_deg']:.1f} deg apart"
        )
    for stage in present:
        for protocol, reasons in result.get("failures", {}).get(stage, {}).items():
            why = ", ".join(f"{k} {v:.1%}" for k, v in reasons.items()) or "none"
            lines.append(f"{names[stage]}, {protocol} failures: {why}")
    return "\n".join(lines)
