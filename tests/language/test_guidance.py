import re

import pytest

from dexgys.language.guidance import (
    FINGER_SYNONYMS,
    GuidanceError,
    brief_instruction,
    offline_guidance,
    record_seed,
)
from dexgys.language.words import contact_description

FIVE = ["thumb", "index", "middle", "ring", "little"]


def _named_fingers(text: str) -> set[str]:
    """Fingers a sentence names, with the compact plural ('middle, ring and little fingers') expanded."""
    t = text.lower()
    if "all your fingers" in t or "all five fingers" in t:
        return set(FIVE)
    found = set()
    for finger, words in FINGER_SYNONYMS.items():
        if any(re.search(rf"\b{w}\b", t) for w in words):
            found.add(finger)
    for head in ("index", "middle", "ring", "little"):
        if re.search(rf"\b{head}(,| and) [a-z, ]*fingers\b", t) or re.search(rf"\b{head} fingers\b", t):
            found.add(head)
    return found


def test_brief():
    assert brief_instruction("0001", "trigger_sprayer") == "To use a trigger sprayer"
    assert brief_instruction("0004", "apple") == "To hand over an apple"
    with pytest.raises(GuidanceError, match="action_id"):
        brief_instruction("0009", "mug")


CASES = [
    (
        "0001",
        "trigger_sprayer",
        {"trigger": ["index"], "body": ["thumb", "middle", "ring", "little"]},
        {"body": "bottle"},
    ),
    ("0002", "mug", {"handle": ["thumb", "index", "middle"], "body": ["ring", "little"]}, {}),
    ("0004", "knife", {"blade": ["thumb", "index"]}, {}),
    ("0003", "bowl", {"body": FIVE}, {}),
    ("0001", "lotion_pump", {"pump_head": ["index"], "body": ["thumb", "middle", "ring"]}, {"pump_head": "pump head"}),
]


@pytest.mark.parametrize("action,category,by_part,words", CASES)
def test_offline_sentences_name_exactly_the_contacts(action, category, by_part, words):
    brief = brief_instruction(action, category)
    texts = set()
    all_parts = {"trigger", "body", "bottle", "handle", "blade", "pump head", "nozzle", "cap", "spine"}
    for seed in range(30):
        g = offline_guidance(brief, by_part, FIVE, words, seed=seed)
        assert g.text.startswith(brief) and g.text.endswith(".")
        assert 10 <= g.n_words <= 25, g.text
        expected = {f for fs in by_part.values() for f in fs}
        assert _named_fingers(g.text[len(brief) :]) == expected, g.text
        named_parts = {w for w in all_parts if re.search(rf"\bthe {w}\b", g.text)}
        assert named_parts == {words.get(p, p.replace("_", " ")) for p in by_part}, g.text
        texts.add(g.text)
    assert len(texts) >= 5  # varied
    assert (
        offline_guidance(brief, by_part, FIVE, words, seed=7).text
        == offline_guidance(brief, by_part, FIVE, words, seed=7).text
    )


def test_offline_needs_contacts():
    with pytest.raises(GuidanceError, match="no contact"):
        offline_guidance("To use a mug", {}, FIVE)


def test_record_seed_is_stable():
    assert record_seed("a", 1) == record_seed("a", 1) != record_seed("a", 2)
    assert record_seed("mug", "0001", 3) == 3066826606251013493  # sha256-based: the same on every machine and run


def test_contact_description_matches_paper_form():
    from dexgys.data.contacts import ContactInfo

    info = ContactInfo({"thumb": "body", "index": "trigger", "middle": "body", "ring": "body", "little": "body"})
    assert contact_description(info) == (
        "thumb, middle finger, ring finger and little finger touch the body. forefinger touches the trigger."
    )
    assert contact_description(ContactInfo({"thumb": None})) == "no finger touches the object."
