import mujoco
import numpy as np
import pytest
import torch

from dexgys.geometry import axis_angle_to_matrix
from dexgys.hands import available_hands, load_hand
from dexgys.hands.kinematics import KinematicTree

HANDS = ["shadow", "allegro", "leap", "human"]


def test_available_hands():
    assert set(HANDS) <= set(available_hands())


def _mujoco_links(hand, pose: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    m = hand.mj_model
    d = mujoco.MjData(m)
    qpos = hand.qpos(pose)
    r0 = axis_angle_to_matrix(pose[:, 3:6].double()).numpy()
    t0 = pose[:, :3].double().numpy()
    pos = np.zeros((len(pose), m.nbody - 1, 3))
    rot = np.zeros((len(pose), m.nbody - 1, 3, 3))
    for b in range(len(pose)):
        d.qpos[:] = qpos[b]
        mujoco.mj_kinematics(m, d)
        pos[b] = d.xpos[1:] @ r0[b].T + t0[b]
        rot[b] = r0[b] @ d.xmat[1:].reshape(-1, 3, 3)
    return pos, rot


@pytest.mark.parametrize("name", HANDS)
def test_forward_kinematics_matches_mujoco(name):
    hand = load_hand(name)  # float32, the default
    pose = hand.random_pose(1000, generator=torch.Generator().manual_seed(1))
    pos, rot = hand.forward_kinematics(pose)
    ref_pos, ref_rot = _mujoco_links(hand, pose)
    assert pos.dtype == torch.float32 and pos.shape == (1000, len(hand.link_names), 3)
    assert np.abs(pos.double().numpy() - ref_pos).max() < 1e-5
    # Rotation error as the angle of R_ref^T R.
    rel = np.einsum("blji,bljk->blik", ref_rot, rot.double().numpy())
    # sin(angle) from the skew part: well conditioned for the tiny angles measured here (arccos is not).
    skew = np.stack(
        [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]], -1
    )
    assert np.arcsin(np.linalg.norm(skew, axis=-1).clip(max=1) / 2).max() < 1e-5
    assert np.abs(rot.double().numpy() - ref_rot).max() < 1e-5


@pytest.mark.parametrize("name", HANDS)
def test_structure(name):
    hand = load_hand(name)
    m = hand.mj_model
    assert hand.link_names[0] == hand.config.root
    assert hand.link_names == [m.body(i).name for i in range(1, m.nbody)]
    lo, hi = hand.joint_limits
    assert lo.shape == hi.shape == (hand.dof,) and bool((lo < hi).all())
    assert len(hand.finger_names) == hand.fingertips(hand.open_pose()).shape[1]
    # Visual geoms never collide; collision geoms do.
    vis = (m.geom_contype == 0) & (m.geom_conaffinity == 0)
    assert (~vis).any()


@pytest.mark.parametrize("name", HANDS)
def test_open_pose_is_free_of_self_contact(name):
    hand = load_hand(name)
    m = hand.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = hand.qpos(hand.open_pose(1, dtype=torch.float64))[0]
    mujoco.mj_forward(m, d)
    pairs = [(m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name) for c in d.contact[: d.ncon]]
    assert d.ncon == 0, f"{name}: self-contacts in the open pose: {pairs}"


def test_joint_anchors_and_multi_joint_bodies():
    # A body with two hinges about offset anchors: exercises the anchor and second-joint paths.
    xml = """<mujoco><worldbody><body name="root"><geom size=".01"/>
      <body name="a" pos="0.1 0 0" quat="0.9 0.1 0.3 0.2">
        <joint name="j1" type="hinge" axis="0 0 1" pos="0.02 0.01 0"/>
        <joint name="j2" type="hinge" axis="1 1 0" pos="0 0.03 -0.01"/>
        <geom size=".01"/>
        <body name="b" pos="0 0.05 0"><joint name="j3" type="hinge" axis="0 1 0" pos="0.01 0 0.02"/><geom size=".01"/></body>
      </body></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    tree = KinematicTree(m, ["j3", "j1", "j2"])
    q = torch.tensor([[0.4, -0.7, 1.1]], dtype=torch.float64)
    pos, rot = tree(q, torch.eye(3, dtype=torch.float64)[None], torch.zeros(1, 3, dtype=torch.float64))
    d = mujoco.MjData(m)
    d.qpos[:] = [-0.7, 1.1, 0.4]
    mujoco.mj_kinematics(m, d)
    assert np.abs(pos[0].numpy() - d.xpos[1:]).max() < 1e-12
    assert np.abs(rot[0].numpy() - d.xmat[1:].reshape(-1, 3, 3)).max() < 1e-12


def test_pose_shape_error():
    hand = load_hand("shadow")
    with pytest.raises(ValueError, match=r"\[B, 28\]"):
        hand.forward_kinematics(torch.zeros(2, 27))


def test_float64_and_dtype_follow_input():
    hand = load_hand("allegro", dtype=torch.float64)
    pos, rot = hand.forward_kinematics(hand.open_pose(3))
    assert pos.dtype == torch.float64 and rot.shape == (3, len(hand.link_names), 3, 3)
