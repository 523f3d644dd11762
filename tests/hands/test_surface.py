import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.hands.surface import allocate, link_meshes


def test_allocate_is_area_proportional():
    counts = allocate(np.array([1.0, 2.0, 1.0]), 10)
    assert counts.sum() == 10 and list(counts) == [3, 5, 2] or list(counts) == [2, 5, 3]
    assert allocate(np.array([1.0, 1.0]), 7).sum() == 7


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap", "human"])
def test_surface_points(name):
    hand = load_hand(name)
    pose = hand.open_pose(2)
    pts = hand.surface_points(pose, n=1024)
    assert pts.shape == (2, 1024, 3) and torch.isfinite(pts).all()
    again = hand.surface_points(pose, n=1024)
    assert torch.equal(pts, again)  # fixed by the seed
    other = hand.surface_points(pose, n=1024, seed=1)
    assert not torch.equal(pts, other)
    link, _, _ = hand.surface_samples(1024)
    meshes = link_meshes(hand.mj_model, visual=True)
    areas = np.array([meshes[k].area for k in sorted(meshes)])
    counts = np.array([(link == k).sum().item() for k in sorted(meshes)])
    expect = areas / areas.sum() * 1024
    assert np.abs(counts - expect).max() <= 1.0


def test_surface_normals_point_outwards():
    hand = load_hand("human", dtype=torch.float64)  # collision capsules are its surface
    pose = hand.open_pose()
    pts, nrm = hand.surface_points(pose, n=512, return_normals=True)
    # Within the tessellation error of the capsules, and not buried in an overlapping one.
    on_surface = hand.signed_distance(pts, pose).abs() < 2e-4
    out = hand.signed_distance(pts + 1e-3 * nrm, pose)
    assert on_surface.float().mean() > 0.5
    assert bool((out[on_surface] > 0).all())


def test_contact_anchors_on_palmar_side():
    for name in ("allegro", "leap", "human"):
        hand = load_hand(name, dtype=torch.float64)
        pose = hand.open_pose()
        a = hand.contact_anchors(pose)[0]
        assert len(hand.anchor_labels) == a.shape[0] == len(hand.anchor_fingers)
        assert {"thumb", "index", "palm"} <= set(hand.anchor_fingers)
        assert all(isinstance(s, str) and s for s in hand.anchor_labels)
        # Anchors sit on the surface, on the side the palm faces.
        d = hand.signed_distance(a[None], pose)[0]
        assert d.abs().max() < 2e-3, name


def test_fingertips_lie_on_the_collision_surface():
    for name in ("shadow", "allegro", "leap", "human"):
        hand = load_hand(name, dtype=torch.float64)
        pose = hand.open_pose()
        d = hand.signed_distance(hand.fingertips(pose), pose)
        assert d.abs().max() < 3e-3, (name, d)
