"""dexgys.sim.runner: the `prepare` step that changes each object's grasps before their test; torch threads."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tests.sim.conftest import load_references

from dexgys.sim.runner import ERROR, GraspTask, evaluate_tasks


@pytest.fixture(scope="module")
def cylinder_tasks(ref_objects):
    refs = {r["kind"]: r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"}
    obj = ref_objects["R_cylinder"]
    tasks = [GraspTask(i, "R_cylinder", refs[k]["dex_grasp"]) for i, k in enumerate(["far", "wrap"])]
    return tasks, {"R_cylinder": obj}


class _Swap:
    """Tests each grasp as the other one: the far grasp becomes the wrap and back."""

    def __call__(self, hand, asset, poses: np.ndarray) -> np.ndarray:
        return poses[::-1].copy()


def test_prepared_poses_are_the_ones_tested(cylinder_tasks) -> None:
    tasks, source = cylinder_tasks
    plain = evaluate_tasks("shadow", tasks, source, workers=1, metrics=False)
    assert [r["success"] for r in plain] == [False, True]
    assert all("input_pose" not in r for r in plain)
    swapped = evaluate_tasks("shadow", tasks, source, workers=1, metrics=True, prepare=_Swap())
    assert [r["success"] for r in swapped] == [True, False]
    for row, task, other in zip(swapped, tasks, tasks[::-1]):
        assert row["input_pose"] == task.pose and row["pose"] == other.pose
    # The metrics are those of the tested pose too: the wrap touches, the far grasp does not.
    assert swapped[0]["q1"] > 0.05 and swapped[1]["q1"] == 0.0


class _Broken:
    def __call__(self, hand, asset, poses: np.ndarray) -> np.ndarray:
        raise RuntimeError("no settling today")


class _Short:
    def __call__(self, hand, asset, poses: np.ndarray) -> np.ndarray:
        return poses[:1]


@pytest.mark.parametrize(("prepare", "words"), [(_Broken(), "no settling today"), (_Short(), "returned shape")])
def test_a_failing_prepare_fails_its_object_only(cylinder_tasks, prepare, words) -> None:
    tasks, source = cylinder_tasks
    rows = evaluate_tasks("shadow", tasks, source, workers=1, metrics=False, prepare=prepare)
    assert [r["index"] for r in rows] == [0, 1]
    for row, task in zip(rows, tasks):
        assert not row["success"] and row["failure_reason"] == ERROR
        assert "preparing the grasps failed" in row["detail"] and words in row["detail"]
        assert row["input_pose"] == task.pose


def test_simulating_in_process_keeps_the_callers_torch_threads(cylinder_tasks) -> None:
    """One worker runs the groups in this process at one thread; the caller's count comes back after."""
    tasks, source = cylinder_tasks
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        evaluate_tasks("shadow", tasks[:1], source, workers=1, metrics=False)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
