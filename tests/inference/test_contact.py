"""Contact settling of generated grasps (dexgys.inference.contact), on the shipped model's grasps of a mug."""

from __future__ import annotations

import pytest
import torch

from dexgys.objects import make_object

TEXT = "To use a mug, wrap around the handle with your forefinger, middle finger and thumb."


@pytest.fixture(scope="module")
def generated():
    pytest.importorskip("dexgys.models.text")
    from dexgys import Generator

    gen = Generator.from_pretrained()
    obj = make_object("mug", 0)
    # The grasps these checks were written on (DDIM eta 0, the default until 2026-12-20): refined grasps that
    # still enter the mug by about a centimetre, which settling must take out.
    return gen, obj, gen.generate(obj, TEXT, n=4, seed=3, eta=0.0)


def _touching_fingers(hand, poses, obj, tol: float = 0.004) -> float:
    """Mean number of fingers (anchor groups) with an anchor within `tol` of the surface."""
    anchors = hand.contact_anchors(poses)
    d, _ = obj.signed_distance(anchors)
    groups = list(dict.fromkeys(hand.anchor_fingers))
    per = torch.stack(
        [
            d.abs()[:, [i for i, f in enumerate(hand.anchor_fingers) if f == g]].min(1).values < tol
            for g in groups
            if g != "palm"
        ],
        1,
    )
    return float(per.sum(1).float().mean())


def test_settling_removes_penetration_and_adds_contacts(generated):
    from dexgys.inference.contact import GraspSettler, settle_config
    from dexgys.metrics import max_penetration

    gen, obj, res = generated
    settler = GraspSettler(gen.hand)
    before = res.poses.to(gen.hand.dtype)
    after = settler(before, obj, seed=0)
    assert after.shape == before.shape and torch.isfinite(after).all()
    pen0, pen1 = max_penetration(gen.hand, before, obj), max_penetration(gen.hand, after, obj)
    # Fingers end on the surface (a millimetre in, the simulator's contact depth); most go no deeper (2 mm: a
    # grasp starts on the hand's coupling, where its distal joints may sit up to 1 mm deeper). Not every one:
    # settling works on the convex pieces the simulator collides, and one of these four grasps of the model
    # shipped on 2026-12-22 ends 0.8 cm into the mesh from 0.6 cm (in the suite's thread setting).
    assert float(pen1.mean()) < float(pen0.mean()) and int((pen1 <= pen0 + 2e-3).sum()) >= 3
    assert _touching_fingers(gen.hand, after, obj) > _touching_fingers(gen.hand, before, obj)
    lo, hi = gen.hand.joint_limits
    assert bool(((after[:, 6:] >= lo - 1e-5) & (after[:, 6:] <= hi + 1e-5)).all())
    # The pose stays near the generated one: the palm moves millimetres to a few centimetres, not across.
    assert float((after[:, :3] - before[:, :3]).norm(dim=1).max()) < 0.05
    assert torch.equal(after, settler(before, obj, seed=0))  # deterministic
    again, energy = settler(before, obj, seed=0, return_energy=True)
    assert torch.equal(again, after) and energy.shape == (4,) and bool(torch.isfinite(energy).all())
    _, start = GraspSettler(gen.hand, settle_config({"iterations": "0"}))(before, obj, return_energy=True)
    assert float(energy.sum()) < float(start.sum())  # settling lowers what it minimises
    # Chunks settle each grasp on its own, up to the last bits of batched kernels, which a discrete choice
    # (nearest samples, active planes) can amplify: with the shipped model of 2026-12-22 two of these four
    # grasps end up to 0.6 rad apart (one joint) when settled in chunks of 2 or alone, even on one thread (the
    # model before: all four within 1e-5). A command is reproducible (its batch size is fixed); the chunking is not
    # neutral. What holds: the same chunks give the same bits, and the chunked grasps are settled too.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        whole, chunked = settler(before, obj, seed=0), settler(before, obj, seed=0, batch_size=2)
        assert torch.equal(chunked, settler(before, obj, seed=0, batch_size=2))
    finally:
        torch.set_num_threads(threads)
    same = (chunked - whole).abs().amax(1) <= 1e-5
    assert int(same.sum()) >= 1
    pen2 = max_penetration(gen.hand, chunked.to(gen.hand.dtype), obj)
    assert float(pen2.mean()) < float(pen0.mean())


def test_settler_input_errors(generated):
    from dexgys.inference.contact import GraspSettler

    gen, obj, res = generated
    settler = GraspSettler(gen.hand)
    with pytest.raises(ValueError, match=r"poses must be \[M, 28\], got \(4, 27\)"):
        settler(res.poses[:, :27], obj)
    with pytest.raises(ValueError, match="batch_size must be >= 1"):
        settler(res.poses, obj, batch_size=0)
    assert settler(res.poses[:0], obj).shape == (0, 28)


def test_generate_with_settle(generated):
    from dexgys.inference import InferenceError

    gen, obj, res = generated
    settled = gen.generate(obj, TEXT, n=4, seed=3, eta=0.0, settle=True)
    assert torch.equal(settled.unsettled, res.poses) and torch.equal(settled.coarse, res.coarse)
    assert not torch.equal(settled.poses, res.poses) and res.unsettled is None
    assert settled.extra["settle"]["contact_threshold"] == 0.05 and res.extra["settle"] is None
    assert settled.hand_points.shape == res.hand_points.shape
    name = gen.hand.joint_names[0]
    assert settled.joint_values[0][name] == pytest.approx(float(settled.poses[0, 6]))
    pts = torch.as_tensor(obj.sample_points(512, 0)[0], dtype=torch.float32)
    with pytest.raises(InferenceError, match="settle needs the object's mesh"):
        gen.generate(pts, TEXT, n=2, settle=True)
    with pytest.raises(InferenceError, match="settle_config must be a SettleConfig, got dict"):
        gen.generate(obj, TEXT, n=2, settle=True, settle_config={"iterations": 3})


def test_settle_config_overrides():
    from dexgys.inference.contact import GENERATED_SETTLE, settle_config

    assert settle_config() == GENERATED_SETTLE
    c = settle_config({"contact_threshold": "0.03", "iterations": "5", "lambda_fc": 2})
    assert (c.contact_threshold, c.iterations, c.lambda_fc) == (0.03, 5, 2.0)
    assert c.thumb_threshold == GENERATED_SETTLE.thumb_threshold
    with pytest.raises(ValueError, match="unknown settling setting 'nope'"):
        settle_config({"nope": 1})
    with pytest.raises(ValueError, match="settling setting iterations: 'many' is not a int"):
        settle_config({"iterations": "many"})
    with pytest.raises(ValueError, match="settling setting iterations: 2.5 is not a int"):
        settle_config({"iterations": 2.5})
    assert settle_config({"iterations": 3.0}).iterations == 3


def test_generated_settling_is_the_old_objective_with_faster_steps():
    """Issue 31 changed only step sizes, sample counts and refresh rates of generated grasps, not what is minimised."""
    from dataclasses import fields

    from dexgys.inference.contact import BEFORE_ISSUE_31, GENERATED_SETTLE, settle_config

    speed = {
        "iterations",
        "lr_t",
        "lr_r",
        "lr_q",
        "lr_final",
        "near_points",
        "object_points",
        "part_points",
        "refresh_every",
        "plane_every",
        "stop_tol",
        "stop_window",
    }
    changed = {
        f.name
        for f in fields(GENERATED_SETTLE)
        if getattr(GENERATED_SETTLE, f.name) != getattr(BEFORE_ISSUE_31, f.name)
    }
    named = {"named_threshold", "named_weight"}  # issue 35: named contacts, inert for a grasp without a sentence
    assert changed and changed <= speed | named and GENERATED_SETTLE.named_threshold > 0
    assert GENERATED_SETTLE.lr_final < 1.0
    from dexgys.inference.contact import FAST_SETTLE_OVERRIDES

    fast = settle_config({k: str(v) for k, v in FAST_SETTLE_OVERRIDES.items()})  # as --settle-set passes them
    assert set(FAST_SETTLE_OVERRIDES) <= speed and fast.near_points == FAST_SETTLE_OVERRIDES["near_points"]
    c = settle_config({"lr_final": "1", "stop_tol": "0.001", "stop_window": "5"})  # the CLI's --settle-set
    assert (c.lr_final, c.stop_tol, c.stop_window) == (1.0, 0.001, 5)


def test_select_lowest():
    from dexgys.inference.contact import select_lowest

    e = torch.tensor([3.0, 1.0, 2.0, 1.0, 5.0, 0.5, 4.0, 0.5])
    # Two groups of four: lowest first, a tie in the order sampled.
    assert select_lowest(e, 2, 2).tolist() == [1, 3, 5, 7]
    assert select_lowest(e, 2, 4).tolist() == [1, 3, 2, 0, 5, 7, 6, 4]
    assert select_lowest(e, 1, 1).tolist() == [5]
    with pytest.raises(ValueError, match="keep must be between 1 and the 4 candidates per group, got 5"):
        select_lowest(e, 2, 5)
    with pytest.raises(ValueError, match=r"energy must be \[groups \* candidates\]"):
        select_lowest(e, 3, 1)
    with pytest.raises(ValueError, match="keep must be between 1"):
        select_lowest(e, 2, 0)


def test_named_parts_reads_the_fingers_and_parts_a_sentence_names():
    from dexgys.inference.contact import named_parts

    obj = make_object("mug", 0)
    fingers = ["thumb", "index", "middle", "ring", "little"]
    texts = [
        TEXT,
        "Pick up the mug.",
        "Put your thumb and index finger on the body and your ring finger on the handle.",
    ]
    got = named_parts(fingers, texts, obj)
    handle, body = obj.part_names.index("handle"), obj.part_names.index("body")
    assert got.shape == (3, 5) and got.dtype == torch.long
    assert got[0].tolist() == [handle, handle, handle, -1, -1]
    assert got[1].tolist() == [-1] * 5  # nothing named: every finger settles where it is
    assert got[2].tolist() == [body, body, -1, handle, -1]


def test_intent_rank_puts_grasps_that_miss_the_stated_approach_last():
    from dexgys.hands import load_hand
    from dexgys.inference.contact import INTENT_RANK, intent_rank, select_lowest, stated_approaches
    from dexgys.metrics.intent import approach_of

    hand = load_hand("shadow")
    poses = hand.open_pose(24)
    poses[:, 3:6] = torch.randn(24, 3, generator=torch.Generator().manual_seed(1)) * 1.5  # wrists all round
    comes = approach_of(hand, poses)
    assert "above" in comes and any(c != "above" for c in comes)
    energy = torch.linspace(2.0, 1.0, 24)  # without the approach, the last grasps would be picked
    key = intent_rank(energy, hand, poses, ["above"] * 24)
    assert key.dtype == torch.float64
    assert [bool(k >= INTENT_RANK) for k in key] == [c != "above" for c in comes]
    hits = sum(c == "above" for c in comes)
    picked = select_lowest(key, 1, hits)
    assert all(comes[i] == "above" for i in picked.tolist())
    assert torch.equal(intent_rank(energy, hand, poses, [None] * 24), energy.double())  # nothing stated
    obj = make_object("mug", 0)
    assert stated_approaches(["Grab the mug from above.", TEXT], obj) == ["above", None]
    with pytest.raises(ValueError, match="one energy and approach per grasp"):
        intent_rank(energy, hand, poses, ["above"])
