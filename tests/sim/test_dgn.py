"""dgn-gravity6, rule by rule against DexGraspNet's validator (Isaac Gym cannot run here: hand-computed cases)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from tests.sim.conftest import load_references

from dexgys.hands import load_hand
from dexgys.sim.dgn import GRAVITY_DIRECTIONS, DgnGravity6Simulator, contraction, penetration_energy


def _ref(kind: str, obj_id: str = "R_cylinder") -> np.ndarray:
    return np.array(
        next(r for r in load_references("shadow") if r["kind"] == kind and r["obj_id"] == obj_id)["dex_grasp"]
    )


def test_gravity_directions_are_the_six_turned_scenes() -> None:
    """isaac_validator.py:108-134: the scene turned by each rotation under world gravity (0, -9.8, 0)."""
    rots = [
        Rotation.identity(),
        Rotation.from_euler("z", 180, degrees=True),
        Rotation.from_euler("z", 90, degrees=True),
        Rotation.from_euler("z", -90, degrees=True),
        Rotation.from_euler("x", 90, degrees=True),
        Rotation.from_euler("x", -90, degrees=True),
    ]
    for rot, (_, d) in zip(rots, GRAVITY_DIRECTIONS):
        np.testing.assert_allclose(rot.inv().apply([0, -1, 0]), d, atol=1e-12)


def test_contraction_is_one_gradient_step_toward_the_object(ref_objects, sim_config) -> None:
    """validate_grasps.py:91-126 recomputed with finite differences: dq = -2 grad_move dis_move sum_l n_l . J_l."""
    hand, obj, g = load_hand("shadow"), ref_objects["R_cylinder"], sim_config.dgn_gravity6
    pose = _ref("wrap")
    q_new = contraction(hand, obj, pose, sim_config)
    link, _, _ = hand.surface_samples(g.surface_points, 0)
    p0 = torch.tensor(pose, dtype=torch.float64)[None]

    def points(p: torch.Tensor) -> np.ndarray:
        return hand.surface_points(p, n=g.surface_points, seed=0)[0].detach().double().numpy()

    pts = points(p0)
    d, n = obj.signed_distance(torch.as_tensor(pts))
    d, n = d.double().numpy(), n.double().numpy()
    chosen = []
    for lk in np.unique(link.numpy()):
        idx = np.nonzero(link.numpy() == lk)[0]
        i = idx[np.argmin(d[idx])]  # deepest toward the object (DexGraspNet: argmax of -d)
        if d[i] < g.thres_cont:
            chosen.append(i)
    assert len(chosen) >= 3
    expect = np.zeros(hand.dof)
    eps = 1e-6
    for j in range(hand.dof):
        p = p0.clone()
        p[0, 6 + j] += eps
        jac = (points(p) - pts) / eps  # [N, 3]
        expect[j] = -2 * g.grad_move * g.dis_move * sum(float(n[i] @ jac[i]) for i in chosen)
    np.testing.assert_allclose(q_new - pose[6:], expect, atol=2e-4)
    assert np.abs(q_new - pose[6:]).max() > 0.01


def test_contraction_leaves_a_grasp_without_contacts_alone(ref_objects, sim_config) -> None:
    hand = load_hand("shadow")
    pose = _ref("far")
    np.testing.assert_array_equal(contraction(hand, ref_objects["R_cylinder"], pose, sim_config), pose[6:])


def test_penetration_energy(ref_objects, sim_config) -> None:
    """utils/energy.py:34-39: E_pen sums the depths of object points inside the hand; 0 when the hand is away."""
    hand, obj = load_hand("shadow"), ref_objects["R_cylinder"]
    far = penetration_energy(hand, obj, _ref("far"), sim_config)
    deep = penetration_energy(hand, obj, _ref("penetrating"), sim_config)
    assert far == 0.0 and deep > 0.5


def test_far_grasp_loses_contact_in_every_direction(ref_objects, sim_config) -> None:
    """isaac_validator.py:286-303: a direction holds only if a hand-object contact is left after 100 frames.

    The test asks for contact, not for the object to stay put: under -y the cylinder falls into the open hand
    5 cm away and lies there, which counts as held; every other direction loses it.
    """
    sim = DgnGravity6Simulator(load_hand("shadow"), ref_objects["R_cylinder"], sim_config)
    res = sim.run(_ref("far"))
    assert not res.success and res.failure_reason == "no_contact" and res.n_contacts == 0
    assert res.direction_success == {name: name == "-y" for name, _ in GRAVITY_DIRECTIONS}


def test_mug_wrap_holds_in_all_six(ref_objects, sim_config) -> None:
    sim = DgnGravity6Simulator(load_hand("shadow"), ref_objects["R_mug"], sim_config)
    pose = next(
        np.array(r["dex_grasp"]) for r in load_references("shadow") if r["obj_id"] == "R_mug" and r["kind"] == "wrap"
    )
    res = sim.run(pose)
    assert res.success and res.success_all and len(res.direction_success) == 6


def test_any_and_all_readings(ref_objects, sim_config) -> None:
    """validate_grasps.py:178 needs all six; the paper's text one ("aggregate")."""
    hand, obj = load_hand("shadow"), ref_objects["R_cylinder"]
    res_all = DgnGravity6Simulator(hand, obj, sim_config).run(_ref("wrap"))
    anycfg = dataclasses.replace(sim_config, dgn_gravity6=dataclasses.replace(sim_config.dgn_gravity6, aggregate="any"))
    res_any = DgnGravity6Simulator(hand, obj, anycfg).run(_ref("wrap"))
    assert res_all.direction_success == res_any.direction_success
    assert res_any.success == any(res_any.direction_success.values())
    assert res_all.success == all(res_all.direction_success.values())


@pytest.mark.parametrize("kind", ["wrap", "far", "fingertip"])
def test_early_end_keeps_the_verdict(ref_objects, sim_config, kind: str) -> None:
    """dexgys's early end (an object out of reach for 0.5 s) gives the full run's per-direction outcomes."""
    sim = DgnGravity6Simulator(load_hand("shadow"), ref_objects["R_cylinder"], sim_config)
    early, full = sim.run(_ref(kind)), sim.run(_ref(kind), early_end=False)
    assert early.direction_success == full.direction_success and early.success == full.success


def test_the_simulation_is_stable(ref_objects, sim_config) -> None:
    """At 0.52 ms the servos of stiffness 1000 and the couplings stay finite (at 1 ms MuJoCo resets them)."""
    sim = DgnGravity6Simulator(load_hand("shadow"), ref_objects["R_cylinder"], sim_config)
    pose = _ref("wrap")
    q = contraction(sim.hand, sim.obj, pose, sim_config)
    held, _ = sim.run_direction(pose, q, (0.0, -1.0, 0.0), early=False)
    assert held is not None
    assert sim.data.warning[0].number == 0 and np.isfinite(sim.data.qacc).all()
