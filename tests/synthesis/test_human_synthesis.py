"""Human grasp synthesis: accepted grasps meet the acceptance rules when measured independently."""

from __future__ import annotations

import torch

from dexgys.metrics import max_penetration
from dexgys.synthesis.human import HumanGraspSynthesizer, SynthesisConfig
from dexgys.synthesis.intents import variants_for


def test_accepted_grasps_meet_acceptance(synthesizer, sprayer, human_grasps):
    hand = synthesizer.hand
    poses = torch.tensor([g.pose for g in human_grasps])
    # Object points inside the hand (the metric's own cloud) and hand points inside the object (exact SDF).
    pen_obj = max_penetration(hand, poses, sprayer, n_points=4096, seed=123)
    hand_pts = hand.surface_points(poses, n=2048, seed=5)
    pen_hand = torch.relu(-sprayer.signed_distance(hand_pts)[0]).amax(1)
    assert float(pen_obj.max()) <= 0.0035
    assert float(pen_hand.max()) <= 0.0035
    for g in human_grasps:
        assert max(g.contact_distance.values()) <= 0.005
        assert g.specified == {"thumb": "head", "index": "head"} or set(g.specified) == {"thumb", "index", "middle"}
        for f in g.specified:
            assert g.contacts[f] is not None


def test_record_schema(human_grasps):
    rec = human_grasps[0].to_record()
    assert rec["action_id"] in {"0002", "0003"}
    assert len(rec["pose"]) == 27 and len(rec["keypoints"]) == 21
    assert set(rec["contacts"]) == {"thumb", "index", "middle", "ring", "little"}
    assert set(rec["contact_map"]["parts"]) <= {"body", "collar", "head", "nozzle", "trigger"}
    assert rec["contact_map"]["parts"]["head"]["max"] > 0.9


def test_keypoints_match_pose(synthesizer, human_grasps):
    g = human_grasps[0]
    kp = synthesizer.hand.keypoints(torch.tensor([g.pose]))[0]
    assert torch.allclose(kp, torch.tensor(g.keypoints), atol=1e-5)


def test_same_seed_same_grasps(sprayer):
    cfg = SynthesisConfig(iterations=8, accept_penetration=1.0, accept_contact=1.0)
    v = next(v for v in variants_for("trigger_sprayer") if v.name == "head_pinch")
    a = HumanGraspSynthesizer(cfg).synthesize(sprayer, v, n=4, seed=3)
    b = HumanGraspSynthesizer(cfg).synthesize(sprayer, v, n=4, seed=3)
    c = HumanGraspSynthesizer(cfg).synthesize(sprayer, v, n=4, seed=4)
    assert [g.pose for g in a] == [g.pose for g in b]
    assert [g.pose for g in a] != [g.pose for g in c]
