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


@pytest.mark.parametrize("name", ["shadow", "allegro"])
def test_self_collision_pairs_are_those_mujoco_collides(name):
    """Every overlap our cores see on an allowed pair MuJoCo reports too, and MuJoCo's deep ones are allowed."""
    import mujoco

    from dexgys.hands.collision import self_collision_pairs
    from dexgys.objects import make_object
    from dexgys.sim.config import load_sim_config
    from dexgys.sim.protocol import GraspSimulator
    from dexgys.synthesis.settle import collision_skeleton

    hand = load_hand(name)
    allowed = self_collision_pairs(hand.mj_model)
    assert (allowed == allowed.T).all() and not allowed.diagonal().any()
    core, radius, geom = collision_skeleton(hand)
    i, j = torch.triu_indices(len(geom), len(geom), 1)
    keep = torch.as_tensor(allowed)[geom[i], geom[j]]
    i, j = i[keep], j[keep]
    sim = GraspSimulator(hand, make_object("mug", 0), load_sim_config(None), "hull")
    m, d = sim.model, sim.data
    pose = hand.random_pose(40, generator=torch.Generator().manual_seed(0))
    pose[:, :3] += 1.0  # a metre from the object: only the hand touches itself
    world = core.transform(*hand.forward_kinematics(pose))
    gap = (world[:, i] - world[:, j]).norm(dim=-1) - radius[i] - radius[j]
    links = hand.link_names
    ours_n = mujoco_n = 0
    for b in range(len(pose)):
        ph = sim.phases(pose[b].double().numpy())
        sim._set(ph["t"], ph["quat"], ph["q"])
        theirs: dict[frozenset, float] = {}
        for c in d.contact[: d.ncon]:
            b1, b2 = sim._geom_body[c.geom[0]], sim._geom_body[c.geom[1]]
            if sim._hand_body[b1] and sim._hand_body[b2]:
                key = frozenset(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, x) for x in (b1, b2))
                theirs[key] = min(theirs.get(key, 0.0), float(c.dist))
        ours = {
            frozenset((links[int(core.link[i[k]])], links[int(core.link[j[k]])])): float(gap[b, k])
            for k in torch.nonzero(gap[b] < -0.002).flatten().tolist()
        }
        assert set(ours) <= set(theirs), f"pose {b}: {set(ours) - set(theirs)} overlap here, not in MuJoCo"
        # The rules admit every pair MuJoCo collides deeply (what the cores miss is their sampling's).
        deep = {k for k, v in theirs.items() if v < -0.004}
        assert all(_any_allowed(k, core, geom, allowed, links) for k in deep), f"pose {b}: {deep}"
        ours_n += len(ours)
        mujoco_n += len(deep & set(ours))
    assert ours_n > 10 and mujoco_n > 5  # random poses do overlap their fingers


def _any_allowed(pair, core, geom, allowed, links) -> bool:
    """Whether some geom pair of these two bodies may collide (the pair is then ours to miss, not to forbid)."""
    a, b = tuple(pair)
    ga = {int(g) for g, lk in zip(geom, core.link) if links[int(lk)] == a}
    gb = {int(g) for g, lk in zip(geom, core.link) if links[int(lk)] == b}
    return any(allowed[x, y] for x in ga for y in gb)
