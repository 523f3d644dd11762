"""The grounded guidance generator: deterministic, states only measured facts, varied, and read back by the parser."""

import os
import re
import subprocess
import sys
import tomllib
from functools import cache, lru_cache
from importlib import resources

import numpy as np
import pytest

from dexgys.language import GRASP_TYPES, STATED_KEYS, GraspFacts, grounded_guidance, parse_guidance, tasks_for
from dexgys.language.guidance import GuidanceError
from dexgys.language.lexicon import APPROACH_PHRASES, CATEGORY_NOUNS, category_parts, part_phrases

CATEGORIES = category_parts()
FINGERS = ("thumb", "index", "middle", "ring", "little", "palm")
INTENT_IDS = {"use": "0001", "hold": "0002", "lift": "0003", "handover": "0004"}
APPROACH_OF = {"top": "above", "bottom": "below", "side": "side"}


def random_facts(rng: np.random.Generator) -> GraspFacts:
    """Any plausible-or-not grasp on a procedural category: 1-3 touched parts, random tips, type, approach, avoid."""
    cat = list(CATEGORIES)[int(rng.integers(len(CATEGORIES)))]
    labels = CATEGORIES[cat]
    parts = list(labels)
    k = int(rng.integers(1, min(3, len(parts)) + 1))
    chosen = [parts[int(i)] for i in rng.choice(len(parts), size=k, replace=False)]
    fingers = [f for f in FINGERS if rng.random() < (0.75 if f != "palm" else 0.25)] or ["thumb"]
    by_part: dict[str, list[str]] = {p: [] for p in chosen}
    for f in fingers:
        by_part[chosen[int(rng.integers(k))]].append(f)
    touched = [f for fs in by_part.values() for f in fs]
    grasp = None if rng.random() < 0.2 else GRASP_TYPES[int(rng.integers(len(GRASP_TYPES)))]
    approach = None if rng.random() < 0.3 else ("above", "below", "side")[int(rng.integers(3))]
    return GraspFacts(
        category=cat,
        action_id=("0001", "0002", "0003", "0004")[int(rng.integers(4))],
        by_part={p: tuple(fs) for p, fs in by_part.items() if fs},
        tips_only=frozenset(f for f in touched if rng.random() < 0.5),
        grasp_type=grasp,
        approach=approach,
        avoid=tuple(p for p in parts if p not in by_part and rng.random() < 0.5),
        part_words=labels if rng.random() < 0.8 else {},
    )


@lru_cache(maxsize=1)
def intent_facts() -> tuple[GraspFacts, ...]:
    """One GraspFacts per variant of the intent library, as the builder would measure it on a good grasp."""
    lib = tomllib.loads(resources.files("dexgys").joinpath("synthesis", "intents.toml").read_text())
    out = []
    for cat, intents in lib.items():
        for intent, variants in intents.items():
            for v in variants:
                by_part: dict[str, list[str]] = {}
                tips: set[str] = set()
                for c in v["contacts"]:
                    by_part.setdefault(c["part"], []).extend(c["fingers"])
                    if c.get("segments") == ["distal"]:
                        tips |= set(c["fingers"])
                free = tuple(p for p in CATEGORIES[cat] if p not in by_part and p != v.get("place"))
                out.append(
                    GraspFacts(
                        cat,
                        INTENT_IDS[intent],
                        {p: tuple(f) for p, f in by_part.items()},
                        frozenset(tips),
                        v["grasp"],
                        APPROACH_OF.get(v.get("approach", "any")),
                        free,
                        CATEGORIES[cat],
                    )
                )
    return tuple(out)


@lru_cache(maxsize=1)
def samples() -> tuple:
    """(facts, guidance, parsed) for 2000 random grasps and 8 sentences of every intent-library variant."""
    rng = np.random.default_rng(2024)
    facts = [random_facts(rng) for _ in range(2000)]
    facts += [f for f in intent_facts() for _ in range(8)]
    out = []
    for i, f in enumerate(facts):
        g = grounded_guidance(f, seed=10_000 + i)
        out.append((f, g, parse_guidance(g.text, list(CATEGORIES[f.category]), f.category)))
    return tuple(out)


def _mismatches(f: GraspFacts, g, p) -> list[str]:
    errs = []
    if p.contacts != dict(g.mentions):
        errs.append(f"mentions {dict(g.mentions)} read as {p.contacts}")
    for key, got in (
        ("approach", p.approach),
        ("grasp_type", p.grasp_type),
        ("finger_count", p.finger_count),
        ("tips", p.tips or None),
        ("avoid", p.avoid or None),
    ):
        if g.stated.get(key) != got:
            errs.append(f"{key} {g.stated.get(key)!r} read as {got!r}")
    if set(p.parts) != {part for part, _ in g.mentions}:
        errs.append(f"parts {sorted(p.parts)}")
    return errs


MUG = GraspFacts(
    "mug",
    "0001",
    {"handle": ("thumb", "index", "middle"), "body": ("ring", "little")},
    tips_only=frozenset({"thumb", "index"}),
    grasp_type="hook",
    approach="side",
    avoid=(),
    part_words={"handle": "handle", "body": "body"},
)


def test_same_facts_and_seed_give_the_same_sentence():
    texts = [grounded_guidance(MUG, seed=s).text for s in range(40)]
    assert texts == [grounded_guidance(MUG, seed=s).text for s in range(40)]
    assert len(set(texts)) >= 35


def test_sentences_do_not_depend_on_hash_randomisation():
    code = (
        "from dexgys.language import GraspFacts, grounded_guidance\n"
        "f = GraspFacts('trigger_sprayer', '0001', {'trigger': ('index',), 'body': ('thumb', 'middle', 'ring')},"
        " frozenset({'index'}), 'index_press', 'side', ('nozzle', 'collar'))\n"
        "print('|'.join(grounded_guidance(f, s).text for s in range(30)))"
    )
    outs = {
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONHASHSEED": seed, "OMP_NUM_THREADS": "1"},
        ).stdout
        for seed in ("0", "4242")
    }
    assert len(outs) == 1 and outs.pop().count("|") == 29


def test_a_known_sentence_is_stable_across_machines():
    # Pinned: numpy's default_rng and the phrase tables decide it; a change here changes every built dataset.
    g = grounded_guidance(MUG, seed=7)
    assert g.text == (
        "I need to use the coffee mug; please make contact with the handle sideways using your thumb, "
        "pointer and middle fingers while you keep your ring finger and pinky around the body."
    )
    assert g.stated == {"approach": "side"}
    assert g.brief == "To use a mug"


def test_every_generated_sentence_is_read_back_exactly():
    bad = [(g.text, e) for f, g, p in samples() if (e := _mismatches(f, g, p))]
    assert not bad, f"{len(bad)} of {len(samples())} misread, e.g. {bad[:3]}"


def test_word_count_and_form():
    for _, g, _ in samples():
        assert 8 <= g.n_words <= 35, g.text
        assert g.text[0].isupper() and g.text[-1] in ".?", g.text
        assert "  " not in g.text and ",," not in g.text and " ," not in g.text, g.text
        assert set(g.stated) <= set(STATED_KEYS)


@cache
def _placeholders(category: str) -> tuple[re.Pattern[str], re.Pattern[str]]:
    """Patterns for a category's object nouns and part words (longest first, so "spray bottle" beats "bottle")."""
    nouns = sorted({n for ns in CATEGORY_NOUNS.values() for n, _ in ns}, key=len, reverse=True)
    parts = sorted(part_phrases(tuple(CATEGORIES[category]), CATEGORIES[category]), key=len, reverse=True)
    return tuple(re.compile(r"\b(" + "|".join(map(re.escape, ws)) + r")\b") for ws in (nouns, parts))


def _form(text: str, category: str) -> str:
    """The sentence with object nouns, part words and finger words replaced by placeholders."""
    nouns, parts = _placeholders(category)
    t = parts.sub("<P>", nouns.sub("<O>", text.lower()))
    t = re.sub(
        r"\b(index finger|forefinger|pointer finger|middle finger|ring finger|little finger|pinky|thumb|palm)\b",
        "<F>",
        t,
    )
    t = re.sub(r"\b(index|pointer|middle|ring|little)\b(?=(,| and)[a-z ,]* finger| finger)", "<F>", t)
    t = re.sub(r"<F> (fingertips|fingertip|fingers|finger|tip)\b", "<F>", t)
    return re.sub(r"<F>((, | and | and your )<F>)+", "<F>", t)


def test_thousands_of_distinct_sentence_forms():
    rng = np.random.default_rng(5)
    forms = set()
    for i in range(4000):
        f = random_facts(rng)
        forms.add(_form(grounded_guidance(f, seed=i).text, f.category))
    assert len(forms) >= 3000
    # Variety is in the wording, not only in the facts: one fixed grasp alone has well over a thousand forms.
    one = {_form(grounded_guidance(MUG, seed=i).text, "mug") for i in range(2000)}
    assert len(one) >= 1500


def test_each_optional_fact_is_sometimes_stated_and_sometimes_not():
    rows = samples()
    rates = {}
    for key, available in (
        ("approach", lambda f: f.approach is not None),
        ("grasp_type", lambda f: f.grasp_type is not None),
        ("avoid", lambda f: bool(f.avoid)),
        ("task", lambda f: bool(tasks_for(f.category, f.action_id))),
        ("tips", lambda f: any(set(fs) <= f.tips_only for fs in f.by_part.values())),
        ("finger_count", lambda f: "palm" not in f.touching),
    ):
        pool = [g for f, g, _ in rows if available(f)]
        rates[key] = sum(key in g.stated for g in pool) / len(pool)
    assert 0.35 <= rates["approach"] <= 0.6, rates
    assert 0.3 <= rates["grasp_type"] <= 0.6, rates
    assert 0.2 <= rates["avoid"] <= 0.4, rates
    assert 0.2 <= rates["task"] <= 0.4, rates
    assert 0.1 <= rates["tips"] <= 0.4, rates
    assert 0.1 <= rates["finger_count"] <= 0.4, rates


def test_contacts_always_name_the_main_part_and_usually_all_parts():
    rows = samples()
    for f, g, _ in rows:
        named = dict(g.mentions)
        assert f.main_part in named, g.text
        assert all(f.by_part[p] == fs for p, fs in named.items()), g.text  # a named part gets all its fingers
    multi = [(f, g) for f, g, _ in rows if len(f.by_part) > 1]
    assert sum(len(g.mentions) == len(f.by_part) for f, g in multi) / len(multi) >= 0.7


def test_no_approach_words_without_an_approach():
    phrases = sorted(APPROACH_PHRASES, key=len, reverse=True)
    checked = 0
    for f, g, p in samples():
        if f.approach is None:
            checked += 1
            text = " ".join(re.findall(r"[a-z'-]+", g.text.lower()))
            assert not [w for w in phrases if re.search(rf"\b{re.escape(w)}\b", text)], g.text
            assert p.approach is None
        elif "approach" in g.stated:
            assert g.stated["approach"] == f.approach
    assert checked > 300


def test_grasp_words_only_for_the_measured_grasp_type():
    cue = re.compile(r"\b(pinch\w*|wrap\w*|hook\w*|hang\w*|tripod|pen|fist|key grip|power grip|power grasp)\b")
    for f, g, _ in samples():
        if "grasp_type" in g.stated:
            assert g.stated["grasp_type"] == f.grasp_type
        else:
            assert not cue.search(g.text.lower()), g.text


def test_whole_hand_only_with_the_palm_and_every_finger():
    seen = 0
    for f, g, _ in samples():
        if re.search(r"\b(whole|entire) hand\b", g.text):
            seen += 1
            assert any("palm" in fs and len(fs) >= 5 for fs in f.by_part.values()), g.text
    assert seen > 5


def test_tip_words_only_for_fingers_touching_with_their_tips():
    tip = re.compile(r"fingertip|\btips? of your|\bthumb tip\b")
    seen = 0
    for f, g, _ in samples():
        if tip.search(g.text):
            seen += 1
            assert g.stated.get("tips"), g.text
        if "tips" in g.stated:
            assert set(g.stated["tips"]) <= f.tips_only, g.text
    assert seen > 100


def test_counts_only_for_fully_described_palm_free_grasps():
    for f, g, _ in samples():
        if "finger_count" in g.stated:
            assert g.stated["finger_count"] == len(f.digits)
            assert "palm" not in f.touching and len(g.mentions) == len(f.by_part), g.text


def test_avoided_parts_are_untouched_parts():
    for f, g, _ in samples():
        if "avoid" in g.stated:
            assert set(g.stated["avoid"]) <= set(f.avoid) and not set(g.stated["avoid"]) & set(f.by_part)
    with pytest.raises(GuidanceError, match="touched"):
        GraspFacts("knife", "0001", {"handle": ("thumb",)}, avoid=("handle",))


def test_task_words_fit_the_category_and_intent():
    assert set(CATEGORIES) <= set(CATEGORY_NOUNS)
    for cat in CATEGORIES:
        assert tasks_for(cat, "0001"), f"no use-task words for {cat}"
    for f, g, _ in samples():
        if "task" in g.stated:
            assert g.stated["task"] in {k for k, _ in tasks_for(f.category, f.action_id)}
    assert tasks_for("knife", "0001")[0] == ("cut", "cut bread with {obj}")
    assert "pass_safely" in dict(tasks_for("knife", "0004")) and "pass_safely" not in dict(tasks_for("mug", "0004"))


def test_index_press_is_a_verb_on_the_index_finger():
    f = GraspFacts(
        "power_drill",
        "0001",
        {"trigger": ("index",), "handle": ("thumb", "middle")},
        grasp_type="index_press",
        part_words=CATEGORIES["power_drill"],
    )
    texts = [g.text for s in range(60) if "grasp_type" in (g := grounded_guidance(f, s)).stated]
    assert len(texts) >= 15
    assert all(re.search(r"\b(pull|squeez|press|push|click)\w*\b", t) for t in texts)


def test_palm_only_and_unknown_categories():
    palm = GraspFacts("bowl", "0003", {"base": ("palm",)}, grasp_type="power_wrap")
    for s in range(20):
        g = grounded_guidance(palm, s)
        assert dict(g.mentions) == {"base": ("palm",)} and "finger_count" not in g.stated
        assert parse_guidance(g.text, ["body", "rim", "base"], "bowl").contacts == {"base": ("palm",)}
    odd = GraspFacts("camera", "0002", {"lens_ring": ("thumb", "index"), "grip_body": ("middle", "ring")})
    for s in range(20):
        g = grounded_guidance(odd, s)
        assert "camera" in g.text
        assert parse_guidance(g.text, ["lens_ring", "grip_body"]).contacts == dict(g.mentions), g.text


def test_facts_are_checked():
    with pytest.raises(GuidanceError, match="unknown finger"):
        GraspFacts("mug", "0001", {"handle": ("thumb", "toe")})
    with pytest.raises(GuidanceError, match="touches both"):
        GraspFacts("mug", "0001", {"handle": ("thumb",), "body": ("thumb",)})
    with pytest.raises(GuidanceError, match="grasp_type"):
        GraspFacts("mug", "0001", {"handle": ("thumb",)}, grasp_type="claw")
    with pytest.raises(GuidanceError, match="approach"):
        GraspFacts("mug", "0001", {"handle": ("thumb",)}, approach="left")
    with pytest.raises(GuidanceError, match="action_id"):
        GraspFacts("mug", "0009", {"handle": ("thumb",)})
    with pytest.raises(GuidanceError, match="no contact"):
        GraspFacts("mug", "0001", {"handle": ()})
    f = GraspFacts("mug", "0001", {"handle": ["middle", "thumb"]}, tips_only=frozenset({"thumb", "ring", "palm"}))
    assert f.by_part == {"handle": ("thumb", "middle")} and f.tips_only == {"thumb"}
    assert f.part_words == {"handle": "handle"}
