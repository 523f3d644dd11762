"""summarize / format_table: the rates and the table of a batch of grasp-test rows, invalid inputs apart."""

from __future__ import annotations

from dexgys.sim.runner import INVALID_RECORD, MISSING_OBJECT, failed_record
from dexgys.sim.summary import INVALID_REASONS, format_table, summarize


def _row(i: int, success: bool, q1: float, pen: float | None, reason: str | None = None) -> dict:
    return {
        "index": i,
        "success": success,
        "q1": q1,
        "max_penetration": pen,
        "failure_reason": reason,
        "success_any": success,
        "success_all": False,
    }


def test_rates_leave_the_invalid_inputs_out_of_the_simulated_rate() -> None:
    rows = [
        _row(0, True, 0.2, 0.001),
        _row(1, False, 0.0, 0.003, "slipped"),
        failed_record(2, "P1", INVALID_RECORD, "bad", "dgb-fc"),
        failed_record(3, "P2", MISSING_OBJECT, "x", "dgb-fc"),
    ]
    s = summarize(rows, invalid=2)
    assert s["grasps"] == 4 and s["invalid_inputs"] == 2
    assert s["success_rate"] == 0.25 and s["simulated_success_rate"] == 0.5
    assert abs(s["mean_q1"] - 0.05) < 1e-12 and abs(s["mean_max_penetration_cm"] - 0.2) < 1e-12
    assert list(s["failures"]) == ["invalid_record", "missing_object", "slipped"]  # by count, then by name
    assert s["success_any_rate"] == 0.5 and s["success_all_rate"] == 0.0  # among the simulated rows only
    assert set(INVALID_REASONS) >= {INVALID_RECORD, MISSING_OBJECT}


def test_metrics_not_computed_and_the_table() -> None:
    s = summarize([_row(0, True, 0.0, None)])
    assert s["mean_q1"] is None and s["mean_max_penetration_cm"] is None
    table = format_table(s, "shadow", "dgn-gravity6", aggregate="any").splitlines()
    assert table[0] == "-" * len(max(table, key=len)) == table[-1]
    assert "hand                        shadow" in table
    assert "success rate                100.00 % (any of six directions)" in table
    assert "  any of six directions     100.00 %" in table
    assert "mean Q1                     not computed" in table
    assert not any("invalid inputs" in line for line in table)


def test_empty_batch() -> None:
    s = summarize([])
    assert s["success_rate"] == 0.0 and s["simulated_success_rate"] is None and s["failures"] == {}
