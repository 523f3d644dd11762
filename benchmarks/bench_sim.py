"""Simulation benchmark: grasps per second of every protocol (dgb-fc, dgn-gravity6, dexgys-fc, dexgys-gravity6).

Run: .venv/bin/python benchmarks/bench_sim.py [--hand shadow] [--grasps 96] [--workers 2] [--protocol dgb-fc]
     [--config SIM.toml]   (e.g. a copy of the default with [settle] enabled = false: every step of every push)
     .venv/bin/python benchmarks/bench_sim.py --all [--grasps 48]    every protocol x hand, one table
     .venv/bin/python benchmarks/bench_sim.py --dgb-fixture [--grasps 186]
         dgb-fc on the validation fixture's grasps (tests/sim/fixtures/dgb_reference_shadow.json: a mix of
         passes and failures), beside DexGraspBench's own procedure (six replays of the closing, `replay=True`)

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

import dexgys  # noqa: E402,F401  (GL backend before mujoco)
from _timing import machine  # noqa: E402
from dexgys.sim.protocols import PROTOCOLS  # noqa: E402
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


def run_one(
    hand: str, protocol: str, n: int, workers: int, seed: int, config: str | None, objects: dict
) -> tuple[float, int, int]:
    """(seconds, grasps, held) of one protocol on n jittered reference wraps."""
    tasks = make_tasks(hand, n, seed, objects)
    t0 = time.perf_counter()
    rows = evaluate_tasks(hand, tasks, objects, protocol, workers=workers, config_path=config, metrics=False)
    return time.perf_counter() - t0, len(rows), sum(r["success"] for r in rows)


def dgb_fixture(n: int) -> None:
    """dgb-fc on the reference fixture's grasps, one process: the port's way and DexGraspBench's six replays."""
    from dexgys.hands import load_hand
    from dexgys.objects import make_object
    from dexgys.objects.generator import parse_object_id
    from dexgys.sim import load_sim_config
    from dexgys.sim.dgb import DgbFcSimulator

    grasps = json.loads((ROOT / "tests/sim/fixtures/dgb_reference_shadow.json").read_text())["grasps"][:n]
    cfg, hand = load_sim_config(), load_hand("shadow")
    objs = {g["obj_id"]: make_object(*parse_object_id(g["obj_id"])) for g in grasps}
    for o in objs.values():
        o.convex_parts()
    for replay in (False, True):
        t0, sims = time.perf_counter(), {}
        for g in grasps:
            if g["obj_id"] not in sims:
                sims = {g["obj_id"]: DgbFcSimulator(hand, objs[g["obj_id"]], cfg)}
            sims[g["obj_id"]].run(np.asarray(g["dex_grasp"]), replay=replay)
        dt = time.perf_counter() - t0
        how = "six replays of the closing (DexGraspBench's procedure)" if replay else "one closing, copied (dgb-fc)"
        print(f"dgb-fc, {how}: {len(grasps)} fixture grasps, 1 process, {dt:.1f} s -> {len(grasps) / dt:.2f} grasps/s")


def main() -> None:
    """Print grasps/s and the success rate for one configuration, or for every protocol and hand."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--hand", default="shadow")
    ap.add_argument("--grasps", type=int, default=96)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--protocol", default="dgb-fc", choices=PROTOCOLS)
    ap.add_argument("--all", action="store_true", help="every protocol x hand")
    ap.add_argument("--dgb-fixture", action="store_true", help="dgb-fc on the validation fixture, both ways")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default=None, help="simulation config TOML (default: the packaged one)")
    args = ap.parse_args()
    print(f"{machine()}; load average {os.getloadavg()[0]:.2f}")
    if args.dgb_fixture:
        dgb_fixture(args.grasps)
        return
    objects = reference_objects()
    for o in objects.values():
        o.convex_parts()  # decomposition cached on disk before timing
    runs = (
        [(h, p) for h in ("shadow", "allegro", "leap") for p in PROTOCOLS] if args.all else [(args.hand, args.protocol)]
    )
    print("| hand | protocol | grasps | workers | seconds | grasps/s | held |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for hand, protocol in runs:
        dt, n, ok = run_one(hand, protocol, args.grasps, args.workers, args.seed, args.config, objects)
        print(f"| {hand} | {protocol} | {n} | {args.workers} | {dt:.1f} | {n / dt:.2f} | {ok} |", flush=True)


if __name__ == "__main__":
    main()
