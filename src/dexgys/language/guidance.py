"""Language guidance: brief instructions, and the built-in offline generator of fine-grained sentences.

The offline generator turns a brief instruction ("To use a trigger sprayer") and contact information
(which finger touches which part) into one natural sentence of about 10-25 words that starts with the brief
and names exactly the fingers and parts of the contact information. It varies verbs, synonyms and clause
order with a seeded generator, so the same (record, seed) always gives the same sentence.

`dexgys.language` holds the richer generator (approach, grasp type, counts, tips, parts to avoid, tasks,
each stated only when measured on the grasp) and the parser that reads those facts back from any sentence.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from dexgys.data.records import ACTIONS as INTENTS
from dexgys.errors import DexgysError

INTENT_IDS = {v: k for k, v in INTENTS.items()} | {"lift": "0003", "handover": "0004", "hand_over": "0004"}

# Synonyms a sentence may use for each finger; the first is the default.
FINGER_SYNONYMS = {
    "thumb": ["thumb"],
    "index": ["index finger", "forefinger"],
    "middle": ["middle finger"],
    "ring": ["ring finger"],
    "little": ["little finger", "pinky"],
    "palm": ["palm"],
}
_PRESS_PARTS = ("trigger", "button", "pump", "switch", "plunger", "key")
_SUPPORT_PARTS = ("base", "bottom", "foot")


class GuidanceError(DexgysError, RuntimeError):
    """Guidance could not be produced (bad input, or an unreachable language model)."""


def brief_instruction(action_id: str, category: str) -> str:
    """'To use a trigger sprayer' from an OakInk intent id ("0001".."0004") and a category name."""
    if action_id not in INTENTS:
        raise GuidanceError(f"unknown action_id {action_id!r}; expected one of {sorted(INTENTS)}")
    noun = category.replace("_", " ")
    article = "an" if noun[:1].lower() in "aeiou" else "a"
    return f"To {INTENTS[action_id]} {article} {noun}"


def _finger_group(fingers: list[str], all_fingers: list[str], rng: np.random.Generator) -> str:
    if len(fingers) == len(all_fingers) and len(fingers) >= 4 and set(fingers) == set(all_fingers):
        return str(rng.choice(["all your fingers", f"all {_NUMBERS[len(fingers)]} fingers"]))
    words = [str(rng.choice(FINGER_SYNONYMS.get(f, [f]))) for f in fingers]
    if len(words) == 1:
        return f"your {words[0]}"
    # "your middle, ring and little fingers": a shared plural noun reads better than repeating "finger".
    lead = ["thumb"] if words[0] == "thumb" else []
    rest = words[len(lead) :]
    if len(rest) >= 2 and all(w.endswith(" finger") for w in rest):
        heads = lead + [w.removesuffix(" finger") for w in rest]
        return "your " + ", ".join(heads[:-1]) + " and " + heads[-1] + " fingers"
    return "your " + ", ".join(words[:-1]) + " and " + words[-1]


_NUMBERS = {4: "four", 5: "five"}


def _verbs(part_word: str, fingers: list[str], intent: str) -> list[tuple[str, str]]:
    """(imperative, gerund) verbs fitting a part and the fingers on it."""
    if any(k in part_word for k in _PRESS_PARTS) and len(fingers) <= 2:
        return [("press", "pressing"), ("push", "pushing")] + ([("pull", "pulling")] if "trigger" in part_word else [])
    if any(k in part_word for k in _SUPPORT_PARTS):
        return [("support", "supporting"), ("hold", "holding")]
    if set(fingers) <= {"thumb", "index"} and len(fingers) == 2:
        return [("pinch", "pinching"), ("grip", "gripping")]
    if intent == "hand over":
        return [("hold", "holding"), ("grip", "gripping"), ("take", "taking")]
    return [("hold", "holding"), ("grip", "gripping"), ("grasp", "grasping"), ("wrap around", "wrapping around")]


def _clause(
    part_word: str, fingers: list[str], all_fingers: list[str], intent: str, rng: np.random.Generator, gerund: bool
) -> str:
    verbs = [v for v in _verbs(part_word, fingers, intent) if v[0] != intent] or _verbs(part_word, fingers, intent)
    imp, ger = verbs[int(rng.integers(len(verbs)))]
    group = _finger_group(fingers, all_fingers, rng)
    form = int(rng.integers(3))
    if gerund:
        return f"{ger} the {part_word} with {group}"
    if form == 0:
        return f"{imp} the {part_word} with {group}"
    if form == 1:
        return f"use {group} to {imp} the {part_word}"
    place = str(rng.choice(["place", "put", "rest"]))
    return f"{place} {group} on the {part_word}"


def _join(brief: str, clauses: list[str], gerund: bool, rng: np.random.Generator) -> str:
    if len(clauses) == 1:
        body = clauses[0]
    elif len(clauses) == 2:
        glue = " and " if gerund else str(rng.choice([" and ", " while you ", ", then "]))
        body = clauses[0] + glue + clauses[1]
    else:
        body = ", ".join(clauses[:-1]) + " and " + clauses[-1]
    return f"{brief} by {body}." if gerund else f"{brief}, {body}."


@dataclass(frozen=True)
class Guidance:
    """A sentence and the (part, fingers) pairs it names."""

    text: str
    brief: str
    mentions: tuple[tuple[str, tuple[str, ...]], ...]

    @property
    def n_words(self) -> int:
        """Number of words in the sentence."""
        return len(self.text.split())


def record_seed(*keys: object) -> int:
    """A stable 63-bit seed from any keys (same keys -> same seed on every machine)."""
    h = hashlib.sha256("\x1f".join(map(str, keys)).encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def offline_guidance(
    brief: str,
    by_part: dict[str, list[str]],
    all_fingers: list[str],
    part_words: dict[str, str] | None = None,
    seed: int = 0,
    min_words: int = 10,
    max_words: int = 25,
) -> Guidance:
    """A natural sentence starting with `brief` that names exactly the fingers and parts of `by_part`."""
    if not brief:
        raise GuidanceError("empty brief instruction")
    if not by_part:
        raise GuidanceError(f"no contact information to describe for {brief!r}")
    part_words = part_words or {}
    intent = next((v for v in INTENTS.values() if brief.lower().startswith(f"to {v} ")), "use")
    rng = np.random.default_rng(seed)
    # Larger groups first reads naturally ("hold the body with ... and press the trigger with ..." is also
    # fine); the order is part of the variation.
    items = list(by_part.items())
    if rng.random() < 0.5:
        items = sorted(items, key=lambda kv: len(kv[1]))
    candidates = []
    for _ in range(6):
        gerund = bool(rng.random() < 0.3)
        words = {p: part_words.get(p, p.replace("_", " ")) for p, _ in items}
        clauses = [_clause(words[p], f, all_fingers, intent, rng, gerund) for p, f in items]
        text = _join(brief, clauses, gerund, rng)
        candidates.append(text)
        if min_words <= len(text.split()) <= max_words:
            break
    fitting = [c for c in candidates if min_words <= len(c.split()) <= max_words]
    text = fitting[0] if fitting else min(candidates, key=lambda c: abs(len(c.split()) - (min_words + max_words) / 2))
    return Guidance(text, brief, tuple((p, tuple(f)) for p, f in items))
