"""dgb-fc, rule by rule against DexGraspBench's code (each test names the rule it checks), and its reference run."""

from __future__ import annotations

import json
import os

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tests.sim.conftest import FIXTURES, load_references

from dexgys.hands import load_hand
from dexgys.sim.dgb import PUSH_DIRECTIONS, DgbFcSimulator, delta_qpos, object_density, single_pose_qpos
from dexgys.sim.hand_xml import hand_xml


def _ref(kind: str, obj_id: str = "R_cylinder") -> np.ndarray:
    return np.array(
        next(r for r in load_references("shadow") if r["kind"] == kind and r["obj_id"] == obj_id)["dex_grasp"]
    )


@pytest.fixture(scope="module")
def dgb(ref_objects, sim_config):
    return DgbFcSimulator(load_hand("shadow"), ref_objects["R_cylinder"], sim_config)


def test_single_pose_rule_scales_the_joints_and_keeps_the_root(sim_config) -> None:
    """convert_format.py:91-94 (baseline): pregrasp q x 0.9, squeeze q x 1.1, one root."""
    hand = load_hand("shadow")
    pose = np.concatenate([[0.01, -0.02, 0.03, 0.3, -0.2, 0.1], np.linspace(-0.3, 1.2, hand.dof)])
    q = single_pose_qpos(hand, pose, sim_config)
    quat = Rotation.from_rotvec(pose[3:6]).as_quat(scalar_first=True)
    for key in q:
        np.testing.assert_allclose(q[key][:3], pose[:3])
        np.testing.assert_allclose(q[key][3:7], quat)
    np.testing.assert_allclose(q["pregrasp_qpos"][7:], 0.9 * pose[6:])
    np.testing.assert_allclose(q["grasp_qpos"][7:], pose[6:])
    np.testing.assert_allclose(q["squeeze_qpos"][7:], 1.1 * pose[6:])


def test_scene_is_mjho_s(dgb, sim_config) -> None:
    """hand_util.py:33-35, 106-128, 171-176: options, hand-only solref/solimp, weld, friction, condim."""
    m, d = dgb.model, sim_config.dgb_fc
    assert m.opt.timestep == 0.004 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.noslip_iterations == 2 and m.opt.impratio == 10
    obj = m.geom_bodyid == dgb.scene.obj_body
    np.testing.assert_allclose(m.geom_friction[:, :2], np.tile(d.friction, (m.ngeom, 1)))
    assert (m.geom_condim == 4).all()
    np.testing.assert_allclose(m.geom_solref[~obj], np.tile(d.hand_solref, ((~obj).sum(), 1)))
    np.testing.assert_allclose(m.geom_solimp[~obj, :3], np.tile(d.hand_solimp, ((~obj).sum(), 1)))
    np.testing.assert_allclose(m.geom_solref[obj], np.tile([0.02, 1.0], (obj.sum(), 1)))  # MuJoCo's default
    assert m.neq == 1 and m.eq_type[0] == mujoco.mjtEq.mjEQ_WELD and m.nmocap == 1
    np.testing.assert_allclose(m.eq_solimp[0], d.weld_solimp)
    np.testing.assert_allclose(m.eq_solref[0], [0.02, 1.0])


def test_object_mass_is_its_density_over_the_mesh_volume(dgb, ref_objects) -> None:
    """base.py:29-31: density = 0.1 kg / mesh volume; MuJoCo sums it over the convex pieces."""
    obj = ref_objects["R_cylinder"]
    rho = object_density(obj, 0.1)
    assert rho == pytest.approx(0.1 / obj.mesh.volume)
    pieces = sum(p.volume for p in obj.convex_parts())
    assert dgb.model.body_mass[dgb.scene.obj_body] == pytest.approx(rho * pieces, rel=1e-3)


def test_shadow_is_driven_as_built(dgb) -> None:
    """assets/hand/shadow/right_hand.xml:8-10, 256-294: kp 5, 3 N m, one actuator on each J1 + J0."""
    m = dgb.model
    assert m.nu == 18 and np.allclose(m.actuator_gainprm[:, 0], 5.0) and np.allclose(m.actuator_forcerange, [-3, 3])
    tendon_acts = [a for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON]
    assert len(tendon_acts) == 4
    for a in tendon_acts:
        t = m.actuator_trnid[a, 0]
        adr, num = m.tendon_adr[t], m.tendon_num[t]
        assert num == 2 and np.allclose(m.wrap_prm[adr : adr + num], [1.0, 1.0])
    dof = np.array([m.jnt_dofadr[j] for j in range(1, m.njnt - 1)])
    assert np.allclose(m.dof_damping[dof], 0.05) and np.allclose(m.dof_armature[dof], 0.0002)
    assert np.allclose(m.dof_frictionloss[dof], 0.01)


def test_coupled_joints_follow_one_actuator(dgb) -> None:
    """With the sum driven to a target in free space, the pair reaches it and stays on the MJCF's coupling."""
    hand, m, d = dgb.hand, dgb.model, dgb.data
    pose = np.concatenate([[0.0, 0.3, 0.0, 0.0, 0.0, 0.0], np.zeros(hand.dof)])  # far from the object
    q = single_pose_qpos(hand, pose, dgb.cfg)
    dgb.reset(q["grasp_qpos"])
    target = np.zeros(hand.dof)
    a, b = (hand.joint_names.index(n) for n in ("robot0:FFJ1", "robot0:FFJ0"))
    target[a] = target[b] = 0.6  # the actuator commands q_a + q_b = 1.2
    d.ctrl[:] = dgb._qpos2ctrl(np.concatenate([q["grasp_qpos"][:7], target]))
    for _ in range(500):
        mujoco.mj_step(m, d)
    qa, qb = d.qpos[dgb.scene.hand_qadr[[a, b]]]
    assert qa + qb == pytest.approx(1.2, abs=0.02)
    assert abs(0.00705 * qb - 0.00805 * qa) <= 0.001 + 2e-4
    assert qb == pytest.approx(1.142 * qa, abs=0.15)


def test_push_is_ten_times_the_mass_in_each_direction_in_order(dgb) -> None:
    """fc_mocap.py:15-24, 45-47: xfrc_applied = 10 * direction * 0.1 kg, -x first and +z last."""
    assert [n for n, _ in PUSH_DIRECTIONS] == ["-x", "+x", "-y", "+y", "-z", "+z"]
    res = dgb.run(_ref("wrap"))
    assert res.success and list(res.direction_success) == [n for n, _ in PUSH_DIRECTIONS]
    np.testing.assert_allclose(dgb.data.xfrc_applied[-1], [0, 0, 1.0, 0, 0, 0])


def test_closing_is_ten_by_ten_steps_twice(dgb) -> None:
    """hand_util.py:274-292 called twice (fc_mocap.py:31-43): 200 steps of 4 ms before the push."""
    q = single_pose_qpos(dgb.hand, _ref("wrap"), dgb.cfg)
    dgb._close(q)
    assert dgb.data.time == pytest.approx(200 * 0.004)
    np.testing.assert_allclose(dgb.data.ctrl, dgb._qpos2ctrl(q["squeeze_qpos"]))


def test_tolerances_and_the_delta(dgb) -> None:
    """rot_util.py:46-55 and eval.yaml:10-11: 5 cm, 15 degrees; the angle is 2 acos(w) of q2 q1^-1, unsigned w."""
    a = np.array([0, 0, 0, 1.0, 0, 0, 0])
    turn = Rotation.from_rotvec([0, 0, np.radians(10)]).as_quat(scalar_first=True)
    dt, dr = delta_qpos(a, np.concatenate([[0.03, 0.04, 0.0], turn]))
    assert dt == pytest.approx(0.05) and dr == pytest.approx(10.0)
    # DexGraspBench does not take |w|: the other sign of the same 10 degree turn reads as 350 degrees.
    assert delta_qpos(a, np.concatenate([[0, 0, 0], -turn]))[1] == pytest.approx(350.0)
    assert dgb.cfg.dgb_fc.max_translation == 0.05 and dgb.cfg.dgb_fc.max_rotation == 15.0


def test_pregrasp_penetration_fails_at_once(dgb) -> None:
    """base.py:110-124: a pregrasp more than 1 cm into the object fails before any step."""
    res = dgb.run(_ref("penetrating"))
    assert not res.success and res.failure_reason == "penetration" and "pregrasp" in res.detail
    assert dgb.data.time == 0.0


def test_far_and_fingertip_grasps_fail(dgb) -> None:
    for kind in ("far", "fingertip"):
        res = dgb.run(_ref(kind))
        assert not res.success and res.failure_reason in ("no_contact", "slip")
        assert len(res.direction_success) == 1  # the first failing push ends the test, as fc_mocap.py:62-63


def test_copying_the_closed_state_equals_replaying_it(dgb) -> None:
    """Six directions from one copy of the post-squeeze state are DexGraspBench's six replays, bit for bit."""
    for kind in ("wrap", "fingertip"):
        assert dgb.run(_ref(kind)).to_dict() == dgb.run(_ref(kind), replay=True).to_dict()


def test_an_uncoupled_pose_is_mapped_and_reported(dgb) -> None:
    pose = _ref("far").copy()
    hand = dgb.hand
    a, b = (hand.joint_names.index(n) for n in ("robot0:MFJ1", "robot0:MFJ0"))
    pose[6 + a], pose[6 + b] = 0.2, 1.2  # distal 1.0 rad ahead of what J1 allows
    res = dgb.run(pose)
    assert res.coupling_error > 0.3 and not res.success and res.failure_reason == "uncoupled"
    assert "coupling" in res.detail


def test_hand_xml_is_readable_by_mujoco_3() -> None:
    """DexGraspBench pins MuJoCo 3.3.2, which knows <position> but not MuJoCo 4's <general input=...>."""
    from dexgys.sim.config import load_sim_config

    text = hand_xml(load_hand("shadow"), load_sim_config().actuation_for("shadow"))
    assert "input=" not in text and text.count("<position") == 18 and 'tendon="dexgys_sum_robot0:FFJ1"' in text


def _reference_fixture() -> dict:
    return json.loads((FIXTURES / "dgb_reference_shadow.json").read_text())


def test_the_reference_fixture_has_passes_and_failures() -> None:
    fx = _reference_fixture()
    assert fx["provenance"]["commit"].startswith("1e7a5a6") and fx["provenance"]["mujoco"] == "3.3.2"
    verdicts = [g["reference_success"] for g in fx["grasps"]]
    assert len(verdicts) >= 100 and 20 <= sum(verdicts) <= len(verdicts) - 20


def test_the_reference_disagrees_with_itself_across_mujoco_versions_rarely() -> None:
    """DexGraspBench's own code under MuJoCo 3.3.2 (its pin) and 4.0.1 (dexgys's): the version's own effect."""
    grasps = _reference_fixture()["grasps"]
    same = sum(g["mujoco4_success"] == g["reference_success"] for g in grasps)
    assert 0.95 * len(grasps) <= same < len(grasps)


@pytest.mark.slow
def test_dgb_fc_agrees_with_dexgraspbench_s_own_run(sim_config) -> None:
    """dgb-fc (MuJoCo 4) against DexGraspBench's code run on the same grasps: >= 95 % of its verdicts at its pinned
    MuJoCo 3.3.2, and >= 98 % of those of the same code at MuJoCo 4.0.1 (docs/evaluation.md: every disagreement
    at 3.3.2 is one the reference itself has across the two versions)."""
    from dexgys.objects import make_object
    from dexgys.objects.generator import parse_object_id

    hand = load_hand("shadow")
    grasps = _reference_fixture()["grasps"]
    limit = int(os.environ.get("DEXGYS_DGB_REFERENCE_LIMIT", len(grasps)))
    agree, agree4, sims = 0, 0, {}
    for g in grasps[:limit]:
        if g["obj_id"] not in sims:
            sims = {g["obj_id"]: DgbFcSimulator(hand, make_object(*parse_object_id(g["obj_id"])), sim_config)}
        ok = sims[g["obj_id"]].run(np.asarray(g["dex_grasp"])).success
        agree += ok == g["reference_success"]
        agree4 += ok == g["mujoco4_success"]
    n = min(limit, len(grasps))
    assert agree >= 0.95 * n and agree4 >= 0.98 * n
