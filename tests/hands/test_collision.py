"""Signed distance to the hand's collision geometry against MuJoCo's own geometry distance."""

import mujoco
import numpy as np
import pytest
import torch

from dexgys.hands import build_spec, load_hand
from dexgys.hands.collision import collision_geom_ids
from dexgys.hands.surface import link_meshes, sample_link_surfaces

PROBE_R = 1e-5


def _probe_model(hand):
    spec = build_spec(hand.config)
    body = spec.worldbody.add_body()
    body.name = "probe"
    body.mocap = True
    g = body.add_geom()
    g.name = "probe"
    g.type = mujoco.mjtGeom.mjGEOM_SPHERE
    g.size = [PROBE_R, 0, 0]
    return spec.compile()


def _reference_sdf(hand, q: np.ndarray, points: np.ndarray) -> np.ndarray:
    """min over collision geoms of mj_geomDistance(probe sphere, geom) + probe radius."""
    m = _probe_model(hand)
    d = mujoco.MjData(m)
    d.qpos[hand.qpos_adr] = q
    probe = m.geom("probe").id
    geoms = [g for g in collision_geom_ids(m) if g != probe]
    out = np.empty(len(points))
    fromto = np.zeros(6)
    for i, p in enumerate(points):
        d.mocap_pos[0] = p
        mujoco.mj_kinematics(m, d)
        out[i] = min(mujoco.mj_geomDistance(m, d, probe, g, 0.5, fromto) for g in geoms) + PROBE_R
    return out


def _test_points(hand, q, n, rng):
    """Points near the collision surface (offset -1 cm .. +2 cm along the normal) and a few farther out."""
    meshes = link_meshes(hand.mj_model, visual=False)
    ids, pts, nrm = sample_link_surfaces(meshes, n, seed=int(rng.integers(1 << 30)))
    pose = torch.tensor(np.concatenate([np.zeros(6), q])[None])
    pos, rot = hand.forward_kinematics(pose)
    r = rot[0].numpy()[ids]
    world = np.einsum("nij,nj->ni", r, pts) + pos[0].numpy()[ids]
    normal = np.einsum("nij,nj->ni", r, nrm)
    off = rng.uniform(-0.01, 0.02, size=(n, 1))
    near = world + off * normal
    far = world[: n // 4] + rng.normal(size=(n // 4, 3)) * 0.03
    return np.concatenate([near, far])


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap", "human"])
def test_signed_distance_matches_mujoco(name):
    hand = load_hand(name, dtype=torch.float64)
    rng = np.random.default_rng(3)
    lo, hi = (x.numpy() for x in hand.joint_limits)
    for _ in range(2):
        q = rng.uniform(lo, hi)
        pts = _test_points(hand, q, 600, rng)
        ref = _reference_sdf(hand, q, pts)
        pose = torch.tensor(np.concatenate([np.zeros(6), q])[None])
        ours = hand.signed_distance(torch.tensor(pts[None]), pose)[0].numpy()
        near = np.abs(ref) < 0.02
        assert near.sum() > 300
        assert np.abs(ours - ref)[near].max() < 1e-3
        clear = np.abs(ref) > 1e-3
        assert (np.sign(ours[clear]) == np.sign(ref[clear])).mean() >= 0.999


def test_root_transform_moves_the_field():
    hand = load_hand("shadow", dtype=torch.float64)
    pose = hand.open_pose(1)
    pts = torch.tensor([[[0.011, 0.0, 0.04], [0.0, 0.2, 0.0]]], dtype=torch.float64)
    d0 = hand.signed_distance(pts, pose)
    moved = pose.clone()
    moved[0, :3] = torch.tensor([0.1, -0.2, 0.3])
    moved[0, 3:6] = torch.tensor([0.3, 0.5, -0.2])
    from dexgys.geometry import axis_angle_to_matrix

    r = axis_angle_to_matrix(moved[:, 3:6])[0]
    d1 = hand.signed_distance(pts @ r.T + moved[:, :3], moved)
    assert torch.allclose(d0, d1, atol=1e-12)
    assert d0[0, 0] < 0 < d0[0, 1]  # inside the palm box; far away


def test_signed_distance_shape_error():
    hand = load_hand("shadow")
    with pytest.raises(ValueError, match=r"\[B, P, 3\]"):
        hand.signed_distance(torch.zeros(2, 5, 3), hand.open_pose(3))


def test_self_penetration():
    hand = load_hand("shadow", dtype=torch.float64)
    assert float(hand.self_penetration(hand.open_pose())[0]) == 0.0
    # Index and middle fingers spread into each other.
    pose = hand.open_pose()
    pose[0, 6 + 0] = -0.349  # FFJ3 towards the middle finger
    pose[0, 6 + 4] = 0.349  # MFJ3 towards the index finger
    e = hand.self_penetration(pose)
    assert float(e[0]) > 0
    for name in ("allegro", "leap", "human"):
        h = load_hand(name, dtype=torch.float64)
        assert float(h.self_penetration(h.open_pose())[0]) == 0.0, name
