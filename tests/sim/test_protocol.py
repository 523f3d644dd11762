"""Simulation mechanics: config, scene, determinism, early acceptance, gravity6, the process pool."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
from tests.sim.conftest import load_references

from dexgys.sim.config import SimConfigError, default_config_path, load_sim_config
from dexgys.sim.runner import GraspTask, evaluate_tasks


def _ref(hand: str, obj_id: str, kind: str) -> np.ndarray:
    r = [r for r in load_references(hand) if r["obj_id"] == obj_id and r["kind"] == kind]
    assert r, f"no {kind} reference on {obj_id} for {hand}"
    return np.array(r[0]["dex_grasp"])


# (text replaced in the default config, by what, the error it must raise)
_BAD_CONFIGS = [
    (
        "[physics]\ntimestep = 0.004",
        "[physics]\ntimestep = 0.004\nbogus = 1",
        r"unknown key `physics.bogus` = 1; \[physics\] knows: timestep, integrator",
    ),
    ('cone = "elliptic"', 'cone = "round"', "cone 'round'"),
    ("[dexgys_fc]", "[fcx]", "unknown sections"),
    # The old names: [fc] and [hands.*] now mean other things; each is refused with what replaced it.
    ("[dexgys_fc]", "[fc]", r"\[fc\] is now \[dexgys_fc\]"),
    ("[actuation.shadow]", "[hands.shadow]", r"\[hands.<hand>\] is now \[actuation.<hand>\]"),
    # The old key meant a multiple of the weight; reading it as an acceleration would silently change the test.
    ("push_acceleration = 10.0    # m/s^2", "force_factor = 10.0", r"force_factor .* replaced by push_acceleration"),
    ("push_acceleration = 10.0    # m/s^2", "push_acceleration = -1.0", "dexgys_fc.push_acceleration must be >= 0"),
    ("object_mass = 0.1", "object_mass = 0", "dgb_fc.object_mass must be > 0"),
    ('aggregate = "all"', 'aggregate = "most"', "dgn_gravity6.aggregate 'most'"),
    ("forcerange = 3.0", "forcerange = -3.0", "actuation.shadow.forcerange must be > 0"),
]


@pytest.mark.parametrize(("old", "new", "match"), _BAD_CONFIGS)
def test_config_errors(tmp_path: Path, old: str, new: str, match: str) -> None:
    text = default_config_path().read_text()
    assert old in text
    bad = tmp_path / "a.toml"
    bad.write_text(text.replace(old, new))
    with pytest.raises(SimConfigError, match=match):
        load_sim_config(bad)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(SimConfigError, match="does not exist"):
        load_sim_config(tmp_path / "none.toml")


def test_scene_follows_config(simulators, sim_config) -> None:
    sim = simulators("shadow", "R_cylinder")
    m = sim.model
    assert m.opt.timestep == sim_config.physics.timestep
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.noslip_iterations == 2
    # The Shadow Hand as built: one actuator per coupled distal pair (22 joints, 4 pairs: 18 actuators).
    assert m.nu == sim.hand.dof - len(sim.hand.couplings) and m.neq == 1 and m.nmocap == 1
    assert m.body_mass[sim.scene.obj_body] == pytest.approx(sim_config.object.mass)
    act = sim_config.actuation_for("shadow")
    assert np.allclose(m.actuator_gainprm[:, 0], act.kp) and np.allclose(m.actuator_forcerange, [-3.0, 3.0])
    obj_geoms = m.geom_bodyid == sim.scene.obj_body
    assert (m.geom_condim[obj_geoms] == 4).all()
    assert np.allclose(m.geom_friction[obj_geoms], sim_config.physics.friction)


def test_same_input_same_result(simulators) -> None:
    sim = simulators("shadow", "R_cylinder")
    pose = _ref("shadow", "R_cylinder", "wrap")
    a, b = sim.run(pose).to_dict(), sim.run(pose).to_dict()
    assert a == b and a["success"]


def test_approach_then_squeeze_drive_the_hand_to_the_phase_targets(simulators) -> None:
    """The two closing phases that `fc` and the relaxation share: the hand ends near grasp, then squeeze targets."""
    sim = simulators("shadow", "R_cylinder")
    ph = sim.phases(_ref("shadow", "R_cylinder", "wrap"))
    sim.static_depths(ph)
    qadr = sim.scene.hand_qadr
    assert sim.approach(ph)
    np.testing.assert_allclose(sim.data.ctrl, sim.scene.ctrl_matrix @ ph["q"])
    q_grasp = sim.data.qpos[qadr].copy()
    assert sim.squeeze(ph)
    np.testing.assert_allclose(sim.data.ctrl, sim.scene.ctrl_matrix @ ph["q_squeeze"])
    # The squeeze presses further: the joints move towards its targets (the object stops them short).
    moved = sim.data.qpos[qadr] - q_grasp
    toward = ph["q_squeeze"] - ph["q"]
    assert float(moved @ toward) > 0.1 * float(toward @ toward)  # about 0.3 on this wrap


def test_fc_push_is_dexgraspbench_s(simulators, sim_config, ref_objects, monkeypatch) -> None:
    from dexgys.hands import load_hand
    from dexgys.sim.protocol import GraspSimulator

    # DexGraspBench (fc_mocap.py): xfrc_applied = 10 * direction * obj_mass, i.e. 1 N on its 0.1 kg object.
    assert sim_config.dexgys_fc.push_acceleration == 10.0 and sim_config.object.mass == pytest.approx(0.1)
    sim = GraspSimulator(load_hand("shadow"), ref_objects["R_cylinder"], sim_config)
    pushes = []
    hold = sim._hold

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        pushes.append(sim.data.xfrc_applied[sim.scene.obj_body].copy())
        return hold(*args, **kwargs)

    monkeypatch.setattr(sim, "_hold", spy)
    pose = _ref("shadow", "R_cylinder", "wrap")
    assert sim.run(pose, "dexgys-fc").success
    assert len(pushes) == 6
    forces = np.array(pushes)
    assert np.allclose(forces[:, 3:], 0.0)
    assert np.allclose(np.abs(forces[:, :3]).sum(1), 1.0) and np.allclose(np.abs(forces[:, :3]).max(1), 1.0)
    # The magnitude reaches the physics: fifty times the push tears the same wrap loose.
    strong = dataclasses.replace(
        sim_config, dexgys_fc=dataclasses.replace(sim_config.dexgys_fc, push_acceleration=500.0)
    )
    res = GraspSimulator(load_hand("shadow"), ref_objects["R_cylinder"], strong).run(pose, "dexgys-fc")
    assert not res.success and res.failure_reason == "slip"


@pytest.mark.parametrize("kind", ["wrap", "fingertip"])
def test_early_acceptance_keeps_the_outcome(simulators, sim_config, ref_objects, kind: str) -> None:
    from dexgys.hands import load_hand
    from dexgys.sim.protocol import GraspSimulator

    full = dataclasses.replace(sim_config, settle=dataclasses.replace(sim_config.settle, enabled=False))
    pose = _ref("shadow", "R_cylinder", kind)
    slow = GraspSimulator(load_hand("shadow"), ref_objects["R_cylinder"], full).run(pose)
    fast = simulators("shadow", "R_cylinder").run(pose)
    assert slow.direction_success == fast.direction_success
    assert slow.success == fast.success == (kind == "wrap")


def test_invalid_pose_is_a_failed_record(simulators) -> None:
    sim = simulators("shadow", "R_cylinder")
    res = sim.run(np.zeros(10))
    assert not res.success and res.failure_reason == "invalid_pose" and "28" in res.detail
    bad = _ref("shadow", "R_cylinder", "wrap")
    bad[7] = np.nan
    assert sim.run(bad).failure_reason == "invalid_pose"


def test_gravity6_reports_both_aggregations(simulators, sim_config, ref_objects) -> None:
    sim = simulators("shadow", "R_cylinder")
    wrap = sim.run(_ref("shadow", "R_cylinder", "wrap"), "dexgys-gravity6")
    far = sim.run(_ref("shadow", "R_cylinder", "far"), "dexgys-gravity6")
    assert set(wrap.direction_success) == {"+x", "-x", "+y", "-y", "+z", "-z"}
    assert wrap.success_any and wrap.success == wrap.success_any
    assert wrap.success_all == all(wrap.direction_success.values())
    assert not far.success_any and not far.success
    with pytest.raises(ValueError, match="protocol"):
        sim.run(_ref("shadow", "R_cylinder", "wrap"), "shake")


def test_pool_keeps_order_and_isolates_failures(ref_objects) -> None:
    wrap = _ref("shadow", "R_cylinder", "wrap").tolist()
    tip = _ref("shadow", "R_cylinder", "fingertip").tolist()
    tasks = [
        GraspTask(0, "R_cylinder", wrap),
        GraspTask(1, "nope", wrap),
        GraspTask(2, "R_cylinder", [0.0] * 5),
        GraspTask(3, "R_cylinder", tip),
        GraspTask(4, "R_cylinder", wrap),
    ]
    objs = {"R_cylinder": ref_objects["R_cylinder"]}
    pooled = evaluate_tasks("shadow", tasks, objs, "dexgys-fc", workers=2, metrics=False)
    serial = evaluate_tasks("shadow", tasks, objs, "dexgys-fc", workers=1, metrics=False)
    assert [r["index"] for r in pooled] == [0, 1, 2, 3, 4]
    assert [r["success"] for r in pooled] == [True, False, False, False, True]
    assert pooled[1]["failure_reason"] == "missing_object" and "nope" in pooled[1]["detail"]
    assert pooled[2]["failure_reason"] == "invalid_pose"
    for a, b in zip(pooled, serial):
        assert a == b


def test_gravity6_failure_reasons_under_overload(simulators, sim_config, ref_objects) -> None:
    from dexgys.hands import load_hand
    from dexgys.sim.protocol import GraspSimulator

    # Gravity far beyond any grip: a grasp that touches the object slips; one that never touches it misses.
    # ("all": a direction that presses the object into the palm holds whatever the load.)
    heavy = dataclasses.replace(
        sim_config, dexgys_gravity6=dataclasses.replace(sim_config.dexgys_gravity6, gravity=2000.0, aggregate="all")
    )
    sim = GraspSimulator(load_hand("shadow"), ref_objects["R_cylinder"], heavy)
    wrap = sim.run(_ref("shadow", "R_cylinder", "wrap"), "dexgys-gravity6")
    far = sim.run(_ref("shadow", "R_cylinder", "far"), "dexgys-gravity6")
    assert not wrap.success and wrap.failure_reason == "slip"
    assert not far.success and far.failure_reason == "no_contact"


def test_a_pool_job_carries_only_its_object() -> None:
    from dexgys.sim.runner import _only

    source = {"a": object(), "b": object()}
    assert _only(source, "a") == {"a": source["a"]}
    assert _only(source, "nope") is source  # the worker then reports the missing object itself
    assert _only("/objects", "a") == "/objects"


@pytest.mark.parametrize("protocol", ["dexgys-gravity6", "dexgys-fc"])
def test_stopping_early_keeps_the_verdict(simulators, protocol: str) -> None:
    sim = simulators("shadow", "R_cylinder")
    for kind in ("wrap", "fingertip", "far"):
        pose = _ref("shadow", "R_cylinder", kind)
        full, short = sim.run(pose, protocol), sim.run(pose, protocol, stop_early=True)
        assert short.success == full.success, kind
        # Every direction that was run gives what it gave in the full test.
        assert short.direction_success.items() <= full.direction_success.items(), kind
        decided_by = (lambda ok: ok) if protocol == "dexgys-gravity6" else (lambda ok: not ok)
        last = list(short.direction_success.values())[-1] if short.direction_success else None
        assert len(short.direction_success) == len(full.direction_success) or decided_by(last), kind
        if protocol == "dexgys-gravity6" and not full.success:  # a failure under "any" runs all six: all is the same
            assert short.to_dict() == full.to_dict(), kind
    wrap = sim.run(_ref("shadow", "R_cylinder", "wrap"), protocol, stop_early=True)
    if protocol == "dexgys-gravity6":
        assert wrap.success and len(wrap.direction_success) < 6  # the wrap holds at once: the rest is skipped
