"""The Shadow Hand built from gymnasium-robotics is DexGYSNet's hand."""

import json

import mujoco
import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.hands.reference import dexgys_shadow_reference

DEXGYS_JOINTS = [
    f"robot0:{j}"
    for j in (
        "FFJ3 FFJ2 FFJ1 FFJ0 MFJ3 MFJ2 MFJ1 MFJ0 RFJ3 RFJ2 RFJ1 RFJ0 LFJ4 LFJ3 LFJ2 LFJ1 LFJ0 THJ4 THJ3 THJ2 THJ1 THJ0"
    ).split()
]


@pytest.fixture(scope="module")
def shadow():
    return load_hand("shadow", dtype=torch.float64)


def test_joint_names_and_limits(shadow):
    assert shadow.joint_names == DEXGYS_JOINTS
    assert shadow.dof == 22
    lo, hi = shadow.joint_limits
    assert float(lo[0]) == pytest.approx(-0.349) and float(hi[1]) == pytest.approx(1.571)
    assert float(hi[12]) == pytest.approx(0.785) and float(lo[17]) == pytest.approx(-1.047)
    assert float(lo[21]) == pytest.approx(-1.571) and float(hi[21]) == pytest.approx(0.0)


def test_equals_dexgys_mjcf(shadow, mirror):
    ref = dexgys_shadow_reference(mirror / "hands/shadow_dexgys/shadow_hand.xml")
    ours = shadow.mj_model
    ref_joints = [ref.joint(i).name for i in range(ref.njnt)]
    assert ref_joints == DEXGYS_JOINTS
    names = [ours.body(i).name for i in range(1, ours.nbody)]
    assert sorted(names) == sorted(ref.body(i).name for i in range(1, ref.nbody))
    rng = np.random.default_rng(0)
    d_ours, d_ref = mujoco.MjData(ours), mujoco.MjData(ref)
    for _ in range(200):
        q = rng.uniform(ref.jnt_range[:, 0], ref.jnt_range[:, 1])
        d_ref.qpos[:] = q
        d_ours.qpos[shadow.qpos_adr] = q
        mujoco.mj_kinematics(ref, d_ref)
        mujoco.mj_kinematics(ours, d_ours)
        for n in names:
            assert np.abs(d_ours.body(n).xpos - d_ref.body(n).xpos).max() < 1e-6, n
            # gymnasium-robotics writes thbase's quaternion with other digits: ~1e-6 rad apart.
            assert np.abs(d_ours.body(n).xmat - d_ref.body(n).xmat).max() < 5e-6, n


def test_collision_geometry_matches_dexgys(shadow, mirror):
    ref = dexgys_shadow_reference(mirror / "hands/shadow_dexgys/shadow_hand.xml")
    ours = shadow.mj_model
    for name in ("robot0:C_palm0", "robot0:C_ffdistal", "robot0:C_thproximal", "robot0:C_lfmetacarpal"):
        a, b = ours.geom(name), ref.geom(name)
        assert a.type == b.type and np.allclose(a.size, b.size) and np.allclose(a.pos, b.pos)


def test_keypoints_match_dexgys_json(shadow, mirror):
    folder = mirror / "hands/shadow_dexgys"
    pen = {
        k.removesuffix("_child"): v
        for k, v in json.loads((folder / "penetration_points.json").read_text()).items()
        if v
    }
    tips = {k.removesuffix("_child"): v for k, v in json.loads((folder / "fingertip.json").read_text()).items() if v}
    anchors = json.loads((folder / "contact_points.json").read_text())
    pen_links, pen_offs = shadow.penetration_layout
    assert len(pen) == 15 == pen_links.numel()
    got = {shadow.link_names[i]: off for i, off in zip(pen_links.tolist(), pen_offs.tolist())}
    for link, off in pen.items():
        assert np.allclose(got[link], off, atol=1e-7)
    tip_links = [shadow.link_names[i] for i in shadow.fingertip_layout.links.tolist()]
    assert sorted(tip_links) == sorted(tips)
    for link, off in zip(tip_links, shadow.fingertip_layout.offsets.tolist()):
        assert np.allclose(off, tips[link])
    assert shadow.anchor_layout.links.numel() == sum(len(v) for v in anchors.values())
    assert set(shadow.anchor_fingers) == {"thumb", "index", "middle", "ring", "little"}


def test_fingertips_at_capsule_ends(shadow):
    tips = shadow.fingertips(shadow.open_pose())[0]
    # Straight fingers: the index tip is 0.095 (knuckle) + 0.045 + 0.025 + 0.03105 m up the palm.
    assert float(tips[1, 2]) == pytest.approx(0.095 + 0.045 + 0.025 + 0.03105, abs=1e-9)
    d = shadow.signed_distance(tips[None], shadow.open_pose())
    # Finger tips lie on their capsules' ends; DexGYS puts the thumb's 1.2 mm inside its capsule.
    assert d[0, 1:].abs().max() < 1e-9
    assert -2e-3 < float(d[0, 0]) < 0
