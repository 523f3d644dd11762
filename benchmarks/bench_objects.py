"""Objects benchmark: generation and SDF build time per object, SDF throughput vs trimesh (CPU).

Medians over repeats: build (--repeats builds) and forward+backward (2 * repeats - 1 runs).

Run: .venv/bin/python benchmarks/bench_objects.py [--categories mug,knife] [--points 200000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch
import trimesh

from dexgys.objects import categories, make_object
from dexgys.objects.sdf import SignedDistanceField, accuracy_queries


def main() -> None:
    """Print one row per category and the medians."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--categories", default="all")
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--trimesh-points", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3, help="builds per object (median); 2n-1 timed queries")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cats = categories() if args.categories == "all" else args.categories.split(",")
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    print(f"machine: {cpu}, {os.cpu_count()} cores visible, load {os.getloadavg()[0]:.2f}")
    print(f"torch {torch.__version__}, {args.threads} threads, {args.points} points (forward+backward)")
    print(f"{'category':16s} {'faces':>6s} {'gen s':>6s} {'build s':>7s} {'ours pts/s':>11s} "
          f"{'trimesh pts/s':>13s} {'ratio':>7s}")
    rows = []
    for c in cats:
        t = time.perf_counter()
        o = make_object(c, 0)
        t_gen = time.perf_counter() - t
        builds = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            sdf = SignedDistanceField(o.mesh)
            builds.append(time.perf_counter() - t)
        t_build = float(np.median(builds))
        pts = torch.from_numpy(accuracy_queries(o, args.points)).reshape(1, -1, 3)
        x = pts[:, :1000].clone().requires_grad_(True)
        sdf(x)[0].sum().backward()   # warm-up (device tensors cached)
        runs = []
        for _ in range(2 * args.repeats - 1):
            x = pts.clone().requires_grad_(True)
            t = time.perf_counter()
            d, n = sdf(x)
            d.sum().backward()
            runs.append(time.perf_counter() - t)
        ours = args.points / float(np.median(runs))
        tp = accuracy_queries(o, args.trimesh_points, seed=1)
        t = time.perf_counter()
        trimesh.proximity.signed_distance(o.mesh, tp)
        ref = args.trimesh_points / (time.perf_counter() - t)
        rows.append((t_gen, t_build, ours, ref))
        print(f"{c:16s} {len(o.mesh.faces):6d} {t_gen:6.3f} {t_build:7.2f} {ours:11.3g} {ref:13.3g} "
              f"{ours / ref:7.0f}x", flush=True)
    r = np.array(rows)
    med = np.median(r, axis=0)
    print(f"{'median':16s} {'':6s} {med[0]:6.3f} {med[1]:7.2f} {med[2]:11.3g} {med[3]:13.3g} "
          f"{med[2] / med[3]:7.0f}x")
    print(f"max build {r[:, 1].max():.2f} s; min throughput {r[:, 2].min():.3g} pts/s")


if __name__ == "__main__":
    main()
