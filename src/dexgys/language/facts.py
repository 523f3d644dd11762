"""The measured facts of one grasp that a guidance sentence may state (the dataset builder fills them in)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from dexgys.data.records import ACTIONS
from dexgys.language.guidance import GuidanceError

FINGERS = ("thumb", "index", "middle", "ring", "little", "palm")
DIGITS = FINGERS[:5]  # the fingers proper: a count of "fingers" never includes the palm
GRASP_TYPES = ("power_wrap", "precision_pinch", "tripod", "hook", "lateral_pinch", "index_press")
APPROACHES = ("above", "below", "side")
STATED_KEYS = ("approach", "grasp_type", "finger_count", "tips", "avoid", "task")


def finger_order(fingers: Iterable[str]) -> tuple[str, ...]:
    """The fingers in hand order (thumb .. little, then palm), without repeats."""
    wanted = set(fingers)
    unknown = wanted - set(FINGERS)
    if unknown:
        raise GuidanceError(f"unknown finger names {sorted(unknown)}; expected among {FINGERS}")
    return tuple(f for f in FINGERS if f in wanted)


@dataclass(frozen=True)
class GraspFacts:
    """What was measured on one grasp: contacts per part, tip-only fingers, grasp type, approach, untouched parts.

    `by_part` maps part -> fingers touching it (stored in hand order); a finger touches at most one part.
    `tips_only` is reduced to the touching fingers proper (a palm has no tip). `part_words` gets a default
    wording (underscores -> spaces) for every part named in `by_part` or `avoid`.
    """

    category: str
    action_id: str
    by_part: Mapping[str, tuple[str, ...]]
    tips_only: frozenset[str] = frozenset()
    grasp_type: str | None = None
    approach: str | None = None
    avoid: tuple[str, ...] = ()
    part_words: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.action_id not in ACTIONS:
            raise GuidanceError(f"unknown action_id {self.action_id!r}; expected one of {sorted(ACTIONS)}")
        if not self.category:
            raise GuidanceError("empty category")
        by_part = {str(p): finger_order(fs) for p, fs in self.by_part.items()}
        by_part = {p: fs for p, fs in by_part.items() if fs}
        if not by_part:
            raise GuidanceError(f"no contact information to describe for {self.category!r}")
        seen: dict[str, str] = {}
        for p, fs in by_part.items():
            for f in fs:
                if f in seen:
                    raise GuidanceError(f"finger {f!r} touches both {seen[f]!r} and {p!r}")
                seen[f] = p
        if self.grasp_type is not None and self.grasp_type not in GRASP_TYPES:
            raise GuidanceError(f"unknown grasp_type {self.grasp_type!r}; expected one of {GRASP_TYPES} or None")
        if self.approach is not None and self.approach not in APPROACHES:
            raise GuidanceError(f"unknown approach {self.approach!r}; expected one of {APPROACHES} or None")
        avoid = tuple(dict.fromkeys(str(a) for a in self.avoid))
        touched = [a for a in avoid if a in by_part]
        if touched:
            raise GuidanceError(f"parts {touched} are touched, so they cannot be avoided")
        tips = frozenset(f for f in finger_order(self.tips_only) if f in seen and f != "palm")
        words = {str(k): str(v) for k, v in self.part_words.items()}
        for p in (*by_part, *avoid):
            words.setdefault(p, p.replace("_", " "))
        object.__setattr__(self, "by_part", by_part)
        object.__setattr__(self, "avoid", avoid)
        object.__setattr__(self, "tips_only", tips)
        object.__setattr__(self, "part_words", words)

    @property
    def touching(self) -> tuple[str, ...]:
        """Every finger (and the palm) that touches the object, in hand order."""
        return finger_order(f for fs in self.by_part.values() for f in fs)

    @property
    def digits(self) -> tuple[str, ...]:
        """The touching fingers proper (no palm), in hand order."""
        return tuple(f for f in self.touching if f != "palm")

    @property
    def main_part(self) -> str:
        """The part most fingers touch (the first such part on a tie)."""
        parts = list(self.by_part)
        return max(parts, key=lambda p: (len(self.by_part[p]), -parts.index(p)))
