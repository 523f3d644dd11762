"""Re-check a built dataset from its files alone: stored verdicts, re-simulated verdicts, contact information.

Everything is recomputed from what a user has: `train.json` / `test.json`, the extras files, the object folder
and `build_summary.json` (for the success protocol and the quality filter the build used). The objects are
loaded back from their OBJ files, not regenerated, so the check also covers the written geometry.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from dexgys.build.builder import MAX_PENETRATION, passes_quality
from dexgys.data.contacts import contact_info
from dexgys.data.dataset import EXTRAS_FILE, record_key, split_path
from dexgys.data.records import RecordError, read_records
from dexgys.hands import load_hand
from dexgys.metrics import max_penetration
from dexgys.objects import load_object
from dexgys.sim.protocols import legacy_protocol
from dexgys.sim.runner import GraspTask, evaluate_tasks


@dataclass
class VerifyReport:
    """Counts of one verification; `mismatches` lists (split, index, what) for every disagreement."""

    records: int = 0
    stored_pass: int = 0  # stored metrics pass the build's filter
    verdict_same: int = 0  # re-simulated verdict (success and penetration bound) equals the stored one
    contacts_same: int = 0  # recomputed per-finger parts equal the stored ones
    mismatches: list[tuple[str, int, str]] = field(default_factory=list)

    def rates(self) -> dict[str, float]:
        """Fractions of records that agree."""
        n = max(self.records, 1)
        return {
            "stored_pass": self.stored_pass / n,
            "verdict_same": self.verdict_same / n,
            "contacts_same": self.contacts_same / n,
        }


def verify_dataset(
    root: str | Path,
    objects: str | Path | None = None,
    splits: tuple[str, ...] = ("train", "test"),
    limit: int | None = None,
    simulate: bool = True,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> VerifyReport:
    """Recompute every kept record's verdict and contact information and compare with the stored ones.

    The simulations run first, grouped by object over `workers` processes as the build ran them; `progress`
    then counts 2 steps a record (simulation, then the rest).
    """
    root = Path(root)
    objects = Path(objects) if objects is not None else root / "objects"
    summary_path = root / "build_summary.json"
    if not summary_path.is_file():
        raise RecordError(f"{summary_path}: missing; verify checks datasets made by `dexgys data build`")
    cfg = json.loads(summary_path.read_text()).get("config", {})
    hand = load_hand(cfg.get("hand", "shadow"))
    protocol, quality = legacy_protocol(cfg.get("protocol", "gravity6")), cfg.get("quality", "sim")
    work = []
    for split in splits:
        recs = read_records(split_path(root, split), dof=hand.dof)
        extras_path = root / EXTRAS_FILE.format(split=split)
        extras = json.loads(extras_path.read_text()) if extras_path.is_file() else {}
        for i, rec in enumerate(recs):
            extra = extras.get(record_key(rec))
            if extra is None:
                raise RecordError(f"{extras_path}: no entry for record {i} of {split} (obj_id {rec.obj_id})")
            work.append((split, i, rec, extra))
    if limit is not None:
        work = work[:limit]
    report = VerifyReport()
    steps = 2 * len(work) if simulate else len(work)
    sims: dict[int, dict[str, Any]] = {}
    if simulate and work:
        done = 0

        def tick(n: int) -> None:
            nonlocal done
            done += n
            if progress:
                progress(done, steps)

        tasks = [GraspTask(k, rec.obj_id, list(rec.dex_grasp)) for k, (_, _, rec, _) in enumerate(work)]
        for row in evaluate_tasks(
            hand.name, tasks, objects, protocol=protocol, workers=workers, metrics=False, progress=tick, stop_early=True
        ):
            sims[row["index"]] = row
    cache: dict[str, Any] = {}
    for k, (split, i, rec, extra) in enumerate(work):
        if rec.obj_id not in cache:
            cache[rec.obj_id] = load_object(rec.obj_id, root=objects)
        obj = cache[rec.obj_id]
        m = extra.get("metrics") or {}
        shallow = passes_quality(m, "penetration")
        stored = passes_quality(m, quality)
        report.records += 1
        report.stored_pass += stored
        if not stored:
            report.mismatches.append((split, i, "stored metrics fail the filter"))
        pose = torch.tensor([rec.dex_grasp], dtype=hand.dtype)
        if simulate:
            row = sims[k]
            pen = float(max_penetration(hand, pose, obj)[0])
            same = bool(row["success"]) == bool(m.get("success")) and (pen <= MAX_PENETRATION) == shallow
            report.verdict_same += same
            if not same:
                report.mismatches.append(
                    (
                        split,
                        i,
                        f"verdict: stored success {m.get('success')} pen "
                        f"{m.get('max_penetration')}, now {row['success']} {pen:.4f}",
                    )
                )
        got = contact_info(hand, pose, obj)[0].to_json()
        if got == extra.get("contacts"):
            report.contacts_same += 1
        else:
            report.mismatches.append((split, i, f"contacts: stored {extra.get('contacts')}, now {got}"))
        if progress:
            progress(steps - len(work) + k + 1, steps)
    return report
