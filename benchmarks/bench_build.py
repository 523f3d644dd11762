"""Dataset build time and yield (issue 6): `dexgys data build` run as n shards side by side, cold CoACD cache.

Run: .venv/bin/python benchmarks/bench_build.py [--preset small] [--shards 2] [--run 2] [--hand shadow]
     [--out benchmarks/out/build_small] [--warm]

Starts `--run` of the `--shards` shards (0/n .. run-1/n) as separate processes at once, each with one thread
and, unless --warm, an empty CoACD cache (XDG_CACHE_HOME pointed at a fresh folder, so every object is
decomposed), and prints the wall time, the objects and grasps done and kept, and the kept grasps per hour.
With --run < --shards only part of the preset is built (the shards' objects are dealt round-robin over the
categories), and the full build's time and kept count are extrapolated linearly: objects are independent,
so the full build on `--run` cores takes (shards / run) times as long.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import machine
from dexgys.build.builder import BuildConfig, DatasetBuilder, plan_objects


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--shards", type=int, default=2)
    ap.add_argument("--run", type=int, default=None, help="how many of the shards to run (default: all)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--warm", action="store_true", help="keep the user's CoACD cache")
    args = ap.parse_args()
    run = args.run or args.shards
    if not 1 <= run <= args.shards:
        sys.exit(f"--run must be between 1 and --shards ({args.shards}), got {run}")
    out = args.out or Path("benchmarks/out") / f"build_{args.hand}_{args.preset}"
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if not args.warm:
        env["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="dexgys-bench-cache-")
    cmd = [
        sys.executable,
        "-m",
        "dexgys.cli.main",
        "data",
        "build",
        "--hand",
        args.hand,
        "--preset",
        args.preset,
        "--out",
        str(out),
    ]
    out.mkdir(parents=True, exist_ok=True)
    # Each shard's progress bars go to a log file: a pipe read only at the end would fill and stall a long build.
    logs = [out / f"bench_shard{i}of{args.shards}.log" for i in range(run)]
    t0 = time.perf_counter()
    procs = []
    for i, log in enumerate(logs):
        with log.open("w") as fh:
            procs.append(
                subprocess.Popen(cmd + ["--shard", f"{i}/{args.shards}"], env=env, stdout=subprocess.DEVNULL, stderr=fh)
            )
    codes = [p.wait() for p in procs]
    wall = time.perf_counter() - t0
    for code, log in zip(codes, logs):
        if code != 0:
            sys.exit(f"a shard failed (exit {code}), see {log}:\n{log.read_text()[-2000:]}")
    cfg = BuildConfig(out=out, hand=args.hand, preset=args.preset)
    counts = DatasetBuilder(cfg).stage_counts()
    total = len(plan_objects(cfg))
    scale = total / max(counts["objects"], 1)
    kept = counts["passed_quality"]
    rate = kept / wall * 3600
    print(f"machine: {machine()}")
    print(
        f"dexgys data build --hand {args.hand} --preset {args.preset}: {run} of {args.shards} shards side by side, "
        f"{'warm' if args.warm else 'cold'} CoACD cache"
    )
    print(
        f"objects {counts['objects']}/{total}, human {counts['human']}, robot {counts['robot']}, "
        f"kept {kept} ({100 * kept / max(counts['robot'], 1):.1f} %)"
    )
    print(
        f"wall {wall / 60:.1f} min, {wall / max(counts['objects'], 1) * run:.1f} s per object per shard, "
        f"{rate:.0f} kept grasps per hour on {run} cores"
    )
    if counts["objects"] < total:
        print(f"full preset, extrapolated: {wall * scale / 60:.0f} min on {run} cores, about {kept * scale:.0f} kept")
    (out / "bench_build.json").write_text(
        json.dumps(
            {
                "wall_s": wall,
                "shards": args.shards,
                "run": run,
                "counts": counts,
                "total_objects": total,
                "machine": machine(),
                "warm": args.warm,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
