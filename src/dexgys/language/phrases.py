"""Phrase tables of the grounded generator: verbs, prepositions, approach, grasp, count, tip and avoid wordings.

Every phrase here is neutral unless its table says what it states: a neutral verb never carries a grasp cue
(pinch, wrap, hook, press ...), and an approach, count or grasp phrase is written only when that fact is stated.
"""

from __future__ import annotations

# Intent verb phrases: (with a noun, with a pronoun); "{o}" is the object.
INTENT_VPS: dict[str, tuple[tuple[str, str], ...]] = {
    "0001": (("use {o}", "use {o}"),),
    "0002": (("hold {o}", "hold {o}"), ("hold onto {o}", "hold onto {o}")),
    "0003": (
        ("lift up {o}", "lift {o} up"),
        ("pick up {o}", "pick {o} up"),
        ("lift {o}", "lift {o}"),
        ("raise {o}", "raise {o}"),
    ),
    "0004": (("hand over {o}", "hand {o} over"), ("pass {o}", "pass {o}")),
}
GRAB_VERBS = ("grab", "take", "hold", "grip", "grasp")  # "Grab the knife by its handle ... to use it."

# Neutral contact verbs: (imperative, gerund).
WITH_VERBS = (
    ("hold", "holding"),
    ("grip", "gripping"),
    ("grasp", "grasping"),
    ("grab", "grabbing"),
    ("take hold of", "taking hold of"),
    ("hold onto", "holding onto"),
    ("clasp", "clasping"),
    ("secure", "securing"),
    ("touch", "touching"),
    ("steady", "steadying"),
)
SUPPORT_VERBS = (("support", "supporting"), ("steady", "steadying"), ("hold", "holding"), ("cradle", "cradling"))
PLACE_VERBS = (
    ("place", "placing"),
    ("put", "putting"),
    ("rest", "resting"),
    ("set", "setting"),
    ("position", "positioning"),
    ("keep", "keeping"),
    ("lay", "laying"),
)
# Subject forms: (singular, plural) verb + preposition, or verb + direct object.
SUBJECT_PREP_VERBS = (
    ("rests", "rest"),
    ("goes", "go"),
    ("sits", "sit"),
    ("stays", "stay"),
    ("should rest", "should rest"),
    ("should go", "should go"),
    ("should be", "should be"),
)
SUBJECT_DIRECT_VERBS = (("touches", "touch"), ("holds", "hold"), ("grips", "grip"), ("steadies", "steady"))
WP_PARTICIPLES = ("", "resting ", "placed ")  # "with your thumb (resting) on the lid"

# Prepositions for a contact, by the kind of part (each asserts contact with that part).
_SUPPORT_KINDS = ("base", "foot", "bottom")
_LONG_KINDS = ("handle", "grip", "shaft", "stem", "neck", "collar", "headband", "band")
_BULK_KINDS = ("body", "bowl", "battery", "pan", "bottle")
_EDGE_KINDS = ("rim", "lip", "blade")
PRESS_KINDS = ("trigger", "button", "pump", "switch", "key", "plunger", "dpad", "d-pad", "joystick")
LOOP_HANDLES = ("mug", "teapot", "scissors", "cup")  # handles with a hole a finger goes through


def part_kind(part: str, word: str) -> str:
    """A coarse kind of part from its name and wording (chooses verbs and prepositions)."""
    name = f"{part} {word}"
    for kinds, kind in (
        (_SUPPORT_KINDS, "support"),
        (PRESS_KINDS, "press"),
        (_LONG_KINDS, "long"),
        (_EDGE_KINDS, "edge"),
        (_BULK_KINDS, "bulk"),
    ):
        if any(k in name for k in kinds):
            return kind
    return "small"


def contact_preps(kind: str, n_digits: int) -> tuple[str, ...]:
    """Prepositions that place fingers on a part of this kind ("around" needs two or more fingers)."""
    around = ("around",) if n_digits >= 2 else ()
    return {
        "support": ("on", "at", "under"),
        "edge": ("on", "along", "against"),
        "long": ("on", "along") + around,
        "bulk": ("on", "against") + around,
        "press": ("on", "against"),
    }.get(kind, ("on", "against"))


# Press verbs per pressed part: (imperative, gerund, third person singular).
PRESS_VERB_TABLE = {
    "trigger": (("pull", "pulling", "pulls"), ("squeeze", "squeezing", "squeezes"), ("press", "pressing", "presses")),
    "pump": (
        ("press down on", "pressing down on", "presses down on"),
        ("push down on", "pushing down on", "pushes down on"),
        ("press", "pressing", "presses"),
    ),
    "default": (("press", "pressing", "presses"), ("push", "pushing", "pushes"), ("click", "clicking", "clicks")),
}


def press_verbs(part: str, word: str) -> tuple[tuple[str, str, str], ...]:
    """Press verbs that fit a pressed part (a trigger is pulled, a pump head pressed down on)."""
    name = f"{part} {word}"
    if "trigger" in name:
        return PRESS_VERB_TABLE["trigger"]
    if "pump" in name:
        return PRESS_VERB_TABLE["pump"]
    return PRESS_VERB_TABLE["default"]


# Grip nouns ("in a power grip"); None is the neutral grip a count may qualify ("in a three-finger grip").
GRIP_NOUNS: dict[str | None, tuple[str, ...]] = {
    None: ("grip", "grasp", "hold"),
    "precision_pinch": ("precision pinch", "pinch grip", "pinch"),
    "power_wrap": ("power grip", "power grasp"),
    "hook": ("hook grip", "hook grasp"),
    "tripod": ("tripod grip", "tripod grasp"),
    "lateral_pinch": ("key grip", "lateral pinch", "side pinch", "key pinch"),
}
# Sentence-level grasp adverbials ({it} is the object pronoun); the index press has none: it must be a verb.
GRASP_ADVERBS: dict[str, tuple[str, ...]] = {
    "precision_pinch": ("using a precision pinch", "with a pinch grip", "in a precision pinch", "with a gentle pinch"),
    "power_wrap": (
        "using a power grip",
        "with a firm power grasp",
        "in a power grip",
        "gripping {it} firmly in your fist",
    ),
    "hook": ("with a hook grip", "in a hook grasp", "letting {it} hang from your fingers"),
    "tripod": ("with a tripod grip", "in a tripod grasp", "as if holding a pen", "the way you would hold a pen"),
    "lateral_pinch": ("in a key grip", "using a lateral pinch", "with a side pinch", "with a key pinch"),
}

# Approach wordings per direction and slot.
APPROACH_INLINE = {
    "above": (" from above", " from the top", " from overhead"),
    "below": (" from below", " from underneath", " from beneath"),
    "side": (" from the side", " from one side", " sideways"),
}
APPROACH_ADVERBS = {
    "above": (
        "coming from above",
        "approaching from the top",
        "reaching down from above",
        "with your palm facing down",
        "coming down from overhead",
        "from above",
    ),
    "below": (
        "coming from below",
        "approaching from underneath",
        "reaching up from below",
        "with your palm facing up",
        "from underneath",
        "from below",
    ),
    "side": (
        "coming from the side",
        "approaching from one side",
        "reaching in from the side",
        "moving in sideways",
        "from the side",
    ),
}
# Separate clauses: (imperative, gerund); {o} is the object.
APPROACH_CLAUSES = {
    "above": (
        ("approach {o} from above", "approaching {o} from above"),
        ("reach down onto {o}", "reaching down onto {o}"),
        ("bring your hand down onto {o}", "bringing your hand down onto {o}"),
        ("come at {o} from the top", "coming at {o} from the top"),
    ),
    "below": (
        ("approach {o} from below", "approaching {o} from below"),
        ("come at {o} from underneath", "coming at {o} from underneath"),
        ("reach for {o} from beneath", "reaching for {o} from beneath"),
    ),
    "side": (
        ("approach {o} from the side", "approaching {o} from the side"),
        ("come at {o} sideways", "coming at {o} sideways"),
        ("reach for {o} from one side", "reaching for {o} from one side"),
    ),
}

# Count adverbials; {n} is the number word.
COUNT_ADVERBS = (
    "using {n} fingers",
    "with {n} fingers",
    "using only {n} fingers",
    "with just {n} fingers",
    "with {n} fingers in total",
)
ONE_FINGER_ADVERBS = ("using just one finger", "with a single finger", "using one finger")
ONLY_WORDS = ("only", "just")

# Sentence-level tip adverbials (every named finger touches with its tip).
TIP_ADVERBS = (
    "with your fingertips",
    "using your fingertips",
    "using only your fingertips",
    "with the tips of your fingers",
    "with just your fingertips",
)

# Avoid wordings; {a} is the avoided part(s). Forms joined by "or" are marked with a trailing "|or".
AVOID_ADVERBS = (
    "without touching {a}|or",
    "keeping your fingers away from {a}",
    "staying clear of {a}",
    "avoiding {a}",
    "keeping clear of {a}",
    "without contacting {a}|or",
)
AVOID_CLAUSES = ("keep your fingers away from {a}", "avoid touching {a}|or", "stay clear of {a}", "avoid {a}")
AVOID_BARE_CLAUSES = ("don't touch {a}|or", "do not touch {a}|or")  # bare imperative bodies only
AVOID_AFTER_PART = (" rather than {a}", " instead of {a}", ", not {a}", " and not {a}|or", ", but not {a}|or")

# Frames: lead-ins before an imperative body and tails after it; {vp} is an intent or task verb phrase.
LEADS = ("To {vp}", "If you want to {vp}", "When you {vp}", "In order to {vp}")
WRAPPERS = ("", "", "please ", "you should ", "I want you to ", "try to ")
TAILS = ("to {vp}", "in order to {vp}", "so you can {vp}", "so that you can {vp}", "when you {vp}")
TAIL_WRAPPERS = ("", "", "please ", "I want you to ", "you should ", "try to ", "could you ")
NEED_FRAMES = (
    "I need to {vp}, so please {body}",
    "I need to {vp}; please {body}",
    "Help me {vp}: {body}",
    "I'd like to {vp}, so {body}",
)
IMP_JOINERS = (" and ", ", then ", " while you ", ", and ")
GER_JOINERS = (" and ", ", ")
SUBJ_JOINERS = (" while ", ", while ", "; ")
