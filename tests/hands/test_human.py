"""The MANO-layout human hand."""

import numpy as np
import pytest
import torch

from dexgys.hands import load_hand
from dexgys.hands.builders.human import BONES


@pytest.fixture(scope="module")
def human():
    return load_hand("human", dtype=torch.float64)


def test_keypoints_layout(human):
    kp = human.keypoints(human.open_pose())[0].numpy()
    assert kp.shape == (21, 3)
    assert np.allclose(kp[0], 0.0)  # wrist at the root
    # MANO order: wrist, thumb, index, middle, ring, little, base to tip.
    fingers = kp[1:].reshape(5, 4, 3)
    assert fingers[0, :, 0].mean() > fingers[1, :, 0].mean() > fingers[4, :, 0].mean()  # thumb radial, little ulnar
    for f in range(1, 5):
        assert np.all(np.diff(fingers[f, :, 2]) > 0)  # straight fingers run distally
    bones = np.linalg.norm(np.diff(fingers, axis=1), axis=-1)
    L = human.config.hand_length
    for i, name in enumerate(["index", "middle", "ring", "little"]):
        _, prox, mid, _ = BONES[name]
        assert bones[i + 1, 0] == pytest.approx(prox * L, rel=1e-6)
        assert bones[i + 1, 1] == pytest.approx(mid * L, rel=1e-6)
    # Hand length: wrist to the middle fingertip, within a centimetre of the configured length.
    assert abs(np.linalg.norm(kp[12] - kp[0]) - L) < 0.012


def test_dof_and_limits(human):
    assert 19 <= human.dof <= 22
    lo, hi = (x.numpy() for x in human.joint_limits)
    assert np.all(hi - lo < np.radians(130)) and np.all(hi - lo > np.radians(15))
    flex = [i for i, n in enumerate(human.joint_names) if n.endswith("_pip")]
    assert len(flex) == 4 and np.all(hi[flex] > np.radians(90))


def test_fist_flexes_towards_palm(human):
    pose = human.open_pose()
    for i, n in enumerate(human.joint_names):
        if any(n.endswith(s) for s in ("_mcp_flex", "_pip", "_dip")) and not n.startswith("thumb"):
            pose[0, 6 + i] = 1.2
    tips = human.fingertips(pose)[0].numpy()
    assert np.all(tips[1:, 1] < -0.02)  # curled to the palm side (-y)
