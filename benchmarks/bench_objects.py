"""Objects benchmark: generation and SDF build time per object, SDF throughput vs trimesh (CPU).

Medians over repeats: build (--repeats builds) and forward+backward (2 * repeats - 1 runs) per thread count.
`--baseline FILE` times another copy of the SDF module (e.g. the previous sdf.py, kept outside the repo)
in the same process, interleaved with the current one, and prints both.

Run: .venv/bin/python benchmarks/bench_objects.py [--categories mug,knife] [--points 200000] [--threads 1,2]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import time

import numpy as np
import torch
import trimesh

from dexgys.objects import categories, make_object
from dexgys.objects.sdf import SignedDistanceField, accuracy_queries

GOAL_RATE, GOAL_BUILD = 1e6, 3.0  # points/s forward+backward, seconds per build


def _load_baseline(path: str):  # type: ignore[no-untyped-def]
    """Import a copy of the SDF module from a file (its relative imports resolve in dexgys.objects)."""
    spec = importlib.util.spec_from_file_location("dexgys.objects._baseline_sdf", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot import {path}")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.SignedDistanceField


def _time_build(cls, mesh, repeats: int):  # type: ignore[no-untyped-def]
    times, sdf = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        sdf = cls(mesh)
        times.append(time.perf_counter() - t)
    return sdf, float(np.median(times))


def _time_query(sdf, pts: torch.Tensor) -> float:  # type: ignore[no-untyped-def]
    x = pts.clone().requires_grad_(True)
    t = time.perf_counter()
    d, _ = sdf(x)
    d.sum().backward()
    return time.perf_counter() - t


def main() -> None:
    """Print one row per category, the medians and the categories that miss a goal."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--categories", default="all")
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--trimesh-points", type=int, default=3000)
    ap.add_argument("--threads", default="2", help="torch thread counts to time queries with, e.g. 1,2")
    ap.add_argument("--repeats", type=int, default=3, help="builds per object (median); 2n-1 timed queries")
    ap.add_argument("--baseline", default=None, help="another sdf.py to time alongside (same process)")
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    build_threads = max(threads)
    cats = categories() if args.categories == "all" else args.categories.split(",")
    impls = [("ours", SignedDistanceField)]
    if args.baseline:
        impls.append(("base", _load_baseline(args.baseline)))
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print(f"machine: {cpu}, {os.cpu_count()} cores visible, load {os.getloadavg()[0]:.2f}")
    print(
        f"torch {torch.__version__}, queries with {threads} threads, builds with {build_threads}, "
        f"{args.points} points (forward+backward)"
    )
    cols = [f"{name} build s" for name, _ in impls]
    cols += [f"{name} {t}T pts/s" for t in threads for name, _ in impls]
    print(
        f"{'category':16s} {'faces':>6s} {'gen s':>6s} "
        + " ".join(f"{c:>14s}" for c in cols)
        + f" {'trimesh pts/s':>13s} {'ratio':>6s} {'load':>5s}"
    )
    rows = []
    for c in cats:
        t = time.perf_counter()
        o = make_object(c, 0)
        t_gen = time.perf_counter() - t
        torch.set_num_threads(build_threads)
        sdfs, builds = [], []
        for _, cls in impls:
            sdf, t_build = _time_build(cls, o.mesh, args.repeats)
            sdfs.append(sdf)
            builds.append(t_build)
        pts = torch.from_numpy(accuracy_queries(o, args.points))
        rates = []
        for nt in threads:
            torch.set_num_threads(nt)
            for sdf in sdfs:
                _time_query(sdf, pts[:1000])  # warm-up (device tensors cached)
            runs: list[list[float]] = [[] for _ in sdfs]
            for _ in range(2 * args.repeats - 1):
                for k, sdf in enumerate(sdfs):  # interleaved: the same load for every implementation
                    runs[k].append(_time_query(sdf, pts))
            rates += [args.points / float(np.median(r)) for r in runs]
        torch.set_num_threads(build_threads)
        tp = accuracy_queries(o, args.trimesh_points, seed=1)
        t = time.perf_counter()
        trimesh.proximity.signed_distance(o.mesh, tp)
        ref = args.trimesh_points / (time.perf_counter() - t)
        rows.append([t_gen, *builds, *rates, ref])
        ours_last = rates[-len(impls)]
        print(
            f"{c:16s} {len(o.mesh.faces):6d} {t_gen:6.3f} "
            + " ".join(f"{v:14.2f}" for v in builds)
            + " "
            + " ".join(f"{v:14.3g}" for v in rates)
            + f" {ref:13.3g} {ours_last / ref:5.0f}x"
            f" {os.getloadavg()[0]:5.2f}",
            flush=True,
        )
    r = np.array(rows)
    med = np.median(r, axis=0)
    nb, nr = len(impls), len(impls) * len(threads)
    print(
        f"{'median':16s} {'':6s} {med[0]:6.3f} "
        + " ".join(f"{v:14.2f}" for v in med[1 : 1 + nb])
        + " "
        + " ".join(f"{v:14.3g}" for v in med[1 + nb : 1 + nb + nr])
        + f" {med[-1]:13.3g}"
    )
    for k, (name, _) in enumerate(impls):
        rate_cols = [1 + nb + i * nb + k for i in range(len(threads))]
        best = r[:, rate_cols].max(axis=1)
        slow = [f"{c} ({best[i]:.3g} pts/s)" for i, c in enumerate(cats) if best[i] < GOAL_RATE]
        long = [f"{c} ({r[i, 1 + k]:.2f} s)" for i, c in enumerate(cats) if r[i, 1 + k] > GOAL_BUILD]
        print(
            f"{name}: max build {r[:, 1 + k].max():.2f} s; min throughput (best thread count) {best.min():.3g} "
            f"pts/s; under {GOAL_RATE:.0e} pts/s: {', '.join(slow) or 'none'}; over {GOAL_BUILD:.0f} s build: "
            f"{', '.join(long) or 'none'}"
        )
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
