"""Speed of the Table 1 distribution metrics: P-FID (dexgys PointNet) and FID (dexgys CNN) features of 1000 grasps.

Grasps: the first --grasps records of datasets/shadow-default/test.json (cycled if fewer), on their objects.
Prints, per metric, the median wall time of building the network inputs + running the shipped network
(`Table1Features.features(..., keys=(key,))`), of both at once, and of building both inputs alone (clouds and
renders, `Table1Features.inputs`), at --threads threads (default 1).
Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_features.py
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
import dexgys  # noqa: F401,E402  (sets the GL backend before mujoco loads)
from _timing import machine  # noqa: E402
from dexgys.hands import load_hand  # noqa: E402
from dexgys.metrics import FID_KEY, METRIC_NAMES, PFID_KEY, Table1Features  # noqa: E402
from dexgys.objects import load_object  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    """Time the feature extraction and print the medians."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REPO / "datasets" / "shadow-default"))
    ap.add_argument("--grasps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    data = Path(args.data)
    recs = json.loads((data / "test.json").read_text())
    recs = [recs[i % len(recs)] for i in range(args.grasps)]
    root = data / "objects"
    objects = {
        o: load_object(o, root=str(root)) if root.is_dir() else load_object(o)
        for o in sorted({r["obj_id"] for r in recs})
    }
    poses = torch.tensor([r["dex_grasp"] for r in recs], dtype=torch.float32)
    objs = [objects[r["obj_id"]] for r in recs]
    hand = load_hand("shadow")
    metric = Table1Features(hand)
    metric.features(poses[:64], objs[:64])  # warm-up: hand surface samples, first-call allocations
    print(f"{args.grasps} grasps on {len(objects)} objects; {machine()}")
    runs = [
        (METRIC_NAMES[PFID_KEY], lambda: metric.features(poses, objs, keys=(PFID_KEY,))),
        (METRIC_NAMES[FID_KEY], lambda: metric.features(poses, objs, keys=(FID_KEY,))),
        ("both", lambda: metric.features(poses, objs)),
        ("inputs only (both)", lambda: metric.inputs(poses, objs)),
    ]
    for label, fn in runs:
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        print(f"{label:<26} {med:6.2f} s  ({1e3 * med / args.grasps:.2f} ms / grasp, median of {args.repeat})")


if __name__ == "__main__":
    main()
