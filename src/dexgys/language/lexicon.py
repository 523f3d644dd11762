"""Words shared by the sentence generator and the parser: fingers, objects, parts, approach, negation, grasp cues.

One table feeds both sides, so every phrase the generator writes is one the parser reads back. The parser's
tables are wider (synonyms people use that the generator does not write).
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources

from dexgys.config import parse_toml
from dexgys.language.facts import DIGITS

_TOKEN = re.compile(r"[a-z0-9]+(?:['-][a-z0-9]+)*|[.,;:!?]")


def tokenize(text: str) -> list[str]:
    """Lower-case word and punctuation tokens; a possessive 's becomes its own token ("teapot's" -> teapot 's)."""
    out: list[str] = []
    for tok in _TOKEN.findall(text.lower().replace("\u2019", "'")):
        if tok.endswith("'s") and len(tok) > 2:
            out += [tok[:-2], "'s"]
        else:
            out.append(tok)
    return out


# ---------------------------------------------------------------------------------------------- fingers
# Words the generator writes for each finger (the parser reads these and more).
FINGER_WORDS = {
    "thumb": ("thumb",),
    "index": ("index finger", "forefinger", "pointer finger"),
    "middle": ("middle finger",),
    "ring": ("ring finger",),
    "little": ("little finger", "pinky"),
    "palm": ("palm",),
}
# Heads that share a plural noun ("your index and middle fingers"); the generator writes the first of each.
FINGER_HEADS = {
    "index": "index",
    "pointer": "index",
    "first": "index",
    "middle": "middle",
    "ring": "ring",
    "little": "little",
    "small": "little",
}
GEN_HEADS = {"index": ("index", "pointer"), "middle": ("middle",), "ring": ("ring",), "little": ("little",)}
NUMBER_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}
FOUR_FINGERS = ("index", "middle", "ring", "little")  # "your four fingers": everything but the thumb


def complement(named: tuple[str, ...]) -> tuple[str, ...]:
    """The fingers proper not in `named` ("your other fingers")."""
    return tuple(f for f in DIGITS if f not in named)


# ---------------------------------------------------------------------------------------------- objects
# (noun, plural?) per category; the first is the default. Plural nouns take "them" and no "a".
CATEGORY_NOUNS: dict[str, tuple[tuple[str, bool], ...]] = {
    "mug": (("mug", False), ("coffee mug", False)),
    "cup": (("cup", False),),
    "bottle": (("bottle", False), ("water bottle", False)),
    "lotion_pump": (("lotion pump", False), ("lotion bottle", False), ("pump bottle", False)),
    "trigger_sprayer": (("trigger sprayer", False), ("spray bottle", False)),
    "wineglass": (("wine glass", False), ("wineglass", False)),
    "bowl": (("bowl", False),),
    "teapot": (("teapot", False),),
    "fryingpan": (("frying pan", False), ("skillet", False)),
    "knife": (("knife", False), ("kitchen knife", False)),
    "hammer": (("hammer", False),),
    "screwdriver": (("screwdriver", False),),
    "pincer": (("pincer", False), ("pair of pincers", False), ("pliers", True)),
    "scissors": (("scissors", True), ("pair of scissors", False)),
    "power_drill": (("power drill", False), ("drill", False)),
    "game_controller": (("game controller", False), ("controller", False), ("gamepad", False)),
    "flashlight": (("flashlight", False), ("torch", False)),
    "headphones": (("headphones", True), ("pair of headphones", False), ("headset", False)),
}
# Nouns only the parser knows (people's words for the objects), masked so they are not read as parts.
EXTRA_NOUNS = (
    "glass",
    "sprayer",
    "pincers",
    "tea pot",
    "pot",
    "pan",
    "object",
    "item",
    "thing",
    "tool",
    "soap dispenser",
    "dispenser",
    "spray can",
    "pair",
)


def category_nouns(category: str) -> tuple[tuple[str, bool], ...]:
    """(noun, plural) choices for a category; unknown categories read their name (underscores -> spaces)."""
    return CATEGORY_NOUNS.get(category, ((category.replace("_", " "), False),))


@lru_cache(maxsize=1)
def category_parts() -> dict[str, dict[str, str]]:
    """Category -> {part name: human wording}, from the procedural objects' ranges.toml."""
    text = resources.files("dexgys").joinpath("objects", "ranges.toml").read_text()
    table = parse_toml(text, "dexgys/objects/ranges.toml")
    return {c: {str(k): str(v) for k, v in spec.get("parts", {}).items()} for c, spec in table.items()}


# ---------------------------------------------------------------------------------------------- parts
# Synonyms the generator may write (besides the part's own wording), per part name.
GEN_PART_SYNONYMS: dict[str, tuple[str, ...]] = {
    "cap": ("lid",),
    "rim": ("lip",),
    "base": ("foot",),
    "pump_head": ("pump",),
    "nozzle": ("spout",),
    "head": ("head",),
    "jaw": ("jaws",),
    "pivot": ("hinge",),
    "battery": ("battery pack",),
    "dpad": ("directional pad",),
    "joystick": ("thumbstick",),
    "tail_cap": ("end cap",),
    "headband": ("band",),
    "ear_cup": ("earcup",),
    "cushion": ("ear pad",),
}
# Further synonyms only the parser reads.
PARSE_PART_SYNONYMS: dict[str, tuple[str, ...]] = {
    "handle": ("grip", "handgrip"),
    "body": ("main body",),
    "lid": ("cap", "cover"),
    "rim": ("brim",),
    "base": ("bottom", "foot"),
    "collar": ("neck",),
    "neck": ("collar",),
    "pump_head": ("head", "pump top"),
    "nozzle": ("spout",),
    "spout": ("nozzle",),
    "head": ("spray head", "sprayer head"),
    "grip": ("handle",),
    "button": ("switch", "power button"),
    "dpad": ("dpad", "d pad", "cross pad"),
    "joystick": ("stick", "analog stick"),
    "tail_cap": ("tail", "cap", "back cap"),
    "headband": ("head band", "band", "strap"),
    "ear_cup": ("ear piece", "earpiece"),
    "cushion": ("pad", "padding", "ear cushion"),
    "pivot": ("hinge",),
    "battery": ("battery pack",),
    "blade": ("cutting edge",),
    "trigger": ("trigger button",),
}
# Part words that are also common verbs or grasp nouns ("grip the ...", "a power grip"): a part only after a
# determiner ("the grip", "its grip").
_VERB_LIKE = ("grip", "stick", "switch", "band", "pad", "foot", "bottom", "tail", "cover", "head")
# (also after a possessive or an object noun: "the teapot's lid", "the hammer head")
DETERMINERS = frozenset({"the", "its", "their", "this", "that", "his", "her", "each", "either", "both"})


def _plural(phrase: str) -> str:
    head, _, last = phrase.rpartition(" ")
    if last.endswith(("s", "x", "ch", "sh")):
        plural = last + "es"
    elif last.endswith("y") and last[-2:-1] not in "aeiou":
        plural = last[:-1] + "ies"
    else:
        plural = last + "s"
    return f"{head} {plural}".strip()


DETERMINER_ONLY = frozenset(_VERB_LIKE) | frozenset(_plural(w) for w in _VERB_LIKE) | {"feet"}


def part_phrases(
    part_names: tuple[str, ...], labels: dict[str, str] | None = None, generated_only: bool = False
) -> dict[str, str]:
    """Phrase -> part for an object's parts: own wordings first, then synonyms that name no other part.

    A synonym two parts share is dropped (it would be ambiguous); each phrase also matches its plural.
    `generated_only` restricts synonyms to those the generator writes.
    """
    labels = labels or {}
    own: dict[str, str] = {}
    for p in part_names:
        for phrase in (p.replace("_", " "), labels.get(p, "").lower()):
            if phrase:
                own.setdefault(phrase, p)
    tables = (GEN_PART_SYNONYMS,) if generated_only else (GEN_PART_SYNONYMS, PARSE_PART_SYNONYMS)
    claims: dict[str, set[str]] = {}
    for p in part_names:
        for table in tables:
            for phrase in table.get(p, ()):
                if phrase not in own:
                    claims.setdefault(phrase, set()).add(p)
    out = dict(own)
    out.update({ph: next(iter(ps)) for ph, ps in claims.items() if len(ps) == 1})
    for phrase, p in list(out.items()):
        out.setdefault(_plural(phrase), p)
    return out


def part_wordings(part: str, part_names: tuple[str, ...], labels: dict[str, str]) -> tuple[str, ...]:
    """The wordings the generator may use for a part: its label first, then synonyms resolving to it alone."""
    phrases = part_phrases(part_names, labels, generated_only=True)
    first = labels.get(part) or part.replace("_", " ")
    alts = [s for s in GEN_PART_SYNONYMS.get(part, ()) if phrases.get(s) == part and s != first]
    return (first, *alts)


# ---------------------------------------------------------------------------------------------- approach
# What the parser reads as an approach direction (the palm facing down means the hand comes from above).
APPROACH_PHRASES: dict[str, str] = {}
for _d, _words in {
    "above": (
        "from above",
        "from the top",
        "from overhead",
        "overhead",
        "from on top",
        "top-down",
        "top down",
        "down onto",
        "down on top of",
        "from up top",
        "from directly above",
        "palm facing down",
        "palm facing downward",
        "palm facing downwards",
        "palm down",
        "palm-down",
        "palm pointing down",
        "palm turned down",
        "palms facing down",
        "palm facing the table",
    ),
    "below": (
        "from below",
        "from underneath",
        "from beneath",
        "from the bottom",
        "from under",
        "bottom-up",
        "from directly below",
        "palm facing up",
        "palm facing upward",
        "palm facing upwards",
        "palm up",
        "palm-up",
        "palm turned up",
        "palm pointing up",
        "palms facing up",
        "up from under",
    ),
    "side": (
        "from the side",
        "from one side",
        "from its side",
        "from either side",
        "from a side",
        "sideways",
        "side-on",
        "from the left",
        "from the right",
        "from the left side",
        "from the right side",
        "from the front",
        "from the back",
        "palm facing sideways",
        "from the sides",
    ),
}.items():
    for _w in _words:
        APPROACH_PHRASES[_w] = _d

# ---------------------------------------------------------------------------------------------- negation
# Markers after which the named parts are to be kept free ("without touching the blade").
NEGATION_MARKERS = (
    "away from",
    "without",
    "without touching",
    "without contacting",
    "avoid",
    "avoids",
    "avoiding",
    "avoid touching",
    "not",
    "don't",
    "dont",
    "do not",
    "never",
    "clear of",
    "rather than",
    "instead of",
    "off",
    "off of",
)
# Markers that also negate a finger group just before them ("keep your thumb away from the spout").
BACKWARD_MARKERS = frozenset({"away from", "off", "off of", "clear of"})
# Verbs that turn not/don't/never into a finger's negation ("your thumb should not touch the spout").
NEGATED_VERBS = frozenset({"touch", "touches", "touching", "contact", "go", "rest", "come", "be", "grab", "hold"})

# ---------------------------------------------------------------------------------------------- grasp cues
PRESS_VERBS = frozenset(
    {
        "press",
        "presses",
        "pressing",
        "pressed",
        "push",
        "pushes",
        "pushing",
        "pull",
        "pulls",
        "pulling",
        "squeeze",
        "squeezes",
        "squeezing",
        "depress",
        "depresses",
        "depressing",
        "click",
        "clicks",
        "clicking",
    }
)


def reads_as_press(fingers: tuple[str, ...]) -> bool:
    """Whether a press verb on these fingers reads as an index-finger press (index without the thumb)."""
    return "index" in fingers and "thumb" not in fingers


# Grasp-type cue words, in the order the parser prefers them when a sentence has several (an index press
# inside a wrap is a press; a pinch against the side of the index finger is a lateral pinch).
GRASP_CUES: tuple[tuple[str, re.Pattern[str]], ...] = (
    (
        "lateral_pinch",
        re.compile(
            r"\b(lateral|key|side) (pinch|grip|grasp)\b|\bside of (your|the) "
            r"(index finger|forefinger|pointer finger|first finger|index)\b"
        ),
    ),
    ("hook", re.compile(r"\bhook(s|ed|ing)?\b|\bhang(s|ing)?\b")),
    ("tripod", re.compile(r"\btripod\b|\bpen(cil)?\b|\bpen-like\b")),
    ("precision_pinch", re.compile(r"\bpinch(es|ed|ing)?\b|\bprecision (grip|grasp)\b")),
    ("power_wrap", re.compile(r"\bwrap(s|ped|ping)?\b|\bpower (grip|grasp)\b|\bfists?\b|\bwhole-hand grip\b")),
)
GRASP_PRIORITY = ("lateral_pinch", "index_press", "hook", "tripod", "precision_pinch", "power_wrap")
