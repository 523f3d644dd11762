"""Grasp trajectories: waypoints, the robot's limits, the file's round trip and the object pose argument."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tests.sim.conftest import load_references

from dexgys.hands import load_hand
from dexgys.robot.naming import TrajectoryError
from dexgys.robot.trajectory import (
    PHASES,
    TrajectoryConfig,
    build_trajectory,
    parse_object_pose,
    read_trajectory,
    trajectory_document,
)
from dexgys.sim.config import load_sim_config

WORLD = parse_object_pose("0.5,0.1,0.8,0.9238795,0,0,0.3826834")  # 45 deg about z


@pytest.fixture(scope="module")
def setup():
    hand = load_hand("shadow")
    cfg = load_sim_config()
    rec = next(r for r in load_references("shadow") if r["obj_id"] == "R_cylinder" and r["kind"] == "wrap")
    return hand, cfg, np.asarray(rec["dex_grasp"], dtype=float)


def test_waypoints_follow_dgb_fc_rule(setup) -> None:
    hand, cfg, pose = setup
    tcfg = TrajectoryConfig.from_sim_config(cfg)
    t = build_trajectory(hand, pose, WORLD, tcfg, cfg.actuation_for("shadow"))
    assert [w.phase for w in t.waypoints] == list(PHASES)
    assert [w.time for w in t.waypoints] == pytest.approx([0.0, 2.0, 3.0, 4.0, 4.5])
    grasp, pre, approach = t.waypoint("grasp"), t.waypoint("pregrasp"), t.waypoint("approach")
    # The wrist in the world is the object's pose times the grasp's wrist (object frame).
    want = WORLD[:3, :3] @ pose[:3] + WORLD[:3, 3]
    assert grasp.position == pytest.approx(want)
    assert pre.position == pytest.approx(want) and t.waypoint("reach").position == pytest.approx(want)
    facing = Rotation.from_quat(grasp.quat_wxyz, scalar_first=True).apply(hand.config.palm_normal)
    assert approach.position == pytest.approx(want - 0.10 * facing)
    assert np.allclose(approach.q, 0.0)  # the shadow hand comes in open (its open_pose is all zeros)
    # Pregrasp 0.9 x grasp wherever no limit is in the way; every clip is named by the robot's joint names.
    clipped_pre = {c["joint"] for c in t.clipped if c["phase"] == "pregrasp"}
    assert not clipped_pre
    assert pre.q == pytest.approx(0.9 * grasp.q, abs=1e-3)
    for c in t.clipped:
        assert c["joint"].startswith("rh_") and c["lower"] <= c["sent"] <= c["upper"]
        assert c["wanted"] < c["lower"] or c["wanted"] > c["upper"]


def test_sample_interpolates_between_waypoints(setup) -> None:
    hand, cfg, pose = setup
    t = build_trajectory(hand, pose, WORLD, TrajectoryConfig(), cfg.actuation_for("shadow"))
    a, r = t.waypoint("approach"), t.waypoint("reach")
    pos, quat, q = t.sample(1.0)
    assert pos == pytest.approx(0.5 * (a.position + r.position))
    pos, quat, q = t.sample(3.5)
    assert q == pytest.approx(0.5 * (t.waypoint("pregrasp").q + t.waypoint("grasp").q))
    assert t.sample(99.0)[2] == pytest.approx(t.waypoint("squeeze").q)


def test_document_round_trip(setup) -> None:
    hand, cfg, pose = setup
    tcfg = TrajectoryConfig()
    t = build_trajectory(hand, pose, WORLD, tcfg, cfg.actuation_for("shadow"), index=3, meta={"obj_id": "R_cylinder"})
    doc = json.loads(json.dumps(trajectory_document(hand, [t], WORLD, tcfg, source="g.json")))
    assert doc["robot"]["actuator_joints"]["rh_A_FFJ0"] == ["rh_FFJ2", "rh_FFJ1"]
    point = doc["grasps"][0]["points"][3]
    assert point["phase"] == "grasp" and len(point["joints"]) == 22 and len(point["actuators"]) == 18
    lo, hi = np.array(doc["robot"]["joint_limits"]["lower"]), np.array(doc["robot"]["joint_limits"]["upper"])
    for p in doc["grasps"][0]["points"]:
        assert (np.array(p["joints"]) >= lo - 1e-9).all() and (np.array(p["joints"]) <= hi + 1e-9).all()
    back = read_trajectory(doc, hand, 0)
    assert back.index == 3 and back.meta["obj_id"] == "R_cylinder"
    for w0, w1 in zip(t.waypoints, back.waypoints):
        assert w0.phase == w1.phase and w1.q == pytest.approx(w0.q) and w1.position == pytest.approx(w0.position)
    with pytest.raises(TrajectoryError, match="for hand 'shadow' with other joint names"):
        read_trajectory(doc, load_hand("allegro"))
    with pytest.raises(TrajectoryError, match="IndexError"):
        read_trajectory(doc, hand, 5)
    del doc["grasps"][0]["points"][0]["wrist"]
    with pytest.raises(TrajectoryError, match="KeyError"):
        read_trajectory(doc, hand, 0)


def test_bad_pose_and_config_are_refused(setup) -> None:
    hand, cfg, pose = setup
    with pytest.raises(TrajectoryError, match="pose must be 28 finite numbers"):
        build_trajectory(hand, pose[:10], WORLD, TrajectoryConfig(), cfg.actuation_for("shadow"))
    with pytest.raises(TrajectoryError, match="close_time must be > 0 s"):
        TrajectoryConfig(close_time=0.0)
    with pytest.raises(TrajectoryError, match="approach_distance must be a finite number"):
        TrajectoryConfig(approach_distance=float("nan"))


def test_object_pose_argument(tmp_path) -> None:
    assert parse_object_pose("1,2,3")[:3, 3] == pytest.approx([1, 2, 3])
    m = parse_object_pose("0,0,0,0,0,0,1")
    assert m[:3, :3] == pytest.approx(np.diag([-1.0, -1.0, 1.0]))
    f = tmp_path / "pose.json"
    f.write_text(json.dumps({"matrix": WORLD.tolist()}))
    assert parse_object_pose(str(f)) == pytest.approx(WORLD)
    f.write_text(json.dumps({"position": [0, 0, 1]}))
    assert parse_object_pose(str(f))[2, 3] == 1.0
    for text, match in [
        ("1,2", "2 numbers"),
        ("a,b,c", "not numbers"),
        ("0,0,0,2,0,0,0", "norm 2"),
        ("1,nan,2", "non-finite"),
        (str(tmp_path / "none.json"), "no such file"),
    ]:
        with pytest.raises(TrajectoryError, match=match):
            parse_object_pose(text)
    f.write_text(json.dumps({"matrix": (2 * np.eye(4)).tolist()}))
    with pytest.raises(TrajectoryError, match="not a rotation"):
        parse_object_pose(str(f))
