"""The intent library: coverage of categories and intents, valid parts, clear errors."""

from __future__ import annotations

import pytest

from dexgys.objects import categories
from dexgys.objects.generator import category_table
from dexgys.synthesis.intents import INTENTS, IntentError, load_intents, parse_library, variants_for


def test_every_category_has_all_four_intents_with_variants():
    lib = load_intents()
    assert set(lib) == set(categories())
    for cat, table in lib.items():
        assert set(table) == set(INTENTS), cat
        assert sum(len(v) for v in table.values()) >= 8, cat


def test_parts_exist_and_action_ids():
    parts = {c: set(t["parts"]) for c, t in category_table().items()}
    for cat, table in load_intents().items():
        for intent, vs in table.items():
            for v in vs:
                assert v.action_id == INTENTS[intent]
                assert v.place in parts[cat]
                assert all(c.part in parts[cat] for c in v.contacts)


def test_examples_from_the_issue():
    use = variants_for("trigger_sprayer", "use")
    assert all(v.finger_parts()["index"] == "trigger" for v in use)
    handover = variants_for("knife", "0004")
    assert all(set(v.finger_parts().values()) == {"blade"} for v in handover)


def test_bad_entries_name_the_field():
    text = '[[mug.use]]\nname = "a"\ngrasp = "squeeze"\ncontacts = [{ fingers = ["index"], part = "handle" }]\n'
    with pytest.raises(IntentError, match=r"lib.toml: mug.use\[0\]: grasp 'squeeze'"):
        parse_library(text, "lib.toml", {"mug": ["body", "handle"]})
    text = '[[mug.use]]\nname = "a"\ngrasp = "hook"\ncontacts = [{ fingers = ["index"], part = "spout" }]\n'
    with pytest.raises(IntentError, match=r"contacts\[0\]: part 'spout'"):
        parse_library(text, "lib.toml", {"mug": ["body", "handle"]})
    with pytest.raises(IntentError, match="intent 'drink'"):
        variants_for("mug", "drink")
