"""DexGYSGrasp inference and training throughput on the CPU: DDPM vs DDIM, settling, batched grasps/s, training.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_generate.py [--model MODEL_DIR | --untrained cpu]
     [--repeats 5] [--threads 2] [--ddim-steps 10] [--batch 64] [--train-config cpu_small] [--train-batch 16]
     [--train-steps 3] [--quality] [--quality-objects 4] [--no-settle] [--candidates 16]
     [--baseline SETTLE_PY|git:REV | --no-baseline] [--settle-set KEY=VALUE ...] [--settle-only] [--settle-quality 8]
     [--quality-protocols dgb-fc,dexgys-gravity6] [--device cpu|cuda] [--out benchmarks/out/generate.json]

Model: --model DIR (a `dexgys export` folder, or a `dexgys train all` run folder); by default the model shipped in
dexgys/pretrained/shadow when there is one, else untrained IDGC + QGC of `--untrained PRESET` (timing only: an
untrained QGC is the identity but costs a full forward pass).
Timings (one warm-up, then the median of --repeats, seed = repeat index): 8 grasps of one object ("mug", a
procedural object made from the seed, as `Generator.generate("mug", ...)` does) and one sentence, refined and
not (their difference is QGC's time), with DDPM (all T steps) and DDIM (--ddim-steps). Goals: DDPM-100 <= 1 s
and DDIM (<= 10 steps) <= 0.3 s for 8 refined grasps on 2 cores. Batched: --batch refined DDIM grasps in one
call, grasps/s.
Settling (--no-settle skips it; --settle-only times nothing else), on one mug, every case interleaved with the
others run by run (A, B, A, B ...), wall and CPU time: DDIM without settling; DDIM with contact settling
(`settle=True`), the n kept of --candidates settled grasps (`candidates=`, default 2n), and those followed by
simulated relaxation (`relax=True`, MuJoCo, default rounds: the README's recommended pipeline), each now and
with the code before issue 31 (--baseline: its settle.py, by default read by `git show 5910ad2:...`, run with
the settings GENERATED_SETTLE had then, `BEFORE_GENERATED`; --no-baseline skips it; --settle-set changes the current
settling, e.g. to `FAST_SETTLE_OVERRIDES`). Goals (issue 31): 8
settled grasps <= 2 s, 8 kept of 16 <= 3 s on 2 cores. --settle-quality K scores both on the same queries, one
of each of K objects the model held out of its training data (never the test split): named-contact share
and success under --quality-protocols (default dgb-fc) of the first n settled grasps, the n selected, and
those relaxed. --device cuda runs the networks and settling on a GPU (relaxation is MuJoCo, on the CPU).
Training: one IDGC and one QGC optimiser step (forward, backward, gradient clipping, Adam) at --train-batch on
synthetic inputs (procedural object clouds of the config's n_points, random poses within joint limits, a few
sentences), median of --train-steps after a warm-up; samples/s = batch / step time. --quality (needs the
simulator): fc success rate and mean max penetration of 8 grasps on each of --quality-objects objects, DDPM vs
DDIM (goal: DDIM within 5% of DDPM).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import torch

SENTENCE = "To use the mug, hold its handle with the thumb and index finger."
TRAIN_SENTENCES = (
    "To use the {cat}, wrap the whole hand around its body.",
    "To hold the {cat}, pinch it with the thumb and index finger.",
    "To lift up the {cat}, press the thumb on it and curl the other fingers.",
)
GOAL_DDPM_S, GOAL_DDIM_S, GOAL_DDIM_MAX_STEPS, GOAL_QUALITY_REL = 1.0, 0.3, 10, 0.05
GOAL_SETTLED_S, GOAL_SELECTED_S = 2.0, 3.0  # issue 31: 8 settled grasps, 8 kept of 16, on 2 cores


def fail(msg: str) -> NoReturn:
    """Exit with a one-line error (no traceback)."""
    print(f"bench_generate: error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def median_s(fn: Callable[[int], object], repeats: int) -> tuple[float, list[float]]:
    """fn(0) once as warm-up, then the median (and all) wall times in seconds of fn(k), k = 0..repeats-1."""
    fn(0)
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        fn(k)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def n_params(model: torch.nn.Module) -> int:
    """Trainable parameters (the frozen text backbone excluded)."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


# ----- the model -----------------------------------------------------------------------------------------------
def untrained_generator(preset: str, device: str = "cpu") -> Any:
    """A Generator of freshly initialised (seeded) IDGC + QGC of a preset ("cpu" or "official")."""
    from dexgys.hands import load_hand
    from dexgys.inference.generator import Generator
    from dexgys.models.checkpoint import DEFAULT_SAMPLER
    from dexgys.models.idgc import IDGC, idgc_preset
    from dexgys.models.qgc import QGC, qgc_preset
    from dexgys.training.config import load_train_config

    try:
        icfg, qcfg = idgc_preset(preset), qgc_preset(preset)
    except ValueError as exc:
        fail(f"--untrained: {exc}")
    n_points = load_train_config("cpu_small" if preset == "cpu" else "paper").data.n_points
    hand = load_hand(icfg.hand, device=device)
    torch.manual_seed(0)
    idgc, qgc = IDGC(icfg, hand), QGC(qcfg, hand)
    meta = {
        "hand": hand.name,
        "n_points": n_points,
        "sampler": dict(DEFAULT_SAMPLER),
        "source": f"untrained {preset} preset",
    }
    return Generator(idgc, qgc, meta, device)


def load_generator(args: argparse.Namespace) -> tuple[Any, str, bool]:
    """(generator, description of the model, trained?)."""
    from dexgys.inference.generator import PRETRAINED_DIR, Generator, InferenceError
    from dexgys.models.checkpoint import MODEL_FILE
    from dexgys.training.errors import TrainError

    if args.model is not None and args.untrained is not None:
        fail("pass either --model or --untrained, not both")
    if args.untrained is not None:
        return untrained_generator(args.untrained, args.device), f"untrained {args.untrained} preset", False
    if args.model is None:
        if not (PRETRAINED_DIR / MODEL_FILE).is_file():
            print(f"no shipped model in {PRETRAINED_DIR}: using untrained IDGC + QGC of the cpu preset")
            return untrained_generator("cpu", args.device), "untrained cpu preset (no shipped model)", False
        folder = PRETRAINED_DIR
    else:
        folder = Path(args.model)
        if not folder.is_dir():
            fail(f"--model {folder}: no such folder (pass a `dexgys export` folder or a `dexgys train all` run)")
    try:
        if not (folder / MODEL_FILE).is_file() and (folder / "idgc").is_dir():
            return Generator.from_run(folder, device=args.device), f"run folder {folder}", True
        return Generator.from_pretrained(folder, device=args.device), f"model folder {folder}", True
    except (InferenceError, TrainError, OSError, KeyError, ValueError) as exc:
        fail(f"--model {folder}: {exc}")


# ----- generation timings --------------------------------------------------------------------------------------
def generation_timings(gen: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Median seconds of object preparation, condition encoding and generate() for each sampler and mode."""
    t_steps = int(gen.idgc.cfg.steps)
    out: dict[str, Any] = {
        "ddpm_steps": t_steps,
        "ddim_steps": args.ddim_steps,
        "ddim_eta": float(gen.sampler_defaults.get("eta", 0.0)),
    }  # generate()'s default
    out["object_s"], _ = median_s(lambda k: gen.object_points("mug", seed=k), args.repeats)
    _, pts, _ = gen.object_points("mug", seed=0)
    with torch.no_grad():
        out["condition_s"], _ = median_s(lambda k: gen.idgc.encode_condition(pts[None], [SENTENCE]), args.repeats)
    cases = {"ddpm": ("ddpm", t_steps), "ddim": ("ddim", args.ddim_steps)}
    for name, (sampler, steps) in cases.items():
        for refine in (True, False):
            key = f"{name}_{'refined' if refine else 'coarse'}"
            med, times = median_s(
                lambda k, sampler=sampler, steps=steps, refine=refine: gen.generate(
                    "mug", SENTENCE, n=args.n, seed=k, sampler=sampler, steps=steps, refine=refine
                ),
                args.repeats,
            )
            out[key + "_s"], out[key + "_times"] = med, times
            print(f"  {key:13s} {med:7.3f} s  (runs {', '.join(f'{t:.3f}' for t in times)})", flush=True)
    reps = max(1, min(args.repeats, 3))
    med, times = median_s(
        lambda k: gen.generate("mug", SENTENCE, n=args.batch, seed=k, sampler="ddim", steps=args.ddim_steps), reps
    )
    out["batched_s"], out["batched_times"], out["batched_n"] = med, times, args.batch
    out["batched_grasps_per_s"] = args.batch / med
    print(f"  batched n={args.batch}  {med:7.3f} s  ({args.batch / med:.1f} grasps/s)", flush=True)
    return out


# ----- settling: side by side with the code before ---------------------------------------------------------------
# The code before issue 31: its settle.py (read from git) and GENERATED_SETTLE as it was, over that code's
# SettleConfig defaults. The rest of the library (kinematics, the hand's distance, the networks) is today's.
BEFORE_COMMIT = "5910ad2"
BEFORE_GENERATED = {"contact_threshold": 0.05, "thumb_threshold": 0.08, "lambda_self": 3000.0, "iterations": 300}


def paired_median_s(
    fns: dict[str, Callable[[int], object]], repeats: int
) -> dict[str, tuple[float, list[float], float]]:
    """Each fn(0) once as warm-up, then fn(k) of every fn in turn for k = 0..repeats-1 (A, B, A, B ...):
    the median and all wall times of each, and the median CPU time of this process. Interleaved, a load that
    changes during the run hits all alike; with one thread the CPU time is what the wall time is on an idle
    machine (less the waits for other processes), a check on figures taken under load."""
    for fn in fns.values():
        fn(0)
    times: dict[str, list[float]] = {name: [] for name in fns}
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    for k in range(repeats):
        for name, fn in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn(k)
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return {name: (statistics.median(t), t, statistics.median(cpu[name])) for name, t in times.items()}


def baseline_source(spec: str) -> str:
    """The path of the settle.py that `--baseline` names: a file, or git:REV (written to a temporary file)."""
    if not spec.startswith("git:"):
        if not Path(spec).is_file():
            fail(f"--baseline {spec}: no such file (pass a settle.py, or git:REV)")
        return spec
    import subprocess
    import tempfile

    rev = spec[4:]
    try:
        text = subprocess.run(
            ["git", "show", f"{rev}:src/dexgys/synthesis/settle.py"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent.parent,
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        fail(f"--baseline {spec}: git show failed ({exc}); pass a settle.py file instead, or --no-baseline")
    path = Path(tempfile.mkdtemp(prefix="dexgys-bench-")) / "settle_before.py"
    path.write_text(text)
    return str(path)


class _IgnoreNamed:
    """The ContactSettler of an earlier settle.py, called as today's: `named` (issue 35) did not exist then."""

    def __init__(self, settler: Any) -> None:
        self._settler = settler
        self.fingers = settler.fingers

    def settle(self, pose: Any, obj: Any, seed: int = 0, return_energy: bool = False, named: Any = None) -> Any:
        return self._settler.settle(pose, obj, seed=seed, return_energy=return_energy)


def baseline_generator(gen: Any, path: str) -> Any:
    """A copy of `gen` (the same networks) whose settling is the ContactSettler of the settle.py at `path`."""
    import copy
    import importlib.util

    from dexgys.inference.contact import GraspSettler

    spec = importlib.util.spec_from_file_location("settle_baseline", path)
    if spec is None or spec.loader is None:
        fail(f"--baseline {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules["settle_baseline"] = module  # dataclasses look their module up while the file runs
    try:
        spec.loader.exec_module(module)
        config = module.SettleConfig(**BEFORE_GENERATED)
        settler = GraspSettler(gen.hand)
        settler._settler, settler.config = _IgnoreNamed(module.ContactSettler(gen.hand, config)), config
    except (OSError, AttributeError, TypeError, ImportError) as exc:
        fail(f"--baseline {path}: {exc} (pass a dexgys/synthesis/settle.py from an earlier commit)")
    other = copy.copy(gen)
    other._settlers = {None: settler}  # Generator.generate(settle=True) takes the settler cached for None
    return other


def pipeline_sides(gen: Any, args: argparse.Namespace) -> dict[str, Any]:
    """{"": gen, "before_": the same networks with the settling before issue 31} (without --no-baseline)."""
    sides = {"": gen}
    if args.settle_set:
        import copy

        from dexgys.inference.contact import GraspSettler, settle_config

        try:
            config = settle_config(dict(kv.split("=", 1) for kv in args.settle_set))
        except ValueError as exc:
            fail(f"--settle-set: {exc} (KEY=VALUE, a SettleConfig field)")
        sides[""] = copy.copy(gen)
        sides[""]._settlers = {None: GraspSettler(gen.hand, config)}  # what generate(settle=True) takes
    if not args.no_baseline:
        sides["before_"] = baseline_generator(gen, baseline_source(args.baseline))
    return sides


def settle_timings(gen: Any, sides: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """Median seconds of generate() with settling, selection and relaxation on one mug, now and before."""
    from dexgys.objects import make_object

    obj = make_object("mug", 0)
    candidates = args.candidates or 2 * args.n
    out: dict[str, Any] = {
        "candidates": candidates,
        "baseline": None if args.no_baseline else args.baseline,
        "baseline_settings": None if args.no_baseline else BEFORE_GENERATED,
    }

    def run(g: Any, **kw: Any) -> Callable[[int], object]:
        return lambda k: g.generate(obj, SENTENCE, n=args.n, seed=k, sampler="ddim", steps=args.ddim_steps, **kw)

    fns: dict[str, Callable[[int], object]] = {"ddim_refined_mug0": run(gen)}
    for prefix, g in sides.items():
        fns[prefix + "ddim_settled"] = run(g, settle=True)
        fns[prefix + "ddim_selected"] = run(g, settle=True, candidates=candidates)
        # The README's recommended pipeline: --settle --candidates 16 --relax.
        fns[prefix + "ddim_selected_relaxed"] = run(g, settle=True, candidates=candidates, relax=True)
    for key, (med, times, cpu) in paired_median_s(fns, args.repeats).items():
        out[key + "_s"], out[key + "_times"], out[key + "_cpu_s"] = med, times, cpu
        print(f"  {key:28s} {med:7.3f} s  (runs {', '.join(f'{t:.3f}' for t in times)}; CPU {cpu:.3f} s)", flush=True)
    for prefix in sides:
        out[prefix + "settle_s"] = out[prefix + "ddim_settled_s"] - out["ddim_refined_mug0_s"]
    return out


def settle_quality(sides: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """Success and named-contact share of the settled, selected and relaxed grasps of each side, same queries.

    One query (its first sentence) of each of --settle-quality objects that the model held out of its training
    data (`Generator.held_out_objects`: never the test split). Per query and side: --candidates settled grasps
    of one draw (seed = query index); "settled" scores its first n, "selected" the n of lowest settling energy,
    "relaxed" those after simulated relaxation (the recommended pipeline).
    """
    import numpy as np

    from dexgys.data.dataset import DexGYSDataset
    from dexgys.inference.contact import select_lowest
    from dexgys.inference.evaluate import queries
    from dexgys.inference.intent_eval import intent_scores, query_intent
    from dexgys.sim.relax import relax_grasps
    from dexgys.sim.runner import GraspTask, evaluate_tasks

    gen = sides[""]
    held = set(gen.held_out_objects())
    if not held:
        fail("--settle-quality: the model records no held-out training objects")
    ds = DexGYSDataset(args.data, "train", hand=gen.hand.name)
    picked: dict[str, tuple[int, str]] = {}
    for first, text, _ in queries(ds):
        if ds.records[first].obj_id in held:
            picked.setdefault(ds.records[first].obj_id, (first, text))
    qs = list(picked.values())[: args.settle_quality]
    n, cand = args.n, args.candidates or 2 * args.n
    stages = ("settled", "selected", "relaxed")
    poses: dict[str, dict[str, list[Any]]] = {p: {s: [] for s in stages} for p in sides}
    named: dict[str, dict[str, list[float]]] = {p: {s: [] for s in stages} for p in sides}
    gen_s: dict[str, float] = {p: 0.0 for p in sides}
    objects = {}
    for k, (first, text) in enumerate(qs):
        obj = objects.setdefault(ds.records[first].obj_id, ds.object(ds.records[first].obj_id))
        intent = query_intent(ds, first)
        for prefix, g in sides.items():
            t0 = time.perf_counter()
            res = g.generate(obj, text, n=cand, seed=k, sampler="ddim", steps=args.ddim_steps, settle=True)
            gen_s[prefix] += time.perf_counter() - t0
            sel = res.poses[select_lowest(res.settle_energy, 1, n)]
            relaxed, _ = relax_grasps(g.hand, obj, sel.double().numpy())
            for stage, p in (
                ("settled", res.poses[:n]),
                ("selected", sel),
                ("relaxed", torch.as_tensor(relaxed, dtype=sel.dtype)),
            ):
                poses[prefix][stage] += [(obj.obj_id, row) for row in p.double().tolist()]
                named[prefix][stage] += intent_scores(g.hand, p, obj, intent)["named_share"]
        print(f"  query {k + 1}/{len(qs)} {ds.records[first].obj_id}: {text[:60]}", flush=True)
    out: dict[str, Any] = {
        "queries": [[ds.records[f].obj_id, t] for f, t in qs],
        "n": n,
        "candidates": cand,
        "protocols": list(args.quality_protocols),
    }
    for prefix in sides:
        out[prefix + "generate_s"] = gen_s[prefix]
        for stage in stages:
            row: dict[str, Any] = {
                "grasps": len(poses[prefix][stage]),
                "named_share": float(np.mean(named[prefix][stage])) if named[prefix][stage] else None,
            }
            tasks = [GraspTask(i, o, p) for i, (o, p) in enumerate(poses[prefix][stage])]
            for protocol in args.quality_protocols:
                sims = evaluate_tasks(
                    gen.hand.name,
                    tasks,
                    objects,
                    protocol=protocol,
                    workers=args.sim_workers,
                    metrics=False,
                    stop_early=True,
                )
                row["success_" + protocol] = float(np.mean([bool(r["success"]) for r in sims]))
            out[prefix + stage] = row
            print(
                f"  {prefix or 'now_'}{stage:9s} "
                + ", ".join(f"{k} {v:.3f}" for k, v in row.items() if isinstance(v, float)),
                flush=True,
            )
    return out


# ----- training throughput -------------------------------------------------------------------------------------
def synthetic_batches(hand: Any, batch: int, n_points: int, seed: int = 0) -> tuple[dict[str, Any], dict[str, Any]]:
    """IDGC and QGC training batches: procedural object clouds, a few sentences, random poses within limits."""
    import numpy as np

    from dexgys.objects import categories, make_object

    cats = categories()
    objs = [make_object(cats[i % len(cats)], seed + i) for i in range(min(batch, 4))]
    clouds = [
        torch.as_tensor(np.asarray(o.sample_points(n_points, seed + i)[0]), dtype=torch.float32)
        for i, o in enumerate(objs)
    ]
    points = torch.stack([clouds[i % len(clouds)] for i in range(batch)])
    guidance = [
        TRAIN_SENTENCES[i % len(TRAIN_SENTENCES)].format(cat=objs[i % len(objs)].category) for i in range(batch)
    ]
    g = torch.Generator().manual_seed(seed)
    pose = hand.random_pose(batch, generator=g).float()
    pose[:, :3] *= 0.5  # the palm within about 5 cm of the object's centre, as dexgys.training.toy does
    coarse = pose.clone()  # a perturbed copy as QGC's coarse input, joints kept within limits
    coarse[:, :6] += 0.02 * torch.randn(batch, 6, generator=g)
    coarse[:, 6:] = hand.clamp_joints(coarse[:, 6:] + 0.1 * torch.randn(batch, hand.dof, generator=g))
    idgc_batch = {"points": points, "guidance": guidance, "pose": pose}
    return idgc_batch, {**idgc_batch, "coarse": coarse}


def training_step_time(
    model: torch.nn.Module, batch: dict[str, Any], optim: Any, steps: int
) -> tuple[float, list[float]]:
    """Median seconds of one optimiser step (as the Trainer does it) after one warm-up step."""
    model.train()
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=optim.lr, weight_decay=optim.weight_decay)

    def step(k: int) -> None:
        torch.default_generator.manual_seed(k)
        opt.zero_grad(set_to_none=True)
        out = model.loss(batch)
        out["loss"].backward()
        if optim.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, optim.grad_clip)
        opt.step()
        if not torch.isfinite(out["loss"]):
            fail(f"non-finite training loss {float(out['loss'])} (synthetic batch)")

    return median_s(step, steps)


def training_timings(args: argparse.Namespace) -> dict[str, Any]:
    """Samples/s of one IDGC and one QGC optimiser step of the training config's models."""
    from dexgys.hands import load_hand
    from dexgys.training.config import load_train_config
    from dexgys.training.errors import TrainConfigError
    from dexgys.training.run import build_model, model_table

    try:
        cfg = load_train_config(args.train_config)
    except TrainConfigError as exc:
        fail(f"--train-config: {exc}")
    hand = load_hand(cfg.data.hand)
    out: dict[str, Any] = {"config": args.train_config, "n_points": cfg.data.n_points}
    batches = None
    for stage in ("idgc", "qgc"):
        optim = cfg.stage(stage).optim
        bs = args.train_batch or optim.batch_size
        if batches is None or batches[0]["pose"].shape[0] != bs:
            batches = synthetic_batches(hand, bs, cfg.data.n_points)
        torch.manual_seed(0)
        model = build_model(stage, model_table(cfg, stage), hand)
        med, times = training_step_time(model, batches[0] if stage == "idgc" else batches[1], optim, args.train_steps)
        out[stage] = {"batch": bs, "step_s": med, "times": times, "samples_per_s": bs / med, "params": n_params(model)}
        print(
            f"  {stage} step   {med:7.3f} s  ({bs / med:.2f} samples/s; runs {', '.join(f'{t:.2f}' for t in times)})",
            flush=True,
        )
        del model
    return out


# ----- quality: DDIM vs DDPM -----------------------------------------------------------------------------------
def rel_diff(a: float, b: float) -> float | None:
    """|a - b| / |b|; None when b is 0 (a relative difference says nothing there)."""
    return None if b == 0 else abs(a - b) / abs(b)


def quality(gen: Any, args: argparse.Namespace) -> dict[str, Any]:
    """fc success rate and mean max penetration (cm) of DDPM and DDIM grasps on a few procedural objects."""
    from dexgys.metrics import max_penetration
    from dexgys.objects import categories, make_object
    from dexgys.sim.runner import GraspTask, evaluate_tasks

    t_steps = int(gen.idgc.cfg.steps)
    rows: dict[str, dict[str, list[float]]] = {
        "ddpm": {"success": [], "pen_cm": []},
        "ddim": {"success": [], "pen_cm": []},
    }
    per_object = []
    for cat in categories()[: args.quality_objects]:
        obj = make_object(cat, 0)
        text = f"To use the {cat}, hold it with the thumb and index finger."
        entry: dict[str, Any] = {"obj_id": obj.obj_id}
        for sampler, steps in (("ddpm", t_steps), ("ddim", args.ddim_steps)):
            res = gen.generate(obj, text, n=args.n, seed=0, sampler=sampler, steps=steps)
            tasks = [GraspTask(i, obj.obj_id, [float(x) for x in p]) for i, p in enumerate(res.poses.tolist())]
            sim = evaluate_tasks(gen.hand.name, tasks, {obj.obj_id: obj}, protocol="fc", workers=1)
            succ = [float(bool(r["success"])) for r in sim]
            pen = (max_penetration(gen.hand, res.poses.to(gen.device), obj) * 100).tolist()
            rows[sampler]["success"] += succ
            rows[sampler]["pen_cm"] += pen
            entry[sampler] = {"success": statistics.mean(succ), "pen_cm": statistics.mean(pen)}
        per_object.append(entry)
        print(
            f"  {obj.obj_id:24s} success DDPM {entry['ddpm']['success']:.2f} DDIM {entry['ddim']['success']:.2f}; "
            f"pen (cm) DDPM {entry['ddpm']['pen_cm']:.2f} DDIM {entry['ddim']['pen_cm']:.2f}",
            flush=True,
        )
    out: dict[str, Any] = {"objects": per_object}
    for sampler, r in rows.items():
        out[sampler] = {k: statistics.mean(v) for k, v in r.items()}
    out["rel_diff"] = {k: rel_diff(out["ddim"][k], out["ddpm"][k]) for k in ("success", "pen_cm")}
    out["abs_diff"] = {k: out["ddim"][k] - out["ddpm"][k] for k in ("success", "pen_cm")}
    return out


# ----- report --------------------------------------------------------------------------------------------------
def verdict(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def difference(a: float, b: float) -> str:
    """a - b in seconds, or a note when run-to-run noise makes it negative."""
    return f"{a - b:.3f} s" if a >= b else "n/a (noisy runs)"


def spread(summary: dict[str, Any]) -> tuple[float, str]:
    """The largest max/min ratio of any timed case's runs, and that case."""
    worst, name = 1.0, ""
    cases = {
        k[:-6]: v
        for part in ("generation", "settling")
        for k, v in (summary.get(part) or {}).items()
        if k.endswith("_times")
    }
    cases.update({f"{s}_train": v["times"] for s, v in (summary.get("training") or {}).items() if isinstance(v, dict)})
    for k, times in cases.items():
        if len(times) > 1 and min(times) > 0 and max(times) / min(times) > worst:
            worst, name = max(times) / min(times), k
    return worst, name


def report_sampling(g: dict[str, Any], n: int) -> None:
    """The sampler lines of the table (DDPM, DDIM, batched)."""
    T, S = g["ddpm_steps"], g["ddim_steps"]
    ddpm, ddim = g["ddpm_refined_s"], g["ddim_refined_s"]
    print(f"DDPM-{T}, {n} refined grasps: {ddpm:.3f} s (goal <= {GOAL_DDPM_S:g} s) {verdict(ddpm <= GOAL_DDPM_S)}")
    print(f"   IDGC only {g['ddpm_coarse_s']:.3f} s, QGC {difference(ddpm, g['ddpm_coarse_s'])}")
    ddim_ok = ddim <= GOAL_DDIM_S and S <= GOAL_DDIM_MAX_STEPS
    print(
        f"DDIM-{S} (eta {g.get('ddim_eta', 0.0):g}), {n} refined grasps: {ddim:.3f} s "
        f"(goal <= {GOAL_DDIM_S:g} s at <= {GOAL_DDIM_MAX_STEPS} steps) {verdict(ddim_ok)}"
    )
    print(f"   IDGC only {g['ddim_coarse_s']:.3f} s, QGC {difference(ddim, g['ddim_coarse_s'])}")
    per_step = (g["ddpm_coarse_s"] - g["ddim_coarse_s"]) / max(T - S, 1)
    step_s = f"~{per_step * 1e3:.1f} ms" if per_step > 0 else "n/a (noisy runs)"
    print(
        f"   shared: object 'mug' {g['object_s'] * 1e3:.0f} ms, condition encoding {g['condition_s'] * 1e3:.0f} ms; "
        f"one denoising step (batch {n}) {step_s}"
    )
    print(
        f"batched DDIM-{S}, {g['batched_n']} refined grasps: {g['batched_s']:.3f} s = "
        f"{g['batched_grasps_per_s']:.1f} grasps/s"
    )


def report_settling(st: dict[str, Any], n: int) -> None:
    """The settling lines: each case now (and before) next to the issue's goals."""
    c = st["candidates"]
    rows = (
        ("ddim_settled", f"DDIM + settling, {n} grasps", GOAL_SETTLED_S if n == 8 else None),
        ("ddim_selected", f"DDIM + settling, {n} kept of {c}", GOAL_SELECTED_S if (n, c) == (8, 16) else None),
        ("ddim_selected_relaxed", f"DDIM + settling, {n} of {c}, + relaxation", None),
    )
    print(f"settling on one mug (DDIM, no settling: {st['ddim_refined_mug0_s']:.3f} s):")
    for key, label, goal in rows:
        now = st[key + "_s"]
        line = f"   {label:42s} {now:7.3f} s (CPU {st[key + '_cpu_s']:.3f} s)"
        if st.get("before_" + key + "_s") is not None:
            before = st["before_" + key + "_s"]
            line += (
                f"   before {before:7.3f} s (CPU {st['before_' + key + '_cpu_s']:.3f} s)   ({before / now:.1f}x faster)"
            )
        if goal is not None:
            line += f"   (goal <= {goal:g} s) {verdict(now <= goal)}"
        print(line)


def report_settle_quality(q: dict[str, Any]) -> None:
    """Success and named-contact share now and before, per stage (the issue: within 2 points)."""
    print(
        f"settling quality, {len(q['queries'])} held-out training queries, {q['n']} grasps a stage "
        f"(of {q['candidates']} candidates): now / before (difference, points)"
    )
    for stage in ("settled", "selected", "relaxed"):
        now, before = q[stage], q.get("before_" + stage)
        parts = []
        for key in ["named_share"] + [f"success_{p}" for p in q["protocols"]]:
            if now.get(key) is None:
                continue
            if before is None or before.get(key) is None:
                parts.append(f"{key} {100 * now[key]:.1f} %")
            else:
                parts.append(
                    f"{key} {100 * now[key]:.1f} / {100 * before[key]:.1f} ({100 * (now[key] - before[key]):+.1f})"
                )
        print(f"   {stage:9s} ({now['grasps']} grasps) " + "; ".join(parts))


def report(summary: dict[str, Any]) -> None:
    """The compact table of values next to the goals."""
    n = summary["n"]
    print(f"\n== {summary['model']}" + ("" if summary["trained"] else "  [WEIGHTS UNTRAINED: timing only]"))
    print(f"   {summary['machine']}; load avg before {summary['load_before']}, after {summary['load_after']}")
    if summary.get("generation"):
        report_sampling(summary["generation"], n)
    if summary.get("settling"):
        report_settling(summary["settling"], n)
    if summary.get("settle_quality"):
        report_settle_quality(summary["settle_quality"])
    tr = summary.get("training")
    if tr:
        for stage in ("idgc", "qgc"):
            s = tr[stage]
            print(
                f"training {stage.upper()} ({tr['config']}, batch {s['batch']}, {tr['n_points']} points, "
                f"{s['params'] / 1e6:.1f} M params): {s['step_s']:.2f} s/step = {s['samples_per_s']:.2f} samples/s"
            )
    q = summary.get("quality")
    if q:
        for k, label in (("success", "fc success"), ("pen_cm", "max pen. (cm)")):
            rd = q["rel_diff"][k]
            rd_s = "n/a (DDPM is 0)" if rd is None else f"{100 * rd:.1f}%"
            ok = rd is not None and rd <= GOAL_QUALITY_REL
            print(
                f"quality {label}: DDPM {q['ddpm'][k]:.3f}, DDIM {q['ddim'][k]:.3f}, rel. diff {rd_s} "
                f"(goal <= {100 * GOAL_QUALITY_REL:g}%) {verdict(ok)}"
            )
        if not summary["trained"]:
            print("   (untrained weights: the quality numbers say nothing about a trained model)")
    ratio, case = summary["max_spread"]
    if ratio > 1.5:
        print(
            f"warning: the runs of {case} differ up to {ratio:.1f}x: the machine is contended, medians are "
            "unreliable (rerun, or try --threads 1)"
        )


def main() -> None:
    """Measure, print the table, write the JSON summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--model",
        default=None,
        help="a `dexgys export` folder (or a `dexgys train all` run folder); "
        "default: the shipped model, else --untrained cpu",
    )
    ap.add_argument(
        "--untrained",
        default=None,
        metavar="PRESET",
        help="time untrained IDGC + QGC of this preset (cpu, official) instead of a trained model",
    )
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--n", type=int, default=8, help="grasps per timed generation")
    ap.add_argument("--ddim-steps", type=int, default=10)
    ap.add_argument("--batch", type=int, default=64, help="grasps of the batched DDIM generation")
    ap.add_argument("--no-settle", action="store_true", help="skip the contact-settling timing")
    ap.add_argument("--candidates", type=int, default=0, help="settled candidates the n are kept from (0: 2n)")
    ap.add_argument(
        "--baseline",
        default=f"git:{BEFORE_COMMIT}",
        metavar="SETTLE_PY|git:REV",
        help="the settle.py of the code before (a file, or git:REV): its settling is timed side by "
        "side (interleaved) with the current one, with GENERATED_SETTLE as it was before issue 31",
    )
    ap.add_argument("--no-baseline", action="store_true", help="time the current settling only")
    ap.add_argument(
        "--settle-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change a setting of the current settling (GENERATED_SETTLE) for the comparison; repeat it",
    )
    ap.add_argument(
        "--settle-quality",
        type=int,
        default=0,
        metavar="K",
        help="also score settling now and before on one query of each of K held-out training objects",
    )
    ap.add_argument(
        "--quality-protocols",
        default="dgb-fc",
        help="comma-separated simulated tests of --settle-quality (e.g. dgb-fc,dexgys-gravity6)",
    )
    ap.add_argument("--sim-workers", type=int, default=1, help="simulation processes of --settle-quality")
    ap.add_argument("--data", default="datasets/shadow-default", help="the dataset of --settle-quality")
    ap.add_argument("--settle-only", action="store_true", help="time only settling (skip the samplers' timings)")
    ap.add_argument("--device", default="cpu", help="where the model and settling run (cpu, cuda)")
    ap.add_argument("--train-config", default="cpu_small")
    ap.add_argument("--train-batch", type=int, default=0, help="0: the config's batch_size")
    ap.add_argument("--train-steps", type=int, default=3, help="timed optimiser steps per stage (0: skip)")
    ap.add_argument("--quality", action="store_true", help="also compare DDIM with DDPM in the simulator")
    ap.add_argument("--quality-objects", type=int, default=4)
    ap.add_argument("--out", default="benchmarks/out/generate.json")
    args = ap.parse_args()
    args.quality_protocols = tuple(p.strip() for p in args.quality_protocols.split(",") if p.strip())
    for name in ("repeats", "threads", "n", "ddim_steps", "batch", "quality_objects"):
        if getattr(args, name) < 1:
            fail(f"--{name.replace('_', '-')} must be >= 1")
    if args.train_steps < 0 or args.train_batch < 0:
        fail("--train-steps and --train-batch must be >= 0")

    torch.set_num_threads(args.threads)
    from _timing import machine  # benchmarks/ is on sys.path when this script runs
    from dexgys.atomic import write_json_atomic

    load_before = [round(x, 2) for x in os.getloadavg()]
    print(f"{machine()}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; load avg {load_before}")
    cores = os.cpu_count() or 1
    if args.threads > 1 and load_before[0] + args.threads > cores + 0.5:
        print(
            f"warning: load {load_before[0]} on {cores} cores with {args.threads} torch threads: the threads "
            "wait on each other whenever one is descheduled (seen here: 10-30x slower steps than with "
            "--threads 1); compare with --threads 1"
        )
    gen, desc, trained = load_generator(args)
    print(
        f"model: {desc}; IDGC {n_params(gen.idgc) / 1e6:.1f} M + QGC "
        f"{n_params(gen.qgc) / 1e6 if gen.qgc is not None else 0:.1f} M trainable params; "
        f"{gen.n_points} object points; T = {gen.idgc.cfg.steps}"
        + ("" if trained else "; WEIGHTS UNTRAINED (timing only)")
    )
    if gen.qgc is None:
        fail(f"{desc} has no QGC: refined grasps cannot be timed")
    print(f"generation ({args.n} grasps, median of {args.repeats} after a warm-up):", flush=True)
    summary: dict[str, Any] = {
        "model": desc,
        "trained": trained,
        "threads": args.threads,
        "n": args.n,
        "machine": machine() + f", device {gen.device}",
        "load_before": load_before,
        "goals": {
            "ddpm_s": GOAL_DDPM_S,
            "ddim_s": GOAL_DDIM_S,
            "ddim_max_steps": GOAL_DDIM_MAX_STEPS,
            "quality_rel": GOAL_QUALITY_REL,
        },
    }
    if not args.settle_only:
        summary["generation"] = generation_timings(gen, args)
    if not args.no_settle or args.settle_quality:
        sides = pipeline_sides(gen, args)
    if not args.no_settle:
        print(f"settling (median of {args.repeats} after a warm-up, cases interleaved):", flush=True)
        summary["settling"] = settle_timings(gen, sides, args)
    if args.settle_quality:
        print(f"settling quality ({args.settle_quality} held-out training objects):", flush=True)
        summary["settle_quality"] = settle_quality(sides, args)
        del sides
    if args.quality:
        print(f"quality ({args.quality_objects} objects x {args.n} grasps, fc protocol):", flush=True)
        summary["quality"] = quality(gen, args)
    if args.train_steps:
        print(f"training (median of {args.train_steps} steps after a warm-up):", flush=True)
        del gen
        summary["training"] = training_timings(args)
    summary["load_after"] = [round(x, 2) for x in os.getloadavg()]
    summary["max_spread"] = spread(summary)
    report(summary)
    write_json_atomic(args.out, summary, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
