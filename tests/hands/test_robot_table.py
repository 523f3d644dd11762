"""The `[robot]` table of a hand config: the real hand's joint and actuator names, checked on loading."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from dexgys.hands import HandConfigError, load_config
from dexgys.hands.config import parse_config


def _data(name: str) -> dict:
    return tomllib.loads(Path(str(load_config(name).source)).read_text())


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap"])
def test_robot_hands_name_every_joint(name: str) -> None:
    cfg = load_config(name)
    assert cfg.robot is not None and cfg.robot.source and cfg.robot.root_frame
    driven = [j for a in cfg.robot.actuators for j in a.joints]
    assert sorted(driven) == sorted(cfg.robot.joint_names)  # every robot joint driven exactly once


def test_human_hand_has_no_robot_table() -> None:
    assert load_config("human").robot is None


def test_shadow_drives_each_fingers_distal_pair_with_one_actuator() -> None:
    robot = load_config("shadow").robot
    acts = {a.name: a.joints for a in robot.actuators}
    for f in ("FF", "MF", "RF", "LF"):
        assert acts[f"rh_A_{f}J0"] == (f"rh_{f}J2", f"rh_{f}J1")
    assert len(acts) == 18 and len(robot.joints) == 22
    by_ours = {j.joint: j for j in robot.joints}
    # OpenAI's J0 (distal) is the real hand's J1; the knuckle and thumb-middle axes are reversed.
    assert by_ours["robot0:FFJ0"].name == "rh_FFJ1" and by_ours["robot0:LFJ4"].name == "rh_LFJ5"
    assert by_ours["robot0:FFJ3"].sign == -1 and by_ours["robot0:RFJ3"].sign == 1
    assert by_ours["robot0:THJ0"].name == "rh_THJ1" and by_ours["robot0:THJ0"].sign == -1


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda r: r["joints"][0].update(sign=2), r"joints\[0\]\.sign: must be 1 or -1"),
        (lambda r: r["joints"][0].update(offset="x"), r"joints\[0\]\.offset: expected a finite number"),
        (lambda r: r["joints"][0].update(range=[1.0, 0.0]), r"joints\[0\]\.range: low 1.0 is above high 0.0"),
        (lambda r: r["joints"][1].update(name=r["joints"][0]["name"]), r"name \['rh_FFJ4'\] named twice"),
        (lambda r: r["actuators"][0].update(joints=["rh_nope"]), r"'rh_nope' is not a robot joint"),
        (lambda r: r["actuators"][1].update(joints=r["actuators"][0]["joints"]), r"is driven by 'rh_A_THJ5' already"),
        (lambda r: r["actuators"].pop(0), r"no actuator drives robot joint\(s\) \['rh_THJ5'\]"),
        (lambda r: r.pop("root_frame"), r"missing field 'root_frame'"),
        (lambda r: r.update(colour="red"), r"unknown field\(s\) \['colour'\]"),
    ],
)
def test_bad_robot_tables_are_named(edit, match: str) -> None:
    data = copy.deepcopy(_data("shadow"))
    edit(data["robot"])
    with pytest.raises(HandConfigError, match=match):
        parse_config(data, Path("shadow.toml"))
