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


def test_synthesize_object_deals_the_need_over_variants(sprayer, monkeypatch):
    """Every variant is asked once before any twice; a failed variant's share goes to another's surplus."""
    syn = HumanGraspSynthesizer(SynthesisConfig(candidates_per_grasp=4.0, min_candidates=4))
    variants = variants_for("trigger_sprayer", parts=list(sprayer.part_names))
    failing = variants[0].key
    calls: list[list[tuple[str, int, int]]] = []

    def fake_many(obj, jobs):  # type: ignore[no-untyped-def]
        calls.append([(v.key, n, limit) for v, n, _, limit in jobs])
        # A variant returns `limit` grasps (its share and as much surplus), except the failing one.
        return [[] if v.key == failing else [f"{v.key}#{k}" for k in range(limit)] for v, _, _, limit in jobs]

    monkeypatch.setattr(syn, "synthesize_many", fake_many)
    need = len(variants) - 1
    got = syn.synthesize_object(sprayer, need, seed=0)
    assert len(got) == need and len(calls) == 1
    asked = [k for k, _, _ in calls[0]]
    assert len(asked) == len(set(asked)) == need  # one grasp from each of `need` distinct variants
    assert all(n == 4 for _, n, _ in calls[0])
    if failing in asked:  # its grasp came from another variant's surplus
        assert sum(g.endswith("#1") for g in got) == 1
    # Twice as many grasps as variants: every variant is asked for two, in one round.
    calls.clear()
    got = syn.synthesize_object(sprayer, 2 * len(variants), seed=0)
    assert {k for k, _, _ in calls[0]} == {v.key for v in variants}
    assert all(n == 8 for _, n, _ in calls[0])


def test_force_closure_term_has_a_gradient_toward_opposition():
    from dexgys.synthesis.human import contact_energy

    # Two fingers on a 4 cm cube's samples: one anchor each. Normals of the faces x = +-0.02 oppose.
    g = torch.linspace(-0.02, 0.02, 9)
    yy, zz = torch.meshgrid(g, g, indexing="ij")
    face = torch.stack([torch.full_like(yy, 0.02), yy, zz], -1).reshape(-1, 3)
    top = torch.stack([yy, zz, torch.full_like(yy, 0.02)], -1).reshape(-1, 3)
    pts = torch.cat([face, face * torch.tensor([-1.0, 1, 1]), top])
    nrm = torch.cat(
        [
            torch.tensor([[1.0, 0, 0]]).expand(81, 3),
            torch.tensor([[-1.0, 0, 0]]).expand(81, 3),
            torch.tensor([[0.0, 0, 1]]).expand(81, 3),
        ]
    )
    tables = (
        torch.tensor([[0], [1]]),
        torch.ones(1, 2, 1, dtype=torch.bool),
        torch.stack([pts, pts]),
        torch.stack([nrm, nrm]),
    )
    cfg = SynthesisConfig(w_contact=0.0, w_force_closure=1.0)
    opposed = torch.tensor([[[0.021, 0.0, 0.0], [-0.021, 0.0, 0.0]]])
    same = torch.tensor([[[0.021, 0.0, 0.0], [0.021, 0.01, 0.0]]])
    assert float(contact_energy(opposed, tables, True, cfg)) < 1e-3
    assert float(contact_energy(same, tables, True, cfg)) > 0.9
    # Near the cube's top edge the second finger's normal blends +x with +z: the gradient is not zero.
    edge = torch.tensor([[[0.021, 0.0, 0.0], [0.019, 0.0, 0.021]]], requires_grad=True)
    contact_energy(edge, tables, True, cfg).sum().backward()
    assert float(edge.grad.abs().sum()) > 1e-3
    assert float(contact_energy(opposed, tables, False, cfg)) == 0.0
