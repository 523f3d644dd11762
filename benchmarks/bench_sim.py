"""Simulation benchmark: grasps per second of the full six-direction `fc` test (and `gravity6`) on all cores.

Run: .venv/bin/python benchmarks/bench_sim.py [--hand shadow] [--grasps 96] [--workers 2] [--protocol fc]
     [--config SIM.toml]   (e.g. a copy of the default with [settle] enabled = false: every step of every push)

Grasps: the hand's reference wraps (tests/sim/fixtures, procedural bottle and cylinder), each repeated with
small seeded jitter (1 mm translation, 0.02 rad joints) so that most hold and run all six pushes to the end
(the slow case: a grasp that slips stops early). Objects are built and decomposed (CoACD, cached) before the
clock starts; model compilation inside the workers is timed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _timing import machine  # noqa: E402

import dexgys  # noqa: E402,F401  (GL backend before mujoco)
from dexgys.sim.reference import reference_objects  # noqa: E402
from dexgys.sim.runner import GraspTask, evaluate_tasks  # noqa: E402


def make_tasks(hand: str, n: int, seed: int, objects: dict) -> list[GraspTask]:
    """n jittered copies of the hand's reference wraps on the procedural bottle and the cylinder."""
    refs = json.loads((ROOT / "tests" / "sim" / "fixtures" / f"reference_{hand}.json").read_text())
    wraps = [r for r in refs if r["kind"] == "wrap" and r["obj_id"] != "R_mug"]
    rng = np.random.default_rng(seed)
    tasks = []
    for i in range(n):
        r = wraps[i % len(wraps)]
        pose = np.array(r["dex_grasp"])
        pose[:3] += rng.normal(0, 0.001, 3)
        pose[6:] += rng.normal(0, 0.02, len(pose) - 6)
        tasks.append(GraspTask(i, r["obj_id"], pose.tolist()))
    return tasks


def main() -> None:
    """Print grasps/s and the success rate for one configuration."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--grasps", type=int, default=96)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--protocol", default="fc", choices=["fc", "gravity6"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default=None, help="simulation config TOML (default: the packaged one)")
    args = ap.parse_args()
    objects = reference_objects()
    for o in objects.values():
        o.convex_parts()  # decomposition cached on disk before timing
    tasks = make_tasks(args.hand, args.grasps, args.seed, objects)
    t0 = time.perf_counter()
    rows = evaluate_tasks(args.hand, tasks, objects, args.protocol, workers=args.workers, config_path=args.config,
                          metrics=False)
    dt = time.perf_counter() - t0
    ok = sum(r["success"] for r in rows)
    load = os.getloadavg()[0]
    print(f"{machine()}; load average {load:.2f}")
    print(f"{args.hand} {args.protocol}: {len(rows)} grasps, {args.workers} workers, {dt:.1f} s -> "
          f"{len(rows) / dt:.2f} grasps/s; success {ok}/{len(rows)}")


if __name__ == "__main__":
    main()
