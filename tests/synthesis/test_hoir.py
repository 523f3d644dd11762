"""HOIR: mapping tables, the three steps and their ablations, on synthesised human grasps."""

from __future__ import annotations

import pytest
import torch

from dexgys.geometry import axis_angle_to_matrix
from dexgys.synthesis.geometry import ObjectCloud
from dexgys.synthesis.hoir import HOIR, HOIRConfig, JointMapping, MappingError


@pytest.fixture(scope="module")
def batch(human_grasps, sprayer):
    poses = torch.tensor([g.pose for g in human_grasps])
    kps = torch.tensor([g.keypoints for g in human_grasps])
    pts = ObjectCloud.sample(sprayer, 1024, seed=0).points[None].expand(len(poses), -1, -1)
    return poses, kps, pts


@pytest.mark.parametrize("name", ["shadow", "allegro", "leap"])
def test_tables_load_and_step1_aligns_palms(name, batch):
    hoir = HOIR(name)
    poses, kps, _ = batch
    p1 = hoir.initial_pose(poses)
    assert p1.shape == (len(poses), 6 + hoir.robot.dof)
    lo, hi = hoir.robot.joint_limits
    assert (p1[:, 6:] >= lo - 1e-6).all() and (p1[:, 6:] <= hi + 1e-6).all()
    # The robot palm faces where the human palm faced.
    n_h = axis_angle_to_matrix(poses[:, 3:6]) @ torch.tensor(hoir.human.config.palm_normal)
    n_r = axis_angle_to_matrix(p1[:, 3:6]) @ torch.tensor(hoir.robot.config.palm_normal, dtype=torch.float32)
    assert torch.allclose(n_h, n_r, atol=1e-5)
    if name != "shadow":
        assert "little" not in hoir.mapping.fingers and hoir.fingertip_targets(kps).shape[1] == 4


def test_steps_do_their_job(batch):
    hoir = HOIR("shadow")
    poses, kps, pts = batch
    res = hoir.retarget(poses, kps, pts)
    tg = hoir.fingertip_targets(kps)
    assert float(hoir.fingertip_loss(res.step2, tg).mean()) < 0.5 * float(hoir.fingertip_loss(res.step1, tg).mean())
    # Step 3 keeps t and does not deepen penetration of the object cloud.
    assert torch.equal(res.step3[:, :3], res.step2[:, :3])
    pen = lambda p: torch.relu(-hoir.robot.signed_distance(pts, p)).amax(1).mean()  # noqa: E731
    assert float(pen(res.step3)) <= float(pen(res.step2)) + 1e-4
    short = HOIR("shadow", HOIRConfig(step3_iterations=40))
    free = short.retarget(poses, kps, pts, mode="free_translation")
    assert not torch.equal(free.step3[:, :3], free.step2[:, :3])
    one = short.retarget(poses, kps, pts, mode="one_stage")
    assert one.step2 is None and one.step3 is not None


def test_bad_table_names_the_entry(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('hand = "shadow"\n[fingers]\nthumb = "thumb"\n[joints]\n"robot0:FFJ9" = { human = "index_pip" }\n')
    with pytest.raises(MappingError, match=r"bad.toml: joints.robot0:FFJ9"):
        HOIR("shadow", mapping=JointMapping.load(p))
    p.write_text('hand = "shadow"\n[fingers]\n[joints]\n[hoir]\nstep9 = 1\n')
    with pytest.raises(MappingError, match=r"bad.toml: unknown key `hoir.step9` = 1; \[hoir\] knows: step2_iterations"):
        JointMapping.load(p)
