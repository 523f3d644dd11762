"""The grounded offline generator: one natural sentence per grasp, stating only facts measured on that grasp.

`grounded_guidance(facts, seed)` names the contacts (always the part most fingers touch, usually all of them)
and, each with a seeded probability, the approach direction, the grasp type, the finger count, fingertip
contact, parts to keep away from and a task. It returns the sentence with exactly what it states, so a parser
(`parse.parse_guidance`) can be checked against it. Only numpy's default_rng(seed) draws: the same
(facts, seed) gives the same sentence on every machine.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

import dexgys.language.phrases as ph
from dexgys.language.facts import DIGITS, GraspFacts
from dexgys.language.guidance import brief_instruction
from dexgys.language.lexicon import (
    FINGER_WORDS,
    FOUR_FINGERS,
    GEN_HEADS,
    NUMBER_WORDS,
    category_nouns,
    category_parts,
    complement,
    part_wordings,
    reads_as_press,
)
from dexgys.language.tasks import tasks_for

_T = TypeVar("_T")
_Verb = TypeVar("_Verb", bound=tuple[str, ...])


@dataclass(frozen=True)
class PhraseOptions:
    """How often each optional fact is stated, and the sentence length allowed (words)."""

    p_approach: float = 0.5
    p_grasp_type: float = 0.5
    p_count: float = 0.3
    p_tips: float = 0.3
    p_avoid: float = 0.3
    p_task: float = 0.3
    p_all_contacts: float = 0.85
    min_words: int = 8
    max_words: int = 35
    tries: int = 12


@dataclass(frozen=True)
class GroundedGuidance:
    """A sentence, the brief instruction of its intent, the (part, fingers) contacts it names and what else it states.

    `stated` has a key only for a fact the sentence expresses: "approach" (above/below/side), "grasp_type",
    "finger_count" (fingers proper touching the object, palm excluded), "tips" (fingers said to touch with their
    tips, hand order), "avoid" (parts it asks to keep free), "task" (key of the task words, see tasks.py).
    """

    text: str
    brief: str
    mentions: tuple[tuple[str, tuple[str, ...]], ...]
    stated: Mapping[str, object] = field(default_factory=dict)

    @property
    def n_words(self) -> int:
        """Number of words in the sentence."""
        return len(self.text.split())


def grounded_guidance(facts: GraspFacts, seed: int, options: PhraseOptions | None = None) -> GroundedGuidance:
    """A seeded sentence for `facts` within the word range, with the facts it states."""
    opts = options or PhraseOptions()
    rng = np.random.default_rng(seed)
    candidates = []
    for k in range(opts.tries):
        # The later half of the tries states less, so long multi-part grasps still fit the range.
        lean = k >= opts.tries // 2
        g = _Writer(facts, rng, opts, lean).sentence()
        if opts.min_words <= g.n_words <= opts.max_words:
            return g
        candidates.append(g)
    mid = (opts.min_words + opts.max_words) / 2
    return min(candidates, key=lambda g: abs(g.n_words - mid))


@dataclass
class _Mention:
    part: str
    fingers: tuple[str, ...]
    word: str
    role: str = "plain"  # plain | press | grasp
    tips: bool = False
    only: bool = False
    other: bool = False
    mood: str = "imp"  # imp | ger | subj | wp
    inline: str = ""  # words right after the part inside its clause: an approach or a grip noun
    noun: bool = False  # inline is a grip noun ("in a power grip"): needs a with- or use-form

    @property
    def np(self) -> str:
        return f"the {self.word}"

    @property
    def digits(self) -> tuple[str, ...]:
        return tuple(f for f in self.fingers if f != "palm")


@dataclass
class _Layout:
    """Where a frame puts its optional phrases: its wrapper or template, the phrases before and after the body."""

    wrapper: str
    template: str
    pre_ok: bool  # a lead-in phrase may go before the body
    pre: list[str] = field(default_factory=list)
    post: list[str] = field(default_factory=list)
    approach_clause: bool = False  # "come from above and hold ...": the approach as a clause of the body

    def lead_in(self) -> str:
        """The lead-in phrase and its comma, or nothing."""
        return (self.pre[0] + ", ") if self.pre else ""


class _Writer:
    """One attempt at a sentence: decides what to state, then writes it left to right."""

    # Set by plan() and sentence(), before anything writes.
    mentions: list[_Mention]
    grasp: str | None
    grasp_mode: str | None
    grasp_target: _Mention | None
    tips_sentence: bool
    count: int | None
    count_mode: str | None
    approach: str | None
    approach_slot: str | None
    avoid: tuple[str, ...]
    avoid_slot: str | None
    avoid_done: bool
    task: tuple[str, str] | None  # (key, verb phrase), see tasks.py
    task_used: bool

    def __init__(self, facts: GraspFacts, rng: np.random.Generator, opts: PhraseOptions, lean: bool) -> None:
        self.f, self.rng, self.o, self.lean = facts, rng, opts, lean
        known = category_parts().get(facts.category, {})
        self.labels = {**known, **facts.part_words}
        self.universe = tuple(dict.fromkeys([*known, *facts.part_words, *facts.by_part, *facts.avoid]))
        self.noun, self.plural = self.pick(category_nouns(facts.category))
        self.obj_named = False
        self.used_verbs: set[str] = set()
        self.used_joins: set[str] = set()
        self.after_part = ""  # an avoid phrase written right after a part ("... rather than the blade")
        self.stated: dict[str, object] = {}

    # ------------------------------------------------------------------ random helpers
    def pick(self, seq: Sequence[_T]) -> _T:
        return seq[int(self.rng.integers(len(seq)))]

    def coin(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def choose(self, options: Sequence[str], weights: Sequence[float]) -> str:
        w = np.asarray(weights, dtype=float)
        return options[int(self.rng.choice(len(options), p=w / w.sum()))]

    def verb(self, verbs: Sequence[_Verb]) -> _Verb:
        """A verb not used yet in this sentence (where one is left), and not the intent's own verb."""
        fresh = [v for v in verbs if v[0].split()[0] not in self.used_verbs] or list(verbs)
        v = self.pick(fresh)
        self.used_verbs.add(v[0].split()[0])
        return v

    # ------------------------------------------------------------------ the object
    def obj(self, indefinite: bool = False) -> str:
        """The object's noun phrase the first time, its pronoun after."""
        if self.obj_named:
            return "them" if self.plural else "it"
        self.obj_named = True
        if self.plural:
            det = self.pick(("the", "the", "these"))
        else:
            det = self.pick(("the", "the", "this", "a") if indefinite else ("the", "the", "this"))
        return f"{det} {self.noun}"

    def possessive(self) -> str:
        return "their" if self.plural else "its"

    def intent_vp(self, indefinite: bool = False) -> str:
        noun_t, pron_t = self.pick(ph.INTENT_VPS[self.f.action_id])
        self.used_verbs.add(noun_t.split()[0])
        if self.obj_named:
            return pron_t.format(o=self.obj())
        return noun_t.format(o=self.obj(indefinite))

    def task_vp(self, task: tuple[str, str]) -> str:
        _, template = task
        self.used_verbs.add(template.split()[0])
        return template.format(obj=self.obj())

    def purpose_vp(self, indefinite: bool = False) -> str:
        """The verb phrase that says why: the task when one is stated, else the intent."""
        if self.task is not None and not self.task_used:
            self.task_used = True
            return self.task_vp(self.task)
        return self.intent_vp(indefinite)

    # ------------------------------------------------------------------ what to state
    def _press_part(self) -> str | None:
        for p, fs in self.f.by_part.items():
            if reads_as_press(fs) and ph.part_kind(p, self.f.part_words[p]) == "press":
                return p
        return None

    def _grasp_supported(self, t: str) -> bool:
        d = self.f.digits
        if t == "precision_pinch":
            return "thumb" in d and len(d) >= 2
        if t == "lateral_pinch":
            return "thumb" in d and "index" in d
        if t == "tripod":
            return "thumb" in d and len(d) >= 3
        if t == "power_wrap":
            return len(d) >= 3 or ("palm" in self.f.touching and len(d) >= 2)
        if t == "hook":
            return any(x != "thumb" for x in d)
        return self._press_part() is not None  # index_press

    @staticmethod
    def _target_ok(t: str, m: _Mention) -> bool:
        d = m.digits
        if t == "precision_pinch":
            return "thumb" in d and len(d) >= 2
        if t == "tripod":
            return "thumb" in d and len(d) >= 3
        if t == "power_wrap":
            return len(d) >= 2
        if t == "hook":
            return any(x != "thumb" for x in d)
        return bool(d)  # lateral_pinch: a key grip on any fingers' part

    def _part_word(self, part: str) -> str:
        words = part_wordings(part, self.universe, self.labels)
        return words[0] if len(words) == 1 or self.coin(0.65) else self.pick(words[1:])

    def plan(self) -> None:
        """Draw what the sentence will say (which parts, grasp type, tips, count, approach, avoid, task)."""
        scale = 0.0 if self.lean else 1.0
        grasp, press, complete = self._plan_mentions(scale)
        self._plan_grasp_type(grasp, press)
        self._plan_tips(scale)
        self._plan_count(complete, scale)
        self._plan_other_fingers(complete)
        self._plan_sentence_facts(scale)

    def _plan_mentions(self, scale: float) -> tuple[str | None, str | None, bool]:
        """The parts named and their order; returns the grasp type drawn, the pressed part, whether all are named."""
        f, o = self.f, self.o
        parts = list(f.by_part)
        main = f.main_part
        grasp = None
        if f.grasp_type and self._grasp_supported(f.grasp_type) and self.coin(o.p_grasp_type * scale):
            grasp = f.grasp_type
        press = self._press_part() if grasp == "index_press" else None
        if self.coin(o.p_all_contacts) and not self.lean:
            named = parts
        else:
            named = [p for p in parts if p in (main, press) or (not self.lean and self.coin(0.4))]
        if self.coin(0.6):
            named = [main] + [p for p in named if p != main]
        else:
            named = [named[int(i)] for i in self.rng.permutation(len(named))]
        self.mentions = [_Mention(p, f.by_part[p], self._part_word(p)) for p in named]
        complete = len(named) == len(parts)
        return grasp, press, complete

    def _plan_grasp_type(self, grasp: str | None, press: str | None) -> None:
        """The grasp type as a verb on the part it acts on, a grip noun there, or a sentence-level adverbial."""
        main = self.f.main_part
        self.grasp, self.grasp_mode, self.grasp_target = grasp, None, None
        if grasp == "index_press":
            self.grasp_target = next(m for m in self.mentions if m.part == press)
            self.grasp_mode = "verb"
        elif grasp:
            cands = [m for m in self.mentions if self._target_ok(grasp, m)]
            cands.sort(key=lambda m: m.part != main)
            if cands:
                self.grasp_target = cands[0]
                self.grasp_mode = self.choose(("verb", "noun", "adverb"), (0.55, 0.25, 0.2))
            else:
                self.grasp_mode = "adverb"
            if self.grasp_mode == "adverb":
                self.grasp_target = None
        if self.grasp_target is not None:
            self.grasp_target.role = (
                "press" if grasp == "index_press" else ("grasp" if self.grasp_mode == "verb" else "plain")
            )

    def _plan_tips(self, scale: float) -> None:
        """Fingertips: on some named groups whose every finger touches with its tip, or on the whole sentence."""
        f, o = self.f, self.o
        self.tips_sentence = False
        eligible = [m for m in self.mentions if all(x in f.tips_only for x in m.fingers)]
        if eligible and self.coin(o.p_tips * scale):
            if len(eligible) == len(self.mentions) and self.coin(0.4):
                self.tips_sentence = True
            else:
                chosen = [m for m in eligible if self.coin(0.5)] or [self.pick(eligible)]
                for m in chosen:
                    m.tips = True

    def _plan_count(self, complete: bool, scale: float) -> None:
        """Finger count: only when every contact is named and the palm is free (a count of fingers proper)."""
        f, o = self.f, self.o
        self.count, self.count_mode = None, None
        if complete and "palm" not in f.touching and self.coin(o.p_count * scale):
            self.count = len(f.digits)
            modes = ["adverb", "adverb"]
            if self.count >= 2:
                modes.append("inline")
            if len(self.mentions) == 1 and not self.mentions[0].tips and self.count <= 3:
                modes += ["only", "only"]
            self.count_mode = self.pick(modes)
            if self.count_mode == "only":
                self.mentions[0].only = True

    def _plan_other_fingers(self, complete: bool) -> None:
        """The "your other fingers" phrase: the last group is exactly the fingers proper no other group names."""
        if complete and len(self.mentions) >= 2:
            last = self.mentions[-1]
            rest = tuple(x for m in self.mentions[:-1] for x in m.digits)
            if (
                not last.tips
                and not last.only
                and "palm" not in last.fingers
                and len(last.fingers) >= 2
                and last.fingers == complement(rest)
                and self.coin(0.5)
            ):
                last.other = True

    def _plan_sentence_facts(self, scale: float) -> None:
        """Approach direction, parts to keep away from, and a task phrase."""
        f, o = self.f, self.o
        self.approach = f.approach if f.approach and self.coin(o.p_approach * scale) else None
        self.avoid = ()
        if f.avoid and self.coin(o.p_avoid * scale):
            k = 1 if len(f.avoid) == 1 or self.coin(0.6) else 2
            idx = sorted(int(i) for i in self.rng.choice(len(f.avoid), size=k, replace=False))
            self.avoid = tuple(f.avoid[i] for i in idx)
        tasks = tasks_for(f.category, f.action_id)
        self.task = self.pick(tasks) if tasks and self.coin(o.p_task * scale) else None
        self.task_used = False

    # ------------------------------------------------------------------ finger groups
    def _finger_word(self, finger: str) -> str:
        return self.pick(FINGER_WORDS[finger])

    def _list(self, digits: tuple[str, ...], palm: bool) -> str:
        """'thumb, index and middle fingers', 'thumb and forefinger', 'ring finger and pinky', ... (no 'your')."""
        heads = [x for x in digits if x != "thumb"]
        if len(heads) >= 2 and self.coin(0.5):
            items = (["thumb"] if "thumb" in digits else []) + [self.pick(GEN_HEADS[x]) for x in heads]
            text = ", ".join(items[:-1]) + " and " + items[-1] + " fingers"
            return text + (" and your palm" if palm else "")
        words = [self._finger_word(x) for x in digits] + (["palm"] if palm else [])
        if len(words) == 1:
            return words[0]
        if len(words) == 2:
            return words[0] + self.pick((" and ", " and ", " and your ")) + words[1]
        return ", ".join(words[:-1]) + " and " + words[-1]

    def _tip_group(self, digits: tuple[str, ...]) -> tuple[str, bool]:
        if len(digits) == 1:
            x = digits[0]
            if x == "thumb":
                return self.pick(("your thumb tip", "the tip of your thumb")), True
            return self.pick(
                (f"your {self.pick(GEN_HEADS[x])} fingertip", f"the tip of your {self._finger_word(x)}")
            ), True
        if self.coin(0.5):
            return f"the tips of your {self._list(digits, False)}", False
        heads = (["thumb"] if "thumb" in digits else []) + [self.pick(GEN_HEADS[x]) for x in digits if x != "thumb"]
        return "your " + ", ".join(heads[:-1]) + " and " + heads[-1] + " fingertips", False

    def group(self, m: _Mention) -> tuple[str, bool]:
        """The words for a mention's fingers, and whether they take a singular verb."""
        if m.other:
            return self.pick(
                ("your other fingers", "the rest of your fingers", "your remaining fingers", "the other fingers")
            ), False
        digits, palm = m.digits, "palm" in m.fingers
        if m.tips:
            return self._tip_group(digits)
        lead = f"{self.pick(ph.ONLY_WORDS)} your " if m.only else "your "
        if not m.only:
            if palm and digits == DIGITS and self.coin(0.6):
                return self.pick(("your whole hand", "your entire hand")), True
            if digits == DIGITS and self.coin(0.5):
                core = self.pick(("all five fingers", "all your fingers"))
                return (f"your palm and {core}" if palm else core), False
            if digits == FOUR_FINGERS and self.coin(0.5):
                return "your four fingers" + (" and your palm" if palm else ""), False
            if digits == ("thumb", *FOUR_FINGERS) and not palm and self.coin(0.5):
                return "your thumb and all four fingers", False
        return lead + self._list(digits, palm), len(m.fingers) == 1

    # ------------------------------------------------------------------ clauses
    def _moods(self, m: _Mention) -> tuple[str, ...]:
        """Moods a mention can be written in (imp, ger, subj, wp)."""
        if m.role == "grasp" and self.grasp in ("tripod", "lateral_pinch"):
            return ("imp", "ger", "wp")
        return ("imp", "ger", "subj", "wp")

    def clause(self, m: _Mention, mood: str) -> str:
        """One contact clause in the given mood."""
        g, singular = self.group(m)
        if m.role == "press":
            return self._press_clause(m, mood, g, singular)
        if m.role == "grasp":
            return self._grasp_clause(m, mood, g, singular)
        return self._plain_clause(m, mood, g, singular)

    def _plain_clause(self, m: _Mention, mood: str, g: str, singular: bool) -> str:
        kind = ph.part_kind(m.part, m.word)
        preps = contact = ph.contact_preps(kind, len(m.digits))
        if self.f.grasp_type == "hook" and kind == "long" and self.f.category in ph.LOOP_HANDLES:
            preps = contact + ("through",)
        p, x = m.np, m.inline
        prep = self.pick(preps)
        if mood == "subj":
            if self.coin(0.6):
                # Fingers go through a handle; they do not rest or sit through it.
                through = (("goes", "go"), ("should go", "should go"))
                subj_verbs = ph.SUBJECT_PREP_VERBS if prep != "through" else through
                v = self.pick(subj_verbs)
                return f"{g} {v[0] if singular else v[1]} {prep} {p}"
            v = self.pick(ph.SUBJECT_DIRECT_VERBS)
            return f"{g} {v[0] if singular else v[1]} {p}"
        if mood == "wp":
            participle = self.pick(ph.WP_PARTICIPLES) if prep != "through" else ""
            return f"with {g} {participle}{prep} {p}"
        ger = mood == "ger"
        verbs: tuple[tuple[str, str], ...] = ph.SUPPORT_VERBS if kind == "support" else ph.WITH_VERBS
        verbs = tuple(v for v in verbs if not (v[0] == "grip" and "grip" in m.word))
        forms = ["with", "with"] + [f for f, v in (("contact", "make"), ("use", "use")) if v not in self.used_verbs]
        if len(m.digits) >= 2 and "palm" not in m.fingers and not m.other and not m.noun:
            forms.append("between")
        if not m.noun:
            forms += ["place", "place"]
        form = self.pick(forms)
        if form == "use":
            v = self.verb(verbs)
            self.used_verbs.add("use")
            return f"{'using' if ger else 'use'} {g} to {v[0]} {p}{x}"
        if form == "contact":
            self.used_verbs.add("make")
            return f"{'making' if ger else 'make'} contact with {p}{x} using {g}"
        if form == "place":
            v = self.verb(ph.PLACE_VERBS)
            return f"{v[ger]} {g} {prep} {p}{x}"
        v = self.verb(verbs)
        return f"{v[ger]} {p}{x} {'between' if form == 'between' else 'with'} {g}"

    def _press_clause(self, m: _Mention, mood: str, g: str, singular: bool) -> str:
        v = self.pick(ph.press_verbs(m.part, m.word))
        p, x = m.np, m.inline
        if mood == "subj":
            return f"{g} {v[2] if singular else v[0]} {p}"
        if mood == "wp":
            return f"with {g} {v[1]} {p}"
        ger = mood == "ger"
        if self.coin(0.6):
            return f"{v[ger]} {p}{x} with {g}"
        return f"{'using' if ger else 'use'} {g} to {v[0]} {p}{x}"

    def _grasp_clause(self, m: _Mention, mood: str, g: str, singular: bool) -> str:
        t, p, x, ger = self.grasp, m.np, m.inline, mood == "ger"
        between_ok = len(m.digits) >= 2 and "palm" not in m.fingers and not m.other
        if t == "precision_pinch":
            if mood == "subj":
                return f"{g} {'pinches' if singular else 'pinch'} {p}"
            if mood == "wp":
                return f"with {g} pinching {p}"
            forms = ["with", "use"] + (["between"] if between_ok else [])
            form = self.pick(forms)
            if form == "use":
                return f"{'using' if ger else 'use'} {g} to pinch {p}{x}"
            return f"{'pinching' if ger else 'pinch'} {p}{x} {'between' if form == 'between' else 'with'} {g}"
        if t == "power_wrap":
            if mood == "subj":
                return f"{g} {'wraps' if singular else 'wrap'} around {p}"
            if mood == "wp":
                return f"with {g} wrapped around {p}"
            form = self.pick(("wrap", "firm", "fist"))
            if form == "fist":
                return f"{'making' if ger else 'make'} a fist around {p}{x} with {g}"
            firmly = " firmly" if form == "firm" else ""
            return f"{'wrapping' if ger else 'wrap'} {g}{firmly} around {p}{x}"
        if t == "hook":
            kind = ph.part_kind(m.part, m.word)
            preps = ("around", "over", "under") + (
                ("through",) if kind == "long" and self.f.category in ph.LOOP_HANDLES else ()
            )
            if mood == "subj":
                return f"{g} {'hooks' if singular else 'hook'} {self.pick(preps)} {p}"
            if mood == "wp":
                return f"with {g} hooked {self.pick(preps)} {p}"
            form = self.pick(("prep", "prep", "with", "use"))
            if form == "use":
                return f"{'using' if ger else 'use'} {g} to hook {p}{x}"
            if form == "with":
                return f"{'hooking' if ger else 'hook'} {p}{x} with {g}"
            return f"{'hooking' if ger else 'hook'} {g} {self.pick(preps)} {p}{x}"
        if t == "tripod":
            if mood == "wp":
                return f"with {g} holding {p} like a pen"
            if self.coin(0.5):
                return f"{'holding' if ger else 'hold'} {p}{x} like a pen with {g}"
            v = self.verb(ph.WITH_VERBS[:4])
            return f"{v[ger]} {p}{x} in a {self.pick(ph.GRIP_NOUNS['tripod'])} with {g}"
        # lateral_pinch
        noun = self.pick(ph.GRIP_NOUNS["lateral_pinch"])
        if mood == "wp":
            return f"with {g} holding {p} in a {noun}"
        if m.fingers == ("thumb", "index") and not m.tips and not m.only and self.coin(0.6):
            idx = self._finger_word("index")
            if self.coin(0.5):
                return f"{'pinching' if ger else 'pinch'} {p}{x} with your thumb against the side of your {idx}"
            return f"{'pinching' if ger else 'pinch'} {p}{x} against the side of your {idx} with your thumb"
        if self.coin(0.5):
            return f"{'using' if ger else 'use'} a {noun} on {p}{x} with {g}"
        v = self.verb(ph.WITH_VERBS[:4])
        return f"{v[ger]} {p}{x} in a {noun} with {g}"

    # ------------------------------------------------------------------ adverbials
    def grip_noun(self, grasp: str | None, count: int | None, part_word: str = "") -> str:
        """'a power grip', 'a three-finger tripod grip', 'a two-finger grip' (no 'grip' next to a part called so)."""
        nouns = ph.GRIP_NOUNS[grasp]
        fitting = [n for n in nouns if "grip" not in part_word or "grip" not in n] or list(nouns)
        noun = self.pick(fitting)
        if count is not None:
            return f"a {NUMBER_WORDS[count]}-finger {noun}"
        return f"a {noun}"

    def _avoid_np(self, joiner: str) -> str:
        words = [f"the {self._part_word(a)}" for a in self.avoid]
        return f" {joiner} ".join(words)

    def avoid_phrase(self, template: str) -> str:
        text, _, conj = template.partition("|")
        return text.format(a=self._avoid_np(conj or "and"))

    def adverbials(self) -> dict[str, list[str]]:
        """The sentence-level phrases still to place, by kind (each a list of finished variants to choose from)."""
        out: dict[str, list[str]] = {}
        it = "them" if self.plural else "it"
        if self.grasp and self.grasp_mode == "adverb":
            out["grasp"] = [a.replace("{it}", it) for a in ph.GRASP_ADVERBS[self.grasp]]
        if self.count is not None and self.count_mode == "adverb":
            n = self.count
            # "with just five fingers" reads oddly: only small counts are "only" or "just".
            out["count"] = (
                list(ph.ONE_FINGER_ADVERBS)
                if n == 1
                else [
                    a.format(n=NUMBER_WORDS[n])
                    for a in ph.COUNT_ADVERBS
                    if n <= 3 or not any(w in a.split() for w in ph.ONLY_WORDS)
                ]
            )
        if self.tips_sentence:
            out["tips"] = list(ph.TIP_ADVERBS)
        return out

    # ------------------------------------------------------------------ the sentence
    def _assign_inline(self) -> None:
        """Put a grip noun, then an approach, right after a part inside an imperative or gerund clause.

        A count inside a grip noun ("in a three-finger grip") goes only on a part that holds every counted finger.
        """
        open_ = [m for m in self.mentions if m.mood in ("imp", "ger")]
        if self.grasp_mode == "noun":
            t = self.grasp_target
            if t in open_:
                count = self.count if self.count_mode == "inline" and len(t.digits) == self.count else None
                t.inline, t.noun = " in " + self.grip_noun(self.grasp, count, t.word), True
                if count is not None:
                    self.count_mode = "inline_done"
            else:
                self.grasp_mode = "adverb"
                if t is not None:
                    t.role = "plain"
                self.grasp_target = None
        if self.count_mode == "inline":
            holders = [m for m in open_ if m.role == "plain" and not m.inline and len(m.digits) == self.count]
            if holders:
                holders[0].inline, holders[0].noun = " in " + self.grip_noun(None, self.count, holders[0].word), True
            else:
                self.count_mode = "adverb"
        self.approach_slot = None
        if self.approach:
            free = [m for m in open_ if not m.inline]
            slots = ["pre", "post", "clause"] + (["inline", "inline"] if free else [])
            self.approach_slot = self.pick(slots)
            if self.approach_slot == "inline":
                self.pick(free).inline = self.pick(ph.APPROACH_INLINE[self.approach])

    def joiner(self, options: Sequence[str]) -> str:
        """A clause joiner; "while" and "then" are used at most once per sentence."""
        fresh = [j for j in options if not any(w in j.split() and w in self.used_joins for w in ("while", "then"))]
        j = self.pick(fresh or list(options))
        self.used_joins.update(w for w in ("while", "then") if w in j.split())
        return j

    def _body(self, mentions: list[_Mention], ger: bool, first_done: bool = False, prev_mood: str = "imp") -> str:
        """Contact clauses joined; the first is imperative (or gerund), the others in their moods."""
        out = ""
        for k, m in enumerate(mentions):
            text = self.clause(m, m.mood)
            if self.avoid_slot == "after_part" and text.endswith(m.np) and not self.avoid_done:
                self.after_part = self.avoid_phrase(self.pick(ph.AVOID_AFTER_PART))
                text += self.after_part
                self.avoid_done = True
            if k == 0 and not first_done:
                out, prev_mood = text, m.mood
                continue
            if m.mood == "wp":
                # "with your thumb on the lid and your index finger through the handle"
                out += " and " + text.removeprefix("with ") if prev_mood == "wp" else ", " + text
            elif m.mood == "subj":
                out += self.joiner(ph.SUBJ_JOINERS) + text
            elif m.mood == "ger":
                out += self.joiner(ph.GER_JOINERS if ger else (", ", " while ")) + text
            elif prev_mood == "subj":  # "while your thumb rests on the lid and grip ..." would misread
                out += self.joiner((", then ", "; ")) + text
            else:
                out += self.joiner(ph.IMP_JOINERS) + text
            prev_mood = m.mood
        return out

    def _set_moods(self, frame: str) -> None:
        ger = frame == "gerund"
        for k, m in enumerate(self.mentions):
            allowed = self._moods(m)
            if k == 0:
                m.mood = "wp" if frame == "with" else ("ger" if ger else "imp")
                if m.mood not in allowed:
                    m.mood = "imp"
                continue
            opts: tuple[str, ...]
            w: tuple[float, ...]
            if ger:
                opts, w = ("ger", "wp", "subj"), (0.6, 0.25, 0.15)
            elif frame == "with":
                opts, w = ("wp", "imp", "subj"), (0.5, 0.3, 0.2)
            else:
                opts, w = ("imp", "wp", "subj", "ger"), (0.5, 0.2, 0.15, 0.15)
            pairs = [(o, x) for o, x in zip(opts, w) if o in allowed]
            m.mood = self.choose([o for o, _ in pairs], [x for _, x in pairs])

    def sentence(self) -> GroundedGuidance:
        self.plan()
        first = self.mentions[0]
        frames, weights = ["lead", "tail", "gerund", "need"], [0.32, 0.32, 0.14, 0.06]
        if "wp" in self._moods(first):
            frames.append("with")
            weights.append(0.08)
        if first.role == "plain" and not first.other:
            frames.append("by")
            weights.append(0.08)
        frame = self.choose(frames, weights)
        self._set_moods(frame)
        self._assign_inline()
        adv = self.adverbials()
        self.avoid_slot, self.avoid_done = None, False
        if self.avoid:
            # A separate "and avoid the blade" clause needs an imperative body.
            slots = ["pre", "post", "after_part"] + (["clause"] if frame in ("lead", "tail", "need") else [])
            self.avoid_slot = self.pick(slots)
        text = self._frame(frame, adv)
        text = text[0].upper() + text[1:]
        self._record_stated()
        mentions = tuple((m.part, m.fingers) for m in self.mentions)
        return GroundedGuidance(text, brief_instruction(self.f.action_id, self.f.category), mentions, dict(self.stated))

    def _record_stated(self) -> None:
        if self.approach:
            self.stated["approach"] = self.approach
        if self.grasp:
            self.stated["grasp_type"] = self.grasp
        if self.count is not None:
            self.stated["finger_count"] = self.count
        tips = [x for m in self.mentions if m.tips or self.tips_sentence for x in m.digits]
        if self.tips_sentence or any(m.tips for m in self.mentions):
            self.stated["tips"] = tuple(x for x in DIGITS if x in tips)
        if self.avoid:
            self.stated["avoid"] = self.avoid
        if self.task is not None and self.task_used:
            self.stated["task"] = self.task[0]

    def _frame(self, frame: str, adv: dict[str, list[str]]) -> str:
        """Writes the sentence in one frame; optional phrases go before the body, after it or inside it."""
        lay = self._layout(frame)
        self._place_adverbials(frame, adv, lay)
        writers = {
            "lead": self._lead_frame,
            "tail": self._tail_frame,
            "need": self._need_frame,
            "gerund": self._gerund_frame,
            "with": self._with_frame,
            "by": self._by_frame,
        }
        return writers[frame](lay)

    def _layout(self, frame: str) -> _Layout:
        """The frame's wrapper ("please ", "could you ") or template, and whether a lead-in phrase may precede."""
        wrapper, template = "", ""
        if frame == "lead":
            wrapper = self.pick(ph.WRAPPERS)
        elif frame == "tail":
            wrapper = self.pick(ph.TAIL_WRAPPERS)
        elif frame == "need":
            template = self.pick(ph.NEED_FRAMES)
            wrapper = "please " if "please" in template else ""
        # A lead-in phrase reads well before a bare imperative only ("To use it, coming from above, hook ...").
        pre_ok = frame != "need" and not (frame == "lead" and wrapper not in ("", "please "))
        return _Layout(wrapper, template, pre_ok)

    def _place_adverbials(self, frame: str, adv: dict[str, list[str]], lay: _Layout) -> None:
        """Puts the adverbials, the approach and an avoid phrase before the body (at most one) or after it."""
        pre, post = lay.pre, lay.post
        for kind in adv:
            # A lead-in never says "it" before the object is named.
            lead_ok = [a for a in adv[kind] if not any(w in a.split() for w in ("it", "them"))]
            if lay.pre_ok and not pre and lead_ok and self.coin(0.35):
                pre.append(self.pick(lead_ok))
            else:
                post.append(self.pick(adv[kind]))
        trailing = [a for a in ph.APPROACH_ADVERBS[self.approach] if not a.startswith("from ")] if self.approach else []
        clause_frames = ("lead", "tail", "gerund", "need")
        if self.approach_slot == "pre" and lay.pre_ok and not pre:
            assert self.approach is not None  # plan() sets an approach slot only for a stated approach
            pre.append(self.pick(ph.APPROACH_ADVERBS[self.approach]))
        elif self.approach_slot in ("pre", "post") or (self.approach_slot == "clause" and frame not in clause_frames):
            post.append(self.pick(trailing))
        lay.approach_clause = self.approach_slot == "clause" and frame in clause_frames
        avoid_pre = self.avoid_slot == "pre" and lay.pre_ok and not pre
        if self.avoid_slot == "pre" and not avoid_pre:
            self.avoid_slot = "post"
        if avoid_pre:
            pre.append(self.avoid_phrase(self.pick(ph.AVOID_ADVERBS)))
            self.avoid_done = True

    def _framed_body(self, lay: _Layout, ger: bool) -> str:
        """The contact clauses, after an approach clause and before an avoid clause where those are placed."""
        text = ""
        if lay.approach_clause:
            assert self.approach is not None  # an approach clause is placed only for a stated approach
            imp, gerund = self.pick(ph.APPROACH_CLAUSES[self.approach])
            text = (gerund if ger else imp).format(o=self.obj()) + " and "
        text += self._body(self.mentions, ger)
        if self.avoid_slot == "clause" and not self.avoid_done and self.mentions[-1].mood == "imp":
            forms = ph.AVOID_CLAUSES + (ph.AVOID_BARE_CLAUSES if lay.wrapper in ("", "please ") else ())
            text += self.pick((" and ", ", and ")) + self.avoid_phrase(self.pick(forms))
            self.avoid_done = True
        return text

    def _trail(self, lay: _Layout) -> str:
        """The phrases after the body, with the avoid phrase if nothing has said it yet."""
        items = list(lay.post)
        if self.avoid and not self.avoid_done:
            items.append(self.avoid_phrase(self.pick(ph.AVOID_ADVERBS)))
            self.avoid_done = True
        return "".join(", " + a for a in items)

    def _lead_frame(self, lay: _Layout) -> str:
        """'To use a mug, please hold ...': the intent (or the task) leads."""
        # A stated task either leads ("To pour tea from the teapot, ...") or follows the intent ("..., so you
        # can pour tea from it").
        vp = self.purpose_vp(indefinite=True) if self.coin(0.5) else self.intent_vp(indefinite=True)
        head = f"{self.pick(ph.LEADS).format(vp=vp)}, {lay.lead_in()}{lay.wrapper}{self._framed_body(lay, False)}"
        if self.task is not None and not self.task_used:
            head += self._close(head) + " " + self.pick(ph.TAILS[:4]).format(vp=self.purpose_vp())
        return head + self._trail(lay) + "."

    def _tail_frame(self, lay: _Layout) -> str:
        """'Hold ... to use it': the purpose follows the body."""
        text = f"{lay.lead_in()}{lay.wrapper}{self._framed_body(lay, False)}"
        # "..., not the blade, to use it": a comma closes an avoid phrase before the purpose.
        text += self._close(text) + " " + self.pick(ph.TAILS).format(vp=self.purpose_vp())
        return text + self._trail(lay) + ("?" if lay.wrapper == "could you " else ".")

    def _need_frame(self, lay: _Layout) -> str:
        """'I need to use the mug; please hold ...': a template around the body."""
        vp = self.purpose_vp(indefinite=True)
        return lay.template.format(vp=vp, body=self._framed_body(lay, False)) + self._trail(lay) + "."

    def _gerund_frame(self, lay: _Layout) -> str:
        """'Use the mug by holding ...'."""
        return f"{lay.lead_in()}{self.purpose_vp()} by {self._framed_body(lay, True)}" + self._trail(lay) + "."

    def _with_frame(self, lay: _Layout) -> str:
        """'Hold the mug with your thumb on ...'."""
        head = f"{lay.lead_in()}{self.intent_vp()} {self._body(self.mentions, False)}"
        tail = self._purpose_tail()
        return head + (self._close(head) if tail else "") + tail + self._trail(lay) + "."

    def _by_frame(self, lay: _Layout) -> str:
        """'Pick up the mug by its handle with your thumb ...'."""
        first = self.mentions[0]
        g, _ = self.group(first)
        det = self.pick(("the", self.possessive()))
        if self.f.action_id == "0001":
            v = self.pick(ph.GRAB_VERBS)
            self.used_verbs.add(v)
            head = f"{lay.lead_in()}{v} {self.obj()} by {det} {first.word}{first.inline} with {g}"
        else:
            head = f"{lay.lead_in()}{self.intent_vp()} by {det} {first.word}{first.inline} with {g}"
        rest = self._body(self.mentions[1:], False, first_done=True) if len(self.mentions) > 1 else ""
        tail = self._purpose_tail(force=self.f.action_id == "0001")
        return head + rest + (self._close(head + rest) if tail else "") + tail + self._trail(lay) + "."

    def _close(self, text: str) -> str:
        """A comma after a trailing avoid phrase ("... rather than the blade, to use it")."""
        return "," if self.after_part and text.endswith(self.after_part) else ""

    def _purpose_tail(self, force: bool = False) -> str:
        """' to drink from it' after a with- or by-frame (always for 'use', which the frame did not say)."""
        if self.task is not None and not self.task_used and (force or self.coin(0.6)):
            vp = self.purpose_vp()
        elif force:
            vp = self.intent_vp()
        else:
            return ""
        return " " + self.pick(("to {vp}", "so you can {vp}")).format(vp=vp)
