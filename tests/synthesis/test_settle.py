"""Contact settling: the convex-union distance, collision-surface samples, and what settling does to a grasp."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from dexgys.hands import load_hand
from dexgys.metrics.intent import finger_part_distances
from dexgys.objects.asset import ObjectAsset
from dexgys.synthesis.geometry import RoundedBoxSDF
from dexgys.synthesis.settle import (
    ContactSettler,
    ConvexUnion,
    PlaneTracker,
    SettleConfig,
    collision_skeleton,
    collision_surface_points,
    soft_normals,
)


def _box(extents=(0.04, 0.04, 0.04), centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(centre))


def test_convex_union_distance_of_boxes():
    a, b = _box(), _box(centre=(0.03, 0.0, 0.0))
    u = ConvexUnion([a, b], dtype=torch.float64)
    pts = torch.tensor(
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.03], [-0.025, 0.0, 0.0], [0.015, 0.0, 0.019]], dtype=torch.float64
    )
    d = u.signed_distance(pts)
    # Centre of a: 2 cm from its faces; above a by 1 cm; left of a by 5 mm; inside both, 1 mm under the top.
    assert torch.allclose(d, torch.tensor([-0.02, 0.01, 0.005, -0.001], dtype=torch.float64), atol=1e-12)
    s = u.surface_samples([a, b], 2000, seed=0)
    assert len(s) < 2000  # samples inside the other box are dropped
    assert np.abs(u.signed_distance(torch.as_tensor(s)).numpy()).max() <= 1e-4  # the kept band


def test_collision_surface_points_lie_on_the_collision_geometry():
    hand = load_hand("shadow", dtype=torch.float64)
    pts = collision_surface_points(hand, 3000, seed=0)
    pose = hand.random_pose(2, generator=torch.Generator().manual_seed(0))
    pos, rot = hand.forward_kinematics(pose)
    world = pts.transform(pos, rot)
    d = hand.signed_distance(world, pose)
    # On the surface of its own geom; where geoms overlap a point can lie inside a neighbour.
    assert d.max() < 1e-9
    assert (d.abs() < 1e-6).float().mean() > 0.8


def _cube_at_index(hand, gap: float) -> tuple[ObjectAsset, torch.Tensor]:
    """A 2 cm cube on the palm side of the open hand's index fingertip, `gap` from its nearest anchor."""
    pose = hand.open_pose(1)
    n = torch.tensor(hand.config.palm_normal, dtype=torch.float32)
    n = n / n.norm()
    anchors = hand.contact_anchors(pose)[0]
    sel = torch.tensor([f == "index" for f in hand.anchor_fingers])
    tip = anchors[sel][(anchors[sel] @ n).argmax()]
    centre = tip + (gap + 0.01) * n
    mesh = _box((0.02, 0.02, 0.02), centre=tuple(float(c) for c in centre))
    # Axis-aligned cube: the palm normal must be an axis for "gap" to be the face distance.
    assert float(n.abs().max()) > 0.999
    return ObjectAsset("cube", "cube", mesh, ["body"], np.zeros(len(mesh.faces), dtype=np.int64)), pose


@pytest.mark.parametrize("gap", [0.006, -0.003])
def test_settling_puts_a_finger_on_the_surface_without_penetration(gap):
    hand = load_hand("shadow")
    obj, pose = _cube_at_index(hand, gap)
    pieces = obj.convex_parts()
    union = ConvexUnion(pieces)
    surf = collision_surface_points(hand, 4000, seed=3)

    def depth(p):
        return float(torch.relu(-union.signed_distance(surf.transform(*hand.forward_kinematics(p)))).max())

    settler = ContactSettler(hand, SettleConfig(iterations=150))
    anchor, _, active = settler.targets(
        pose,
        torch.as_tensor(obj.sample_points(2048, 0)[0], dtype=torch.float32),
        torch.zeros(2048, dtype=torch.long),
        1,
    )
    out = settler.settle(pose, obj)
    index = settler.fingers.index("index")
    assert bool(active[0, index])
    core, radius, _ = collision_skeleton(hand)
    gaps = union.signed_distance(core.transform(*hand.forward_kinematics(out))[0]) - radius
    finger_gap = float(gaps[settler._finger_core[index]].min())
    # From outside the finger lands on the face; from inside it is pushed out and stays near it.
    assert abs(finger_gap) < (1e-3 if gap > 0 else 3e-3)
    assert depth(out) < 1e-3
    if gap < 0:
        assert depth(pose) > 2e-3  # it did start inside
    assert torch.isfinite(out).all() and out.shape == pose.shape


def test_settling_energy_is_what_is_left_at_the_returned_pose():
    """return_energy keeps the poses and gives the objective without the pull to the start, at the result."""
    hand = load_hand("shadow")
    obj, pose = _cube_at_index(hand, -0.003)
    pose = pose.expand(2, -1).clone()
    pose[1, :3] += 0.004 * torch.tensor(hand.config.palm_normal)  # pushed a further 4 mm into the cube
    settler = ContactSettler(hand, SettleConfig(iterations=40))
    out = settler.settle(pose, obj)
    again, energy = settler.settle(pose, obj, return_energy=True)
    assert torch.equal(out, again) and energy.shape == (2,) and bool((energy >= 0).all())
    # No steps: the energy of the starting poses, which are inside the cube; the deeper one has more.
    start_settler = ContactSettler(hand, SettleConfig(iterations=0))
    same, start = start_settler.settle(pose, obj, return_energy=True)
    assert torch.equal(same, pose) and float(start[1]) > float(start[0])
    assert bool((energy < start).all())
    # The same number from the terms a one-step run records at its start (weighted, the pull left out); the
    # extra evaluation records no iteration of its own.
    cfg = SettleConfig(iterations=1)
    one = ContactSettler(hand, cfg)
    one.trace = []
    one.settle(pose, obj, return_energy=True)
    assert len(one.trace) == 1
    t = one.trace[0]
    weighted = (
        cfg.lambda_pen * t["pen"]
        + cfg.lambda_contact * t["contact"]
        + cfg.lambda_part * t["part"]
        + cfg.lambda_fc * t["fc"]
        + cfg.lambda_joint * t["joint"]
        + cfg.lambda_spen * t["spen"]
        + cfg.lambda_self * t["self"]
    )
    assert weighted == pytest.approx(float(start.sum()), rel=1e-5)
    empty, e0 = settler.settle(pose[:0], obj, return_energy=True)
    assert empty.shape == (0, pose.shape[1]) and e0.shape == (0,)


def test_convex_union_matches_brute_force_on_pieces_of_different_sizes():
    pieces = [
        _box(),
        trimesh.creation.icosphere(subdivisions=2, radius=0.02).apply_translation((0.03, 0, 0)),
        trimesh.creation.cylinder(radius=0.01, height=0.05, sections=7).apply_translation((0, 0.03, 0)),
    ]
    u = ConvexUnion(pieces, dtype=torch.float64)
    pts = torch.as_tensor(np.random.default_rng(0).uniform(-0.06, 0.06, (3000, 3)))
    # Per piece the max over its face planes, then the min over pieces.
    per = [
        (
            pts @ torch.as_tensor(np.array(p.convex_hull.face_normals)).T
            - torch.as_tensor(np.einsum("ij,ij->i", p.convex_hull.face_normals, p.convex_hull.triangles_center))
        ).amax(1)
        for p in pieces
    ]
    ref = torch.stack(per, 1).amin(1)
    assert torch.allclose(u.signed_distance(pts), ref, atol=1e-12)
    k = u.active_planes(pts)
    assert torch.allclose(u.plane_distance(pts, k), ref, atol=1e-12)
    # Blocks of points (`CHUNK`) and batch shapes change nothing.
    assert torch.equal(u.active_planes(pts.reshape(3, 1000, 3)), k.reshape(3, 1000))


def test_collision_skeleton_cores_lie_a_radius_inside_their_geoms():
    hand = load_hand("shadow", dtype=torch.float64)
    core, radius, geom = collision_skeleton(hand)
    pose = hand.random_pose(2, generator=torch.Generator().manual_seed(1))
    pos, rot = hand.forward_kinematics(pose)
    d = hand.signed_distance(core.transform(pos, rot), pose)  # [2, S]
    # Every core point is at least its radius deep in the hand, exactly so in its own capsule or sphere.
    assert (d <= -radius + 1e-9).all()
    assert ((d + radius).abs() < 1e-6).float().mean() > 0.5
    assert len(core) == len(radius) == len(geom) and int(geom.max()) + 1 == RoundedBoxSDF(hand).n_geoms


def test_the_core_sees_a_finger_through_a_thin_wall_and_settling_removes_it():
    hand = load_hand("shadow")
    pose = hand.open_pose(1)
    core, radius, geom = collision_skeleton(hand)
    settler = ContactSettler(hand, SettleConfig(iterations=60))
    index = settler.fingers.index("index")
    pts = core.transform(*hand.forward_kinematics(pose))[0]
    mask = settler._finger_core[index]
    # A 2 mm wall through the middle of the index fingertip's core, square to the palm normal.
    tip = pts[mask][(pts[mask] @ torch.tensor(hand.config.palm_normal, dtype=torch.float32)).argmax()]
    n = torch.tensor(hand.config.palm_normal, dtype=torch.float32)
    ext = [0.06, 0.06, 0.06]
    ext[int(n.abs().argmax())] = 0.002
    wall = _box(tuple(ext), centre=tuple(float(c) for c in tip))
    union = ConvexUnion([wall])
    surf = collision_surface_points(hand, 4000, seed=3)
    surface_depth = float(torch.relu(-union.signed_distance(surf.transform(*hand.forward_kinematics(pose)))).max())
    core_depth = float(torch.relu(radius - union.signed_distance(pts)).max())
    assert surface_depth <= 1.01e-3  # no surface sample can be deeper than half the wall
    assert core_depth > float(radius[mask].min())  # the core sees the finger's full overlap
    obj = ObjectAsset("wall", "wall", wall, ["body"], np.zeros(len(wall.faces), dtype=np.int64))
    out = settler.settle(pose, obj)
    after = core.transform(*hand.forward_kinematics(out))[0]
    assert float(torch.relu(radius - union.signed_distance(after)).max()) < 1.5e-3


def test_soft_normals_follow_the_surface_and_carry_a_gradient():
    # Samples on a unit circle in the xy plane with outward normals: the soft normal at a point just outside
    # is the radial direction, and moving the point along the circle turns it.
    ang = torch.linspace(0, 2 * np.pi, 721)[:-1]
    samples = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros_like(ang)], 1) * 0.05
    normals = samples / 0.05
    p = torch.tensor([[[0.0502, 0.0, 0.0]]], requires_grad=True)
    n = soft_normals(p, samples, normals, 0.004)
    assert torch.allclose(n[0, 0], torch.tensor([1.0, 0.0, 0.0]), atol=1e-4)
    n[0, 0, 1].backward()
    assert float(p.grad[0, 0, 1]) > 1.0  # d n_y / d y ~ 1 / radius = 20 per metre


def test_squeeze_weights_follow_the_contact_jacobian():
    hand = load_hand("shadow")
    settler = ContactSettler(hand, SettleConfig(fc_weights="squeeze"))
    torch.manual_seed(0)
    lo, hi = hand.joint_limits
    pose = torch.cat([torch.zeros(2, 6), lo + (hi - lo) * torch.rand(2, hand.dof)], 1)
    labels = np.asarray(hand.anchor_fingers)
    # Per finger its last anchor (a fingertip pad) in grasp 0, its first in grasp 1.
    anchor = torch.as_tensor([[int(np.flatnonzero(labels == f)[k]) for f in settler.fingers] for k in (-1, 0)])
    normals = torch.nn.functional.normalize(torch.randn(2, len(settler.fingers), 3), dim=-1)
    active = torch.ones(2, len(settler.fingers))
    active[1, 0] = 0.0
    c = settler.squeeze_weights(pose, anchor, normals, active)
    # Against the Jacobian of each contact's normal coordinate, taken one grasp and finger at a time.
    for b in range(2):
        raw = []
        for f in range(len(settler.fingers)):

            def s(q, b=b, f=f):  # type: ignore[no-untyped-def]
                x = torch.cat([pose[b, :6], q])[None]
                return (hand.contact_anchors(x)[0, anchor[b, f]] * normals[b, f]).sum()

            jn = torch.autograd.functional.jacobian(s, pose[b, 6:])
            raw.append(float(active[b, f]) / (float(jn.pow(2).sum()) + 0.01**2))
        raw_t = torch.tensor(raw)
        expect = raw_t / (raw_t.sum() / active[b].sum())
        assert torch.allclose(c[b], expect, rtol=1e-4, atol=1e-6)
    assert float(c[1, 0]) == 0.0 and torch.allclose(c.sum(1), active.sum(1))
    with pytest.raises(ValueError, match="fc_weights"):
        ContactSettler(hand, SettleConfig(fc_weights="equal"))


def test_settling_pulls_overlapping_fingers_apart_with_lambda_self():
    """Index and middle crossed into each other: the simulator's geoms overlap; lambda_self removes it."""
    hand = load_hand("shadow")
    obj, pose = _cube_at_index(hand, 0.004)
    names = hand.joint_names
    pose = pose.clone()
    # Spread the index towards the middle finger and the middle towards the index (abduction joints).
    lo, hi = hand.joint_limits
    for finger, side in (("FFJ3", hi), ("MFJ3", lo)):
        k = next(i for i, n in enumerate(names) if n.endswith(finger))
        pose[0, 6 + k] = side[k]
    plain = ContactSettler(hand, SettleConfig(iterations=60))
    fixed = ContactSettler(hand, SettleConfig(iterations=60, lambda_self=300.0))
    pairs = fixed._self_pairs
    assert plain._self_pairs is None and pairs is not None

    def overlap(p):
        core = fixed._skeleton.transform(*hand.forward_kinematics(p))
        return float(fixed.self_overlap(core, pairs)[0])

    before = overlap(pose)
    assert before > 0.01  # several core pairs overlap by millimetres
    assert overlap(plain.settle(pose, obj)) > 0.5 * before  # DexGYS's keypoint term alone leaves most of it
    assert overlap(fixed.settle(pose, obj)) < 0.1 * before


def test_plane_tracker_follows_moving_points_exactly():
    """The incremental search gives the dense search's planes as points drift, jump and cross between pieces."""
    pieces = [
        _box(),
        trimesh.creation.icosphere(subdivisions=3, radius=0.02).apply_translation((0.035, 0, 0)),
        trimesh.creation.cylinder(radius=0.012, height=0.06, sections=40).apply_translation((0, 0.03, 0)),
        _box((0.01, 0.05, 0.01), centre=(0.0, -0.01, 0.03)),
    ]
    u = ConvexUnion(pieces, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    pts = (torch.rand(4, 500, 3, generator=g, dtype=torch.float64) - 0.5) * 0.12
    tracker = PlaneTracker(u)
    steps = [0.0005] * 6 + [0.02, 0.001, 0.001, 0.05, 0.002]  # millimetre drifts, and jumps of 2 and 5 cm
    prev, changed = None, 0
    for scale in [0.0] + steps:
        pts = pts + scale * torch.randn(pts.shape, generator=g, dtype=torch.float64)
        got = tracker(pts)
        assert torch.equal(got, u.active_planes(pts))
        changed += int((got != prev).sum()) if prev is not None else 0
        prev = got
        assert torch.allclose(u.plane_distance(pts, got), u.signed_distance(pts), atol=1e-12)
    assert changed > 100  # the planes did move on
    # Another set of points (a different shape) starts a dense search again.
    other = pts[:2]
    assert torch.equal(tracker(other), u.active_planes(other))


def _settler_and_near(lambda_self: float = 0.0):
    hand = load_hand("shadow")
    obj, pose = _cube_at_index(hand, -0.004)
    pose = pose.expand(3, -1).clone()
    pose[1, :3] += 0.006 * torch.tensor(hand.config.palm_normal)  # deeper into the cube
    pose[2, 6:] += 0.2  # fingers curled in
    settler = ContactSettler(hand, SettleConfig(lambda_self=lambda_self))
    geo = settler._object(obj, 0)
    pos, rot = hand.forward_kinematics(pose)
    return hand, obj, pose, settler, geo, settler._near(pos, rot, geo.cloud)


def test_sparse_hand_overlap_matches_the_dense_distance_value_and_gradient():
    hand, _, pose, settler, _, near = _settler_and_near()
    for margin in (0.0, 0.002):
        x1 = pose.clone().requires_grad_()
        dense = torch.relu(margin - hand.signed_distance(near, x1)).sum(1)
        dense.sum().backward()
        x2 = pose.clone().requires_grad_()
        sparse = settler._hand_overlap(near, *hand.forward_kinematics(x2), margin)
        sparse.sum().backward()
        assert float(dense.detach().min()) > 0.0  # every grasp has object samples inside the hand
        assert torch.allclose(sparse, dense, rtol=1e-5, atol=1e-7)
        assert torch.allclose(x2.grad, x1.grad, rtol=1e-4, atol=1e-5)
    # Nothing inside: zero, and no graph needed.
    far = near + 1.0
    assert torch.equal(settler._hand_overlap(far, *hand.forward_kinematics(pose), 0.0), torch.zeros(3))


def test_settler_terms_from_one_kinematics_pass_match_the_hand_model():
    hand, obj, pose, settler, geo, _ = _settler_and_near(lambda_self=3000.0)
    pos, rot = hand.forward_kinematics(pose)
    assert torch.allclose(settler._self_penetration(pos, rot), hand.self_penetration(pose), atol=1e-7)
    anchor, _, _ = settler.targets(pose, geo.part_pts, geo.part_ids, geo.n_parts)
    picked = settler._link_points(pos, rot, *(x[anchor] for x in hand.anchor_layout))
    every = hand.contact_anchors(pose)
    assert torch.allclose(picked, torch.gather(every, 1, anchor[..., None].expand(-1, -1, 3)), atol=1e-7)
    # The batched pair search keeps the pairs that the pair-by-pair test keeps.
    core = settler._skeleton.transform(pos, rot)
    pairs, r = settler._self_pairs, settler._skeleton_radius
    gap = (core[:, pairs[0]] - core[:, pairs[1]]).norm(dim=-1) - r[pairs[0]] - r[pairs[1]]
    expect = pairs[:, (gap < 0.01).any(0)]
    got = settler._near_self_pairs(core)
    assert 0 < got.shape[1] < pairs.shape[1] and torch.equal(got, expect)


def test_object_geometry_is_built_once_per_object_and_seed():
    hand = load_hand("shadow")
    obj, _ = _cube_at_index(hand, 0.003)
    settler = ContactSettler(hand, SettleConfig())
    geo = settler._object(obj, 0)
    assert settler._object(obj, 0) is geo and settler._object(obj, 1) is not geo
    twin, _ = _cube_at_index(hand, 0.003)  # an equal object is another object
    assert settler._object(twin, 0) is not geo
    for k in range(ContactSettler.OBJECT_CACHE + 1):  # the oldest entries make room
        settler._object(obj, 10 + k)
    assert settler._object(obj, 0) is not geo
    assert torch.equal(settler._object(obj, 0).cloud, geo.cloud)  # built again, the same samples


def test_settle_config_key_leaves_the_new_fields_out_at_their_defaults():
    """The dataset builder hashes SettleConfig.key(): fields added for speed must not change a build's stage keys."""
    import hashlib
    import json
    from dataclasses import asdict, replace

    from dexgys.build.builder import BUILD_SETTLE

    # sha256 of json.dumps(asdict(BUILD_SETTLE), sort_keys=True) before issue 31 added fields.
    digest = hashlib.sha256(json.dumps(BUILD_SETTLE.key(), sort_keys=True).encode()).hexdigest()[:16]
    assert digest == "30545e3714ef58b8"
    cfg = SettleConfig()
    assert set(asdict(cfg)) - set(cfg.key()) == set(SettleConfig.NEUTRAL)
    for name, value in (("lr_final", 0.2), ("stop_tol", 1e-3), ("stop_window", 5)):
        assert cfg.key() != replace(cfg, **{name: value}).key()  # off their defaults they count


def test_settle_config_rejects_bad_speed_settings():
    from dexgys.errors import DexgysError

    hand = load_hand("shadow")
    for bad in ({"lr_final": 0.0}, {"lr_final": 1.5}, {"stop_tol": -1.0}, {"stop_window": 0}):
        with pytest.raises(DexgysError, match=next(iter(bad))):
            ContactSettler(hand, SettleConfig(**bad))


def _two_grasps(hand):
    obj, pose = _cube_at_index(hand, -0.003)
    pose = pose.expand(3, -1).clone()
    pose[1, :3] += 0.004 * torch.tensor(hand.config.palm_normal)  # deeper into the cube
    pose[2, :3] -= 0.01 * torch.tensor(hand.config.palm_normal)  # a centimetre off it
    return obj, pose


def test_early_stopping_with_a_loose_tolerance_returns_the_poses_after_the_window():
    """Every grasp 'converged' once the window is full: the run of stop_window steps, poses and energies."""
    hand = load_hand("shadow")
    obj, pose = _two_grasps(hand)
    short = ContactSettler(hand, SettleConfig(iterations=8))
    ref, ref_e = short.settle(pose, obj, return_energy=True)
    loose = ContactSettler(hand, SettleConfig(iterations=40, stop_tol=1e9, stop_window=8))
    out, energy = loose.settle(pose, obj, return_energy=True)
    assert torch.equal(loose.steps, torch.full((3,), 8))
    assert torch.allclose(out, ref, atol=1e-6) and torch.allclose(energy, ref_e, rtol=1e-5)
    # Off (stop_tol 0) every grasp takes every step.
    plain = ContactSettler(hand, SettleConfig(iterations=12))
    plain.settle(pose, obj)
    assert torch.equal(plain.steps, torch.full((3,), 12))


def test_grasps_leaving_the_batch_early_leave_the_others_as_they_would_be_alone():
    """Rows are independent: a batch that shrinks as grasps converge gives each grasp its own run's result."""
    hand = load_hand("shadow")
    obj, pose = _two_grasps(hand)
    cfg = SettleConfig(iterations=60, lr_final=0.2, stop_tol=0.02, stop_window=5)
    batch = ContactSettler(hand, cfg)
    out, energy = batch.settle(pose, obj, return_energy=True)
    steps = batch.steps.clone()
    assert len(set(steps.tolist())) > 1 and int(steps.min()) < 60  # some left early, not all at once
    for i in range(len(pose)):
        alone = ContactSettler(hand, cfg)
        one, e = alone.settle(pose[i : i + 1], obj, return_energy=True)
        assert int(alone.steps[0]) == int(steps[i])
        assert torch.allclose(one[0], out[i], atol=1e-5) and torch.allclose(e[0], energy[i], rtol=1e-4, atol=1e-6)


def test_the_learning_rate_decays_by_a_cosine_to_lr_final():
    from dexgys.synthesis.settle import lr_scale

    steps = [lr_scale(k, 50, 0.1) for k in range(50)]
    assert steps[0] == 1.0 and steps[-1] == pytest.approx(0.1) and steps[25] == pytest.approx(0.55, abs=0.02)
    assert all(a >= b for a, b in zip(steps, steps[1:]))
    assert lr_scale(7, 50, 1.0) == 1.0 and lr_scale(0, 1, 0.3) == 1.0


def test_a_settler_pickles_without_its_object_cache():
    """A used settler goes through pickle (e.g. to a Ray task) and settles as before; the cache is rebuilt."""
    import pickle

    hand = load_hand("shadow")
    obj, pose = _cube_at_index(hand, 0.006)
    settler = ContactSettler(hand, SettleConfig(iterations=20))
    out = settler.settle(pose, obj, seed=1)
    copy = pickle.loads(pickle.dumps(settler))
    assert len(settler._objects) == 1 and len(copy._objects) == 0
    assert torch.equal(copy.settle(pose, obj, seed=1), out)


def test_a_named_finger_is_settled_onto_its_named_part():
    """named_threshold > 0: the finger a sentence names on part "b" goes there, not to the part it is nearest."""
    hand = load_hand("shadow")
    near, pose = _cube_at_index(hand, 0.006)
    c = near.mesh.bounds.mean(0)
    # The second cube 1.5 cm beside the first, on the side away from the middle finger: only the index reaches it.
    tips = {
        f: hand.contact_anchors(pose)[0][[g == f for g in hand.anchor_fingers]].mean(0) for f in ("index", "middle")
    }
    n = np.asarray(hand.config.palm_normal, dtype=float) / np.linalg.norm(hand.config.palm_normal)
    lateral = (tips["index"] - tips["middle"]).numpy().astype(float)
    lateral -= (lateral @ n) * n
    side = 0.035 * lateral / np.linalg.norm(lateral)
    mesh = trimesh.util.concatenate([near.mesh, _box((0.02, 0.02, 0.02), centre=tuple(c + side))])
    obj = ObjectAsset("two", "two", mesh, ["a", "b"], np.repeat([0, 1], len(near.mesh.faces)))
    pts, _, ids = obj.sample_points(2048, 0)
    args = (torch.as_tensor(pts, dtype=torch.float32), torch.as_tensor(ids, dtype=torch.long), 2)
    plain = ContactSettler(hand, SettleConfig(iterations=60))
    named_cfg = ContactSettler(hand, SettleConfig(iterations=60, named_threshold=0.06, named_weight=10.0))
    index = plain.fingers.index("index")
    named = torch.full((1, len(plain.fingers)), -1, dtype=torch.long)
    named[0, index] = 1
    _, part, active = plain.targets(pose, *args, named=named)  # threshold 0: the named part is ignored
    assert int(part[0, index]) == 0 and bool(active[0, index])
    _, part, active = named_cfg.targets(pose, *args, named=named)
    assert int(part[0, index]) == 1 and bool(active[0, index])
    assert torch.equal(plain.settle(pose, obj, named=named), plain.settle(pose, obj))

    def to_b(p):
        names, d = finger_part_distances(hand, p, pts, np.asarray(ids), 2)
        return float(d[0, names.index("index"), 1])

    # Measured: 2.1 cm at the start, 7.6 mm settled as before (the hand slides along a), 1.6 mm named.
    named_gap, plain_gap = to_b(named_cfg.settle(pose, obj, named=named)), to_b(plain.settle(pose, obj))
    assert named_gap < 0.003 and plain_gap > named_gap + 0.004
    with pytest.raises(ValueError, match="named must be"):
        named_cfg.targets(pose, *args, named=named[:, :2])
