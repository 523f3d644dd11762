"""The summary of a batch of grasp-test rows (what `dexgys evaluate-grasps` prints): rates, Q1, penetration, failures.

A row is what `dexgys.sim.runner` returns per grasp (`evaluate_tasks`, or `failed_record` for a grasp that could
not be simulated). Rows of invalid inputs (a bad record, a missing or broken object) are counted apart: they are
failures of the batch, but not of the simulated grasps.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from dexgys.sim.runner import INVALID_RECORD, MISSING_OBJECT, OBJECT_ERROR

# The failure reasons of rows that were never simulated (invalid inputs).
INVALID_REASONS = (INVALID_RECORD, MISSING_OBJECT, OBJECT_ERROR)


def summarize(rows: list[dict[str, Any]], invalid: int = 0) -> dict[str, Any]:
    """Success rate, mean Q1, mean max penetration (cm) and failure counts of result rows.

    The two metrics are None when they were not computed (`--no-metrics`: no row has a penetration); among
    computed rows, one that could not be simulated (a bad record) counts as Q1 0. `invalid` of the rows are
    invalid inputs (not simulated); `simulated_success_rate` leaves them out.
    """
    n = len(rows)
    pens = [r["max_penetration"] for r in rows if r.get("max_penetration") is not None]
    reasons = Counter(r["failure_reason"] for r in rows if not r["success"])
    wins = sum(bool(r["success"]) for r in rows)
    simulated = n - invalid
    out = {
        "grasps": n,
        "invalid_inputs": invalid,
        "success_rate": wins / n if n else 0.0,
        "simulated_success_rate": wins / simulated if simulated > 0 else None,
        "mean_q1": sum(float(r.get("q1") or 0.0) for r in rows) / n if pens else None,
        "mean_max_penetration_cm": 100.0 * sum(pens) / len(pens) if pens else None,
        "failures": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], str(kv[0])))),
    }
    if simulated > 0 and any("success_any" in r for r in rows):
        sim_rows = [r for r in rows if r.get("failure_reason") not in INVALID_REASONS]
        out["success_any_rate"] = sum(bool(r.get("success_any")) for r in sim_rows) / max(1, len(sim_rows))
        out["success_all_rate"] = sum(bool(r.get("success_all")) for r in sim_rows) / max(1, len(sim_rows))
    return out


def format_table(summary: dict[str, Any], hand: str, protocol: str, aggregate: str | None = None) -> str:
    """The summary as a small text table; `aggregate` ("any"/"all") says what a gravity6 success counts."""
    counted = {"any": " (any of six directions)", "all": " (all six directions)"}.get(aggregate or "", "")
    lines = [
        f"{'hand':<28}{hand}",
        f"{'protocol':<28}{protocol}",
        f"{'grasps':<28}{summary['grasps']}",
    ]
    invalid = int(summary.get("invalid_inputs") or 0)
    if invalid:
        lines.append(f"{'  invalid inputs':<28}{invalid} (not simulated; counted as failures below)")
    lines.append(f"{'success rate':<28}{100 * summary['success_rate']:.2f} %{counted}")
    if invalid and summary.get("simulated_success_rate") is not None:
        lines.append(f"{'  of the simulated':<28}{100 * summary['simulated_success_rate']:.2f} %")
    if aggregate and "success_any_rate" in summary:
        lines.append(f"{'  any of six directions':<28}{100 * summary['success_any_rate']:.2f} %")
        lines.append(f"{'  all six directions':<28}{100 * summary['success_all_rate']:.2f} %")
    q1, pen = summary["mean_q1"], summary["mean_max_penetration_cm"]
    lines.append(f"{'mean Q1':<28}" + (f"{q1:.4f}" if q1 is not None else "not computed"))
    lines.append(f"{'mean max penetration':<28}" + (f"{pen:.3f} cm" if pen is not None else "not computed"))
    for reason, count in summary["failures"].items():
        lines.append(f"{'  failed: ' + str(reason):<28}{count}")
    width = max(len(s) for s in lines)
    return "\n".join(["-" * width, *lines, "-" * width])
