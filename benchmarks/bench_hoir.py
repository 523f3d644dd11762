"""HOIR benchmark in the form of DexGYS Table 4, on synthesised human grasps, for Shadow, Allegro and LEAP.

Run: .venv/bin/python benchmarks/bench_hoir.py [--per-category 2] [--grasps-per-object 14] [--hands shadow,allegro,leap]
     [--workers 2] [--human benchmarks/out/hoir_human.json] [--threads 1] [--out benchmarks/out/hoir.json]

Synthesises (or reuses, when --human exists with the same settings) a fixed set of human grasps on procedural
objects of every category (seeds 0..per-category-1), then retargets them with each ablation of HOIR:
step 1, step 2, steps 1+2, steps 1+2+3, all in one stage, w/o fixed translation.
Con. = mean over object points of the squared difference of DexGYS contact maps (human hand vs robot hand,
2048 object points, 1024 hand surface points each), averaged over grasps; Q1 and Pen. (cm) from dexgys.metrics.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import asdict
from pathlib import Path

import torch

from dexgys.metrics import contact_distance, contact_map, grasp_q1, max_penetration
from dexgys.objects import categories
from dexgys.objects.generator import object_id
from dexgys.synthesis.hoir import HOIR
from dexgys.synthesis.human import SynthesisConfig
from dexgys.synthesis.parallel import ObjectSpec, synthesize_objects
from dexgys.synthesis.pipeline import ObjectStore, finger_part_distance_list, object_points
from dexgys.synthesis.records import load_human_records, write_json_atomic

ROWS = [
    ("step 1", (1,), "three_stage"),
    ("step 2", (2,), "three_stage"),
    ("steps 1+2", (1, 2), "three_stage"),
    ("steps 1+2+3", (1, 2, 3), "three_stage"),
    ("all in one stage", (1, 2, 3), "one_stage"),
    ("w/o fixed translation", (1, 2, 3), "free_translation"),
]
CMAP_POINTS, CMAP_SEED = 2048, 5


def synthesise(args: argparse.Namespace, path: Path) -> tuple[list[dict], float]:
    """The human grasp set (cached in `path`) and the synthesis rate in accepted grasps/s (nan if cached).

    `--workers` processes (one thread each) share the objects; the set is the same for any number of them.
    """
    settings = {
        "per_category": args.per_category,
        "grasps_per_object": args.grasps_per_object,
        "seed": args.seed,
        "config": asdict(SynthesisConfig()),
    }
    if path.is_file():
        doc = json.loads(path.read_text())
        if doc.get("settings") == settings:
            return doc["grasps"], float(doc.get("rate", "nan"))
    specs = [ObjectSpec(object_id(cat, s)) for cat in categories() for s in range(args.per_category)]

    def done(i: int, got: list[dict]) -> None:
        print(f"  {specs[i].obj_id}: {len(got):3d} grasps", flush=True)

    t0 = time.perf_counter()
    per_obj = synthesize_objects(specs, args.grasps_per_object, seed=args.seed, workers=args.workers, on_done=done)
    recs = [g for got in per_obj for g in got]
    rate = len(recs) / (time.perf_counter() - t0)
    write_json_atomic(path, {"settings": settings, "rate": rate, "workers": args.workers, "grasps": recs})
    return recs, rate


def evaluate(
    hoir: HOIR, poses: torch.Tensor, ids: list[str], store: ObjectStore, human_maps: torch.Tensor
) -> dict[str, float]:
    """Con., Q1 and Pen. (cm) of robot poses, grasps grouped by object for the metrics."""
    op = object_points(ids, store, CMAP_POINTS, CMAP_SEED)
    robot_pts = torch.cat(
        [hoir.robot.surface_points(poses[s : s + 64], n=1024, seed=0) for s in range(0, len(ids), 64)]
    )
    maps = contact_map(op, robot_pts)
    con = contact_distance(maps, human_maps, reduction="mean")
    q1 = torch.zeros(len(ids))
    pen = torch.zeros(len(ids))
    by_obj: dict[str, list[int]] = {}
    for i, o in enumerate(ids):
        by_obj.setdefault(o, []).append(i)
    for o, idx in by_obj.items():
        obj = store.get(o)
        p = poses[idx]
        pen_o = max_penetration(hoir.robot, p, obj)
        pen[idx] = pen_o
        q1[idx] = grasp_q1(hoir.robot, p, obj, penetration=pen_o)
    return {"con": float(con.mean()), "q1": float(q1.mean()), "pen_cm": float(pen.mean() * 100)}


def consistency(hoir: HOIR, poses: torch.Tensor, recs: list[dict], store: ObjectStore, threshold: float) -> float:
    """Fraction of grasps where every mapped finger touching a part in the human grasp touches it on the robot."""
    ids = [r["obj_id"] for r in recs]
    dist = finger_part_distance_list(hoir, poses, ids, store)
    ok = 0
    for r, d in zip(recs, dist):
        parts = store.get(r["obj_id"]).part_names
        good = True
        for rf, hf in hoir.mapping.fingers.items():
            part = r["contacts"].get(hf)
            if part is None or rf not in hoir.robot.finger_names:
                continue
            if float(d[hoir.robot.finger_names.index(rf), parts.index(part)]) > threshold:
                good = False
                break
        ok += good
    return ok / max(len(recs), 1)


def main() -> None:
    """Print the Table-4-form rows for each hand, consistency and throughput; write a JSON summary."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-category", type=int, default=2)
    ap.add_argument("--grasps-per-object", type=int, default=14)
    ap.add_argument("--hands", default="shadow,allegro,leap")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=int(os.environ.get("OMP_NUM_THREADS", "1")))
    ap.add_argument("--workers", type=int, default=2, help="synthesis processes (one thread each)")
    ap.add_argument("--human", default="benchmarks/out/hoir_human.json")
    ap.add_argument("--out", default="benchmarks/out/hoir.json")
    ap.add_argument("--sheet", default="benchmarks/out/hoir_sheet.png", help="picture of a few grasps ('' = none)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, load {os.getloadavg()[0]:.2f}")
    recs, rate = synthesise(args, Path(args.human))
    print(
        f"human grasps: {len(recs)} on {len({r['obj_id'] for r in recs})} objects; synthesis {rate:.2f} accepted/s "
        f"({args.workers} processes)"
    )
    batch = load_human_records(args.human)
    store = ObjectStore(None)
    ids = [r["obj_id"] for r in recs]
    from dexgys.hands import load_hand

    human = load_hand("human")
    op = object_points(ids, store, CMAP_POINTS, CMAP_SEED)
    hpts = torch.cat([human.surface_points(batch.poses[s : s + 64], n=1024, seed=0) for s in range(0, len(ids), 64)])
    human_maps = contact_map(op, hpts)
    sheet_rows = sorted({r["obj_id"]: i for i, r in enumerate(recs)}.values())[:: max(1, len(recs) // 300)][:6]
    sheet_poses = []
    summary: dict = {
        "grasps": len(recs),
        "synthesis_rate": rate,
        "synthesis_workers": args.workers,
        "threads": args.threads,
        "hands": {},
    }
    for hand in args.hands.split(","):
        hoir = HOIR(hand)
        obj_pts = object_points(ids, store, hoir.cfg.object_points, 0)
        hoir.retarget(batch.poses[:4], batch.keypoints[:4], obj_pts[:4])  # warm-up
        rows = {}
        print(f"\n{hand}: | row | Con. | Q1 | Pen. (cm) | s |")
        for name, steps, mode in ROWS:
            t0 = time.perf_counter()
            poses = hoir.retarget_batched(batch.poses, batch.keypoints, obj_pts, steps, mode)
            dt = time.perf_counter() - t0
            m = evaluate(hoir, poses, ids, store, human_maps)
            m["seconds"] = dt
            m["grasps_per_s"] = len(ids) / dt
            if name == "steps 1+2+3":
                m["consistency_1cm"] = consistency(hoir, poses, recs, store, 0.01)
                m["consistency_5mm"] = consistency(hoir, poses, recs, store, 0.005)
            rows[name] = m
            print(f"| {name} | {m['con']:.4f} | {m['q1']:.3f} | {m['pen_cm']:.3f} | {dt:.1f} |", flush=True)
        full = rows["steps 1+2+3"]
        print(
            f"{hand}: full HOIR {full['grasps_per_s']:.1f} grasps/s; contact parts kept in "
            f"{100 * full['consistency_1cm']:.1f}% of grasps (1 cm), {100 * full['consistency_5mm']:.1f}% (5 mm)"
        )
        summary["hands"][hand] = rows
        if args.sheet:
            res = hoir.retarget(batch.poses[sheet_rows], batch.keypoints[sheet_rows], obj_pts[sheet_rows])
            sheet_poses.append((hoir.robot, res.final))
    if args.sheet and sheet_poses:
        from dexgys.viz.render import retarget_sheet, save_png

        img = retarget_sheet(
            [store.get(ids[i]) for i in sheet_rows],
            human,
            batch.poses[sheet_rows],
            [h for h, _ in sheet_poses],
            [p for _, p in sheet_poses],
            size=256,
        )
        save_png(img, args.sheet)
        print(f"wrote {args.sheet}")
    write_json_atomic(args.out, summary)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
