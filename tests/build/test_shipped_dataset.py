"""The shipped `default` Shadow dataset (`datasets/shadow-default/`): format, filter, split and provenance."""

import json
from collections import defaultdict
from pathlib import Path

import pytest

from dexgys.build.builder import BuildConfig, passes_quality, plan_objects
from dexgys.data.dataset import EXTRAS_FILE, record_key
from dexgys.data.records import read_records
from dexgys.objects.generator import object_id

ROOT = Path(__file__).resolve().parents[2] / "datasets" / "shadow-default"


@pytest.fixture(scope="module")
def shipped():
    summary = json.loads((ROOT / "build_summary.json").read_text())
    recs = {s: read_records(ROOT / f"{s}.json", dof=22) for s in ("train", "test")}
    extras = {s: json.loads((ROOT / EXTRAS_FILE.format(split=s)).read_text()) for s in ("train", "test")}
    return summary, recs, extras


def test_it_is_the_default_shadow_build(shipped):
    summary, recs, _ = shipped
    cfg = summary["config"]
    assert (cfg["hand"], cfg["preset"], cfg["quality"], cfg["protocol"]) == (
        "shadow",
        "default",
        "sim",
        "dexgys-gravity6",
    )
    assert summary["train"] == len(recs["train"]) and summary["test"] == len(recs["test"])
    assert summary["counts"]["described"] == len(recs["train"]) + len(recs["test"])
    planned = {object_id(c, k) for c, k in plan_objects(BuildConfig(out=ROOT, preset="default"))}
    assert {r.obj_id for s in recs.values() for r in s} <= planned


def test_every_record_passed_the_filter_and_has_extras(shipped):
    _, recs, extras = shipped
    for s in ("train", "test"):
        assert len(extras[s]) == len(recs[s])
        for r in recs[s]:
            e = extras[s][record_key(r)]
            assert e["hand"] == "shadow" and e["brief"] and e["stated"]["mentions"]
            assert passes_quality(e["metrics"], "sim") and e["metrics"]["max_penetration"] <= 0.005


def test_split_is_by_object_about_80_20_in_each_category(shipped):
    _, recs, _ = shipped
    objs = {s: defaultdict(set) for s in recs}
    for s, rs in recs.items():
        for r in rs:
            objs[s][r.cate_id].add(r.obj_id)
    for cat in objs["train"]:
        train, test = objs["train"][cat], objs["test"].get(cat, set())
        assert not train & test
        assert len(test) <= 0.3 * (len(train) + len(test)) + 1


def test_every_test_sentence_says_what_its_record_states(shipped):
    """Grounded guidance: read back by the parser, each sentence names the contacts and approach its extras
    record as stated (what the intent metrics score against), no more and no less."""
    from dexgys.language import parse_guidance
    from dexgys.objects import load_object

    summary, recs, extras = shipped
    assert summary["config"]["guidance"] == "grounded"
    parts: dict[str, list[str]] = {}
    for r in recs["test"]:
        if r.obj_id not in parts:
            root = ROOT / "objects"
            parts[r.obj_id] = (
                load_object(r.obj_id, root=str(root)) if root.is_dir() else load_object(r.obj_id)
            ).part_names
        stated = extras["test"][record_key(r)]["stated"]
        got = parse_guidance(r.guidance, parts[r.obj_id], r.cate_id)
        pairs = {(f, p) for p, fingers in got.mentions for f in fingers}
        assert pairs == {(f, p) for p, fingers in stated["mentions"] for f in fingers}, r.guidance
        assert got.approach == stated.get("approach"), r.guidance
