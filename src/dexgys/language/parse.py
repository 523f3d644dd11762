"""Reading grasp facts back out of any English guidance sentence (generated or written by a person).

`parse_guidance(text, part_names)` finds which fingers the sentence puts on which part, the approach
direction, the grasp type, the parts to keep free, a finger count and fingertip contact. It works on word
tokens: first it marks phrases (approach, fingers, parts, object nouns, negation), then it splits clauses and
attaches each finger group to the part its clause links it to ("press the trigger WITH your index finger",
"place your thumb ON the lid", "use your fingers TO hold the body").
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from dexgys.language.facts import DIGITS, finger_order
from dexgys.language.lexicon import (
    APPROACH_PHRASES,
    BACKWARD_MARKERS,
    CATEGORY_NOUNS,
    DETERMINER_ONLY,
    DETERMINERS,
    EXTRA_NOUNS,
    FINGER_HEADS,
    FOUR_FINGERS,
    GRASP_CUES,
    GRASP_PRIORITY,
    NEGATED_VERBS,
    NEGATION_MARKERS,
    PRESS_VERBS,
    category_parts,
    complement,
    part_phrases,
    reads_as_press,
    tokenize,
)


@dataclass(frozen=True)
class ParsedGuidance:
    """What a sentence asks for.

    `mentions`: (part, fingers) contacts in the order the parts appear; `fingers`: every finger asked to touch
    the object (also where no part is named); `parts`: parts named as places to grasp or touch; `avoid`: parts to
    keep free; `approach`: above/below/side; `grasp_type`; `finger_count`: fingers proper the grasp uses;
    `tips`: fingers asked to touch with their tips. Anything not said is empty or None.
    """

    mentions: tuple[tuple[str, tuple[str, ...]], ...]
    fingers: tuple[str, ...]
    parts: tuple[str, ...]
    avoid: tuple[str, ...]
    approach: str | None
    grasp_type: str | None
    finger_count: int | None
    tips: tuple[str, ...]

    @property
    def contacts(self) -> dict[str, tuple[str, ...]]:
        """Part -> fingers asked to touch it."""
        return dict(self.mentions)


# Finger phrases: token tuple -> (fingers, tip, other). "four/five fingers" count as a group only after
# your/all/the (else they are a count: "with four fingers").
_FIVE = DIGITS
_FINGER_PHRASES: dict[tuple[str, ...], tuple[tuple[str, ...], bool, bool]] = {}
for _words, _value in {
    ("whole hand", "entire hand", "full hand"): (("palm", *_FIVE), False, False),
    (
        "all five fingers",
        "all your fingers",
        "all of your fingers",
        "all fingers",
        "every finger",
        "all five digits",
        "all the fingers",
    ): (_FIVE, False, False),
    ("all four fingers",): (FOUR_FINGERS, False, False),
    (
        "other fingers",
        "remaining fingers",
        "rest of your fingers",
        "rest of the fingers",
        "other three fingers",
        "other two fingers",
        "other four fingers",
        "others",
    ): ((), False, True),
    ("thumb", "thumbs"): (("thumb",), False, False),
    ("thumb tip", "thumbtip", "thumb's tip"): (("thumb",), True, False),
    ("palm", "palms"): (("palm",), False, False),
    ("pinky", "pinkie", "pinky finger", "pinkie finger"): (("little",), False, False),
    ("pinky tip", "pinky fingertip"): (("little",), True, False),
    ("forefinger", "forefingers"): (("index",), False, False),
    ("forefingertip", "forefinger tip"): (("index",), True, False),
}.items():
    for _w in _words:
        _FINGER_PHRASES[tuple(_w.split())] = _value
_COUNTED = {("four", "fingers"): FOUR_FINGERS, ("five", "fingers"): _FIVE}
_GROUP_LEADERS = frozenset({"your", "all", "the", "my"})
_FINGER_NOUNS = frozenset({"finger", "fingers", "fingertip", "fingertips"})
_GENERIC_TIPS = {("fingertips",), ("fingertip",), ("finger", "tips"), ("finger", "tip")}
_CONNECTORS = frozenset({",", "and", "or", "&", "plus", "your", "the", "both", "my"})
_BARE_HEADS = frozenset({"index", "middle", "ring", "little", "pointer"})

_PUNCT = frozenset({".", ",", ";", ":", "!", "?"})
_BOUND_WORDS = frozenset(
    {"while", "whilst", "then", "as", "but", "so", "whereas", "before", "after", "once", "when", "if"}
)
_PREPS = frozenset(
    {
        "on",
        "onto",
        "against",
        "at",
        "around",
        "round",
        "through",
        "along",
        "over",
        "under",
        "underneath",
        "beneath",
        "below",
        "across",
        "inside",
        "into",
        "in",
        "behind",
        "beside",
        "near",
        "by",
        "about",
        "upon",
        "alongside",
        "atop",
        "of",
    }
)
_RIGHT_FILLER = frozenset(
    {
        "firmly",
        "gently",
        "lightly",
        "tightly",
        "securely",
        "loosely",
        "together",
        "flat",
        "both",
        "all",
        "should",
        "must",
        "can",
        "will",
        "go",
        "goes",
        "rest",
        "rests",
        "sit",
        "sits",
        "stay",
        "stays",
        "be",
        "is",
        "are",
        "placed",
        "resting",
        "sitting",
        "positioned",
        "hooked",
        "wrapped",
        "curled",
        "curl",
        "curls",
        "lie",
        "lies",
        "lying",
        "pressed",
        "also",
        "just",
        "only",
        "to",
        "down",
        "up",
        "remain",
        "remains",
        "wrap",
        "wraps",
        "hook",
        "hooks",
        "come",
        "comes",
        "firm",
        "directly",
        "right",
    }
)
_DIRECT_VERBS = (
    frozenset(
        {
            "touch",
            "touches",
            "touching",
            "hold",
            "holds",
            "holding",
            "grip",
            "grips",
            "gripping",
            "grasp",
            "grasps",
            "grasping",
            "support",
            "supports",
            "supporting",
            "steady",
            "steadies",
            "steadying",
            "pinch",
            "pinches",
            "pinching",
            "contact",
            "contacts",
            "contacting",
            "cradle",
            "cradles",
            "clasp",
            "clasps",
            "grab",
            "grabs",
            "secure",
            "secures",
            "take",
            "takes",
            "tap",
            "taps",
        }
    )
    | PRESS_VERBS
)
_LEFT_FILLER = frozenset(
    {
        "your",
        "the",
        "of",
        "tips",
        "tip",
        "only",
        "just",
        "both",
        "all",
        "firmly",
        "gently",
        "lightly",
        "tightly",
        "securely",
        "my",
    }
)
_LEFT_MARKERS = frozenset({"with", "using", "between", "from", "via", "in", "by"})
_NEG_SKIP_FREE = frozenset({"the", "its", "their", "any", "either", "of", "your"})
_NEG_LIST = frozenset({"and", "or", "nor", "the", "its", "their", "either", "any", ","})
_BACK_SKIP = frozenset(
    {
        "keep",
        "keeping",
        "kept",
        "stay",
        "staying",
        "should",
        "must",
        "always",
        "well",
        "far",
        "safely",
        "is",
        "are",
        "be",
        "remain",
        "remains",
        "remaining",
    }
)
_NOT_MARKERS = frozenset({"not", "don't", "dont", "do not", "never"})
_ONLY_WORDS = frozenset({"only", "just", "solely"})
_NUMBERS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "single": 1, "1": 1, "2": 2, "3": 3, "4": 4, "5": 5}
_COUNT_BLOCKERS = frozenset({"all", "your", "the", "other", "remaining", "these", "those", "my", "his", "her"})
_HYPHEN_COUNT = re.compile(r"^(one|two|three|four|five|[1-5])-finger(s|ed)?$")


@dataclass
class _Item:
    kind: str  # GROUP, TIPS, PART, CAT, APPROACH, NEG, BOUND, WORD
    start: int
    end: int
    text: str
    fingers: tuple[str, ...] = ()
    tipped: tuple[str, ...] = ()  # fingers of this group said to touch with their tips
    other: bool = False
    value: str | None = None  # part name, approach direction or negation marker
    negated: bool = False
    avoided: bool = False
    demoted: bool = False
    part: str | None = None  # the part a group is attached to


@dataclass
class _Atom:
    start: int
    end: int
    fingers: tuple[str, ...]
    tip: str | None = None  # None, "atom", "forward" (tips of ...), "back" (... fingertips)
    other: bool = False


def _phrase_at(tokens: list[str], i: int, table: Mapping[tuple[str, ...], object], longest: int):
    """The longest phrase of `table` starting at token i, as (length, value), or None."""
    for n in range(min(longest, len(tokens) - i), 0, -1):
        key = tuple(tokens[i : i + n])
        if key in table:
            return n, table[key]
    return None


def _finger_atom(tokens: list[str], i: int) -> _Atom | None:
    """A finger phrase starting at token i ("index finger", "index and middle fingertips", "thumb tip")."""
    hit = _phrase_at(tokens, i, _FINGER_PHRASES, 5)
    if hit:
        n, (fingers, tip, other) = hit
        return _Atom(i, i + n, fingers, "atom" if tip else None, other)
    key = tuple(tokens[i : i + 2])
    if key in _COUNTED and i > 0 and tokens[i - 1] in _GROUP_LEADERS:
        return _Atom(i, i + 2, _COUNTED[key])
    if tokens[i] in FINGER_HEADS:
        j, heads = i, []
        while j < len(tokens) and (tokens[j] in FINGER_HEADS or tokens[j] in {",", "and", "or", "&"}):
            if tokens[j] in FINGER_HEADS:
                heads.append(FINGER_HEADS[tokens[j]])
            j += 1
        if j < len(tokens) and tokens[j] in _FINGER_NOUNS and heads and tokens[j - 1] in FINGER_HEADS:
            tip = {"fingertip": "atom", "fingertips": "back"}.get(tokens[j])
            return _Atom(i, j + 1, finger_order(heads), tip)
    return None


def _finger_atoms(tokens: list[str], claimed: list[bool]) -> list[_Atom]:
    atoms: list[_Atom] = []
    i = 0
    while i < len(tokens):
        if claimed[i]:
            i += 1
            continue
        # "the tips of your thumb and index finger": the tip marker belongs to the group after it.
        if tokens[i] in ("tip", "tips") and i + 1 < len(tokens) and tokens[i + 1] == "of":
            j = i + 2
            while j < len(tokens) and tokens[j] in ("your", "the", "both", "each", "my"):
                j += 1
            atom = _finger_atom(tokens, j) if j < len(tokens) else None
            if atom is not None:
                atom.start, atom.tip = i, "forward"
                atoms.append(atom)
                i = atom.end
                continue
            if j < len(tokens) and tokens[j] in ("finger", "fingers"):
                atoms.append(_Atom(i, j + 1, (), "generic"))
                i = j + 1
                continue
        generic = _phrase_at(tokens, i, {k: True for k in _GENERIC_TIPS}, 2)
        atom = _finger_atom(tokens, i)
        if atom is None and generic:
            atoms.append(_Atom(i, i + generic[0], (), "generic"))
            i += generic[0]
            continue
        if atom is not None:
            atoms.append(atom)
            i = atom.end
            continue
        i += 1
    # People write "thumb and index" without "finger": a bare head next to a finger (only connectors between).
    for _ in range(2):
        taken = {k for a in atoms for k in range(a.start, a.end)}
        for i, tok in enumerate(tokens):
            if tok not in _BARE_HEADS or i in taken or claimed[i]:
                continue
            for step in (-1, 1):
                j = i + step
                while 0 <= j < len(tokens) and tokens[j] in {",", "and", "or", "&"} and j not in taken:
                    j += step
                if j != i + step and 0 <= j < len(tokens) and any(a.start <= j < a.end and a.fingers for a in atoms):
                    atoms.append(_Atom(i, i + 1, (FINGER_HEADS[tok],)))
                    taken.add(i)
                    break
        atoms.sort(key=lambda a: a.start)
    return atoms


def _noun_table(phrases: Mapping[str, str]) -> dict[tuple[str, ...], tuple[str, str | None]]:
    """Token phrases -> ("PART", part) or ("CAT", None); a part wording wins over an object noun."""
    table: dict[tuple[str, ...], tuple[str, str | None]] = {}
    nouns = [n for ns in CATEGORY_NOUNS.values() for n, _ in ns] + list(EXTRA_NOUNS)
    nouns += [c.replace("_", "") for c in CATEGORY_NOUNS] + [c.replace("_", " ") for c in CATEGORY_NOUNS]
    for n in nouns:
        table[tuple(n.split())] = ("CAT", None)
    for phrase, part in phrases.items():
        table[tuple(tokenize(phrase))] = ("PART", part)
    return table


def _mark(tokens: list[str], phrases: Mapping[str, str]) -> list[_Item]:
    """Tokens -> items: approach, finger groups, parts, object nouns, negation markers, boundaries, words."""
    n = len(tokens)
    claimed = [False] * n
    spans: list[_Item] = []
    approach = {tuple(k.split()): v for k, v in APPROACH_PHRASES.items()}
    i = 0
    while i < n:
        hit = _phrase_at(tokens, i, approach, 5)
        if hit:
            spans.append(_Item("APPROACH", i, i + hit[0], " ".join(tokens[i : i + hit[0]]), value=hit[1]))
            claimed[i : i + hit[0]] = [True] * hit[0]
            i += hit[0]
        else:
            i += 1
    for a in _finger_atoms(tokens, claimed):
        kind = "TIPS" if a.tip == "generic" else "GROUP"
        tipped = a.fingers if a.tip in ("atom", "forward", "back") else ()
        item = _Item(kind, a.start, a.end, " ".join(tokens[a.start : a.end]), a.fingers, tipped, a.other, value=a.tip)
        spans.append(item)
        claimed[a.start : a.end] = [True] * (a.end - a.start)
    nouns = _noun_table(phrases)
    longest = max((len(k) for k in nouns), default=1)
    negs = {tuple(m.split()): m for m in NEGATION_MARKERS}
    i = 0
    while i < n:
        if claimed[i]:
            i += 1
            continue
        hit = _phrase_at(tokens, i, nouns, longest)
        if hit and hit[1][0] == "PART" and hit[0] == 1 and tokens[i] in DETERMINER_ONLY:
            prev_cat = any(s.kind == "CAT" and s.end == i for s in spans)
            if not (i > 0 and (tokens[i - 1] in DETERMINERS or tokens[i - 1] == "'s" or prev_cat)):
                hit = None  # "grip the handle", "a power grip": a verb or a grasp noun, not the part
        if hit and not any(claimed[i : i + hit[0]]):
            kind, part = hit[1]
            spans.append(_Item(kind, i, i + hit[0], " ".join(tokens[i : i + hit[0]]), value=part))
            claimed[i : i + hit[0]] = [True] * hit[0]
            i += hit[0]
            continue
        neg = _phrase_at(tokens, i, negs, 3)
        if neg and not any(claimed[i : i + neg[0]]):
            spans.append(_Item("NEG", i, i + neg[0], " ".join(tokens[i : i + neg[0]]), value=neg[1]))
            claimed[i : i + neg[0]] = [True] * neg[0]
            i += neg[0]
            continue
        i += 1
    for i, tok in enumerate(tokens):
        if not claimed[i]:
            kind = "BOUND" if tok in _PUNCT or tok in _BOUND_WORDS else "WORD"
            spans.append(_Item(kind, i, i + 1, tok))
    spans.sort(key=lambda s: s.start)
    return _merge_groups(spans)


def _merge_groups(items: list[_Item]) -> list[_Item]:
    """Finger phrases joined only by connectors form one group ("your thumb, index finger and your palm")."""
    out: list[_Item] = []
    last = -1  # index in `out` of the last group
    for it in items:
        if (
            it.kind == "GROUP"
            and not it.other
            and last >= 0
            and not out[last].other
            and all(o.kind in ("WORD", "BOUND") and o.text in _CONNECTORS for o in out[last + 1 :])
        ):
            g = out[last]
            del out[last + 1 :]
            tipped = set(g.tipped) | set(it.tipped)
            if g.value == "forward":  # "the tips of your thumb and index finger"
                tipped |= set(it.fingers)
            if it.value == "back":  # "your thumb and index fingertips"
                tipped |= set(g.fingers)
            g.fingers = finger_order((*g.fingers, *it.fingers))
            g.tipped = finger_order(tipped)
            g.end, g.text = it.end, f"{g.text} {it.text}"
            g.value = "forward" if g.value == "forward" else it.value
            continue
        out.append(it)
        if it.kind == "GROUP":
            last = len(out) - 1
    return out


def _resolve_negation(items: list[_Item]) -> None:
    """Parts after a negation marker are avoided; finger groups inside its scope, or just before
    'away from' / 'should not touch', are not contacts."""
    for k, it in enumerate(items):
        if it.kind != "NEG":
            continue
        j, skipped = k + 1, 0
        while j < len(items) and skipped <= 4:
            x = items[j]
            if x.kind not in ("WORD", "GROUP", "CAT", "TIPS") or (x.kind == "WORD" and x.text in ("and", "or")):
                break
            if x.kind == "GROUP":
                x.negated = True
            if not (x.kind == "WORD" and x.text in _NEG_SKIP_FREE):
                skipped += 1
            j += 1
        if j < len(items) and items[j].kind == "PART" and skipped <= 4:
            items[j].avoided = True
            j += 1
            while j < len(items):
                m = j
                while m < len(items) and items[m].kind in ("WORD", "BOUND") and items[m].text in _NEG_LIST:
                    m += 1
                if m > j and m < len(items) and items[m].kind == "PART":
                    items[m].avoided = True
                    j = m + 1
                else:
                    break
    for k, it in enumerate(items):
        if it.kind != "GROUP" or it.negated:
            continue
        j = k + 1
        while j < len(items) and j - k <= 3 and items[j].kind == "WORD" and items[j].text in _BACK_SKIP:
            j += 1
        if j < len(items) and items[j].kind == "NEG":
            marker = items[j].value
            nxt = items[j + 1] if j + 1 < len(items) else None
            if marker in BACKWARD_MARKERS or (
                marker in _NOT_MARKERS and nxt is not None and nxt.kind == "WORD" and nxt.text in NEGATED_VERBS
            ):
                it.negated = True


def _demote_objects(items: list[_Item]) -> None:
    """'the pan by its handle': the part before 'by' names the object, the one after is held."""
    for k in range(len(items) - 2):
        if items[k].kind == "PART" and items[k + 1].kind == "WORD" and items[k + 1].text == "by":
            j = k + 2
            if items[j].kind == "WORD" and items[j].text in DETERMINERS and j + 1 < len(items):
                j += 1
            if items[j].kind == "PART":
                items[k].demoted = True


def _is_target(it: _Item) -> bool:
    return it.kind == "PART" and not it.avoided and not it.demoted


def _attach(items: list[_Item], lo: int, hi: int, gi: int) -> str | None:
    """The part a group at index gi of the clause items[lo:hi] is put on, or None."""
    # Strong right link: "your thumb (should rest) on the lid", "your index finger presses the trigger".
    j, steps = gi + 1, 0
    while (
        j < hi
        and items[j].kind == "WORD"
        and steps < 5
        and (
            items[j].text in _RIGHT_FILLER
            or items[j].text in _PREPS
            or items[j].text in _DIRECT_VERBS
            or items[j].text in DETERMINERS
        )
    ):
        j, steps = j + 1, steps + 1
    if j < hi and steps and _is_target(items[j]):
        return items[j].value
    left = next((items[k].value for k in range(gi - 1, lo - 1, -1) if _is_target(items[k])), None)
    right = next((items[k].value for k in range(gi + 1, hi) if _is_target(items[k])), None)
    k, steps = gi - 1, 0
    while k >= lo and items[k].kind == "WORD" and items[k].text in _LEFT_FILLER and steps < 4:
        k, steps = k - 1, steps + 1
    after_with = k >= lo and items[k].kind == "WORD" and items[k].text in _LEFT_MARKERS
    if after_with and left is not None:
        return left
    return right if right is not None else left


def _clauses(items: list[_Item]) -> list[tuple[int, int]]:
    bounds, lo = [], 0
    for k, it in enumerate(items):
        if it.kind == "BOUND":
            bounds.append((lo, k))
            lo = k + 1
    bounds.append((lo, len(items)))
    return [(a, b) for a, b in bounds if b > a]


def _count(items: list[_Item], tokens: list[str]) -> int | None:
    for k, it in enumerate(items):
        if it.kind == "GROUP" and not it.negated and not it.other:
            j = k - 1
            if j >= 0 and items[j].kind == "WORD" and items[j].text in ("your", "the", "my"):
                j -= 1
            if j >= 0 and items[j].kind == "WORD" and items[j].text in _ONLY_WORDS:
                return len([f for f in it.fingers if f != "palm"]) or None
        if it.kind != "WORD":
            continue
        prev = tokens[it.start - 1] if it.start > 0 else ""
        if prev in _COUNT_BLOCKERS:
            continue
        nxt = tokens[it.start + 1] if it.start + 1 < len(tokens) else ""
        if it.text in _NUMBERS and nxt in ("finger", "fingers", "fingered", "digits"):
            return _NUMBERS[it.text]
        m = _HYPHEN_COUNT.match(it.text)
        if m:
            return _NUMBERS[m.group(1)]
    return None


def _labels(part_names: Sequence[str], category: str | None, part_words: Mapping[str, str] | None) -> dict[str, str]:
    if part_words is not None:
        return {str(k): str(v) for k, v in part_words.items()}
    known = category_parts().get(category or "", {})
    return {p: known[p] for p in part_names if p in known}


def parse_guidance(
    text: str, part_names: Sequence[str], category: str | None = None, part_words: Mapping[str, str] | None = None
) -> ParsedGuidance:
    """The contacts, approach, grasp type, avoided parts, count and tips that an English sentence asks for."""
    tokens = tokenize(text)
    phrases = part_phrases(tuple(part_names), _labels(part_names, category, part_words))
    items = _mark(tokens, phrases)
    _resolve_negation(items)
    _demote_objects(items)
    clauses = _clauses(items)
    unresolved: list[tuple[int, _Item]] = []
    for c, (lo, hi) in enumerate(clauses):
        for gi in range(lo, hi):
            g = items[gi]
            if g.kind == "GROUP" and not g.negated:
                g.part = _attach(items, lo, hi, gi)
                if g.part is None:
                    unresolved.append((c, g))
    # A clause that names fingers but no part ("..., using only your thumb and forefinger") continues the part
    # of the clause before it (or, at the start of a sentence, the one after it); one that names the object
    # instead ("while holding the bottle with your other fingers") means the object as a whole.
    for c, g in unresolved:
        lo, hi = clauses[c]
        if any(items[k].kind == "CAT" for k in range(lo, hi)):
            continue
        before = [
            items[k].value for lo, hi in clauses[:c][::-1] for k in range(hi - 1, lo - 1, -1) if _is_target(items[k])
        ]
        after = [items[k].value for lo, hi in clauses[c + 1 :] for k in range(lo, hi) if _is_target(items[k])]
        g.part = before[0] if before else (after[0] if after else None)
    groups = [g for g in items if g.kind == "GROUP" and not g.negated]
    explicit = [f for g in groups if not g.other for f in g.fingers]
    for g in groups:
        if g.other:
            g.fingers = complement(tuple(f for f in explicit if f != "palm"))
    by_part: dict[str, list[str]] = {}
    for g in groups:
        if g.part is not None:
            by_part.setdefault(g.part, []).extend(g.fingers)
    mentions = tuple((p, finger_order(fs)) for p, fs in by_part.items() if fs)
    fingers = finger_order(f for g in groups for f in g.fingers)
    tipped = {f for g in groups for f in g.tipped}
    if any(it.kind == "TIPS" and not it.negated for it in items):
        tipped |= {f for f in fingers if f != "palm"}
    # A PART item always carries its part name; the None test only narrows the type.
    parts = tuple(dict.fromkeys(it.value for it in items if _is_target(it) and it.value is not None))
    avoid = tuple(dict.fromkeys(it.value for it in items if it.kind == "PART" and it.avoided and it.value is not None))
    approach = next((it.value for it in items if it.kind == "APPROACH"), None)
    return ParsedGuidance(
        mentions,
        fingers,
        parts,
        avoid,
        approach,
        _grasp(items, clauses, tokens),
        _count(items, tokens),
        finger_order(tipped - {"palm"}),
    )


def _grasp(items: list[_Item], clauses: list[tuple[int, int]], tokens: list[str]) -> str | None:
    """The grasp type the words ask for; an index-finger press is a press verb on a group with the index."""
    masked = " ".join("object" if it.kind == "CAT" else it.text for it in items)
    found = {t for t, cue in GRASP_CUES if cue.search(masked)}
    for lo, hi in clauses:
        words = {items[k].text for k in range(lo, hi) if items[k].kind == "WORD"}
        groups = [items[k] for k in range(lo, hi) if items[k].kind == "GROUP" and not items[k].negated]
        if words & PRESS_VERBS and any(reads_as_press(g.fingers) for g in groups):
            found.add("index_press")
    return next((t for t in GRASP_PRIORITY if t in found), None)
