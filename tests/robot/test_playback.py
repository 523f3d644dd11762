"""An exported trajectory played in MuJoCo through the hand's actuators ends in the grasp the evaluation tested."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests.sim.conftest import load_references

from dexgys.cli.main import main
from dexgys.hands import load_hand
from dexgys.robot.playback import play
from dexgys.robot.trajectory import parse_object_pose, read_trajectory
from dexgys.sim.coupled import map_onto_hand
from dexgys.sim.dgb import DgbFcSimulator, single_pose_qpos

POSE = "0.5,0.1,0.8,0.9238795,0,0,0.3826834"  # the object 45 deg about z, somewhere in the robot's world


@pytest.mark.parametrize("name", ["shadow", "allegro"])
def test_played_trajectory_finds_the_evaluated_grasp(name: str, tmp_path: Path, ref_objects, sim_config) -> None:
    rec = next(r for r in load_references(name) if r["obj_id"] == "R_cylinder" and r["kind"] == "wrap")
    grasps = tmp_path / "g.json"
    grasps.write_text(json.dumps([rec]))
    out = tmp_path / "traj.json"
    # Short phases keep the test quick; the motion is the same.
    assert (
        main(
            [
                "export-trajectory",
                str(grasps),
                "--hand",
                name,
                "--object-pose",
                POSE,
                "--out",
                str(out),
                "--approach-time",
                "0.5",
                "--preshape-time",
                "0.4",
                "--close-time",
                "0.4",
                "--squeeze-time",
                "0.2",
            ]
        )
        == 0
    )
    hand = load_hand(name)
    traj = read_trajectory(json.loads(out.read_text()), hand, 0)
    obj = ref_objects["R_cylinder"]
    states = play(traj, hand, obj, parse_object_pose(POSE), sim_config, "hull")
    assert [s.phase for s in states] == ["approach", "reach", "pregrasp", "grasp", "squeeze"]

    # The evaluation (dgb-fc) of the same record, on the object at its origin: success, and its hand after
    # closing (pregrasp -> grasp -> squeeze).
    sim = DgbFcSimulator(hand, obj, sim_config, "hull")
    pose = np.asarray(rec["dex_grasp"], dtype=float)
    res = sim.run(pose)
    assert res.success
    mapped, _ = map_onto_hand(hand, pose, sim_config.actuation_for(name))
    sim._close(single_pose_qpos(hand, mapped, sim_config))
    tested_q = sim.data.qpos[sim.scene.hand_qadr]
    from dexgys.sim.dgb import delta_qpos

    tested_moved, tested_turned = delta_qpos(np.array([0, 0, 0, 1.0, 0, 0, 0]), sim.data.qpos[-7:])

    end = states[-1]
    assert set(end.contacts) == set(res.contacts)  # the same links hold the object
    assert np.abs(end.q - tested_q).max() < 0.1  # rad: the same squeezed hand
    # The object moves while the hand closes as much as it does in the test (which starts at the pregrasp).
    assert abs(end.object_moved - tested_moved) < 0.005 and abs(end.object_turned - tested_turned) < 3.0
    assert end.object_turned < sim_config.dgb_fc.max_rotation
    grasp = states[3]
    assert np.linalg.norm(grasp.root_in_object[:3, 3] - mapped[:3]) < 0.01  # the wrist where the grasp puts it
