"""Putting contact information into words (the paper's "hand-object interaction information")."""

from __future__ import annotations

FINGER_WORDS = {
    "thumb": "thumb",
    "index": "forefinger",
    "middle": "middle finger",
    "ring": "ring finger",
    "little": "little finger",
    "palm": "palm",
}


def join_words(items: list[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    if not items:
        raise ValueError("nothing to join")
    if len(items) == 1:
        return items[0]
    return ", ".join(items[:-1]) + " and " + items[-1]


def contact_description(info, part_words: dict[str, str] | None = None) -> str:
    """The paper's descriptor, e.g. 'forefinger touches the trigger. thumb, middle finger ... touch the body.'."""
    part_words = part_words or {}
    clauses = []
    for part, fingers in info.by_part().items():
        names = [FINGER_WORDS.get(f, f) for f in fingers]
        verb = "touches" if len(names) == 1 else "touch"
        clauses.append(f"{join_words(names)} {verb} the {part_words.get(part, part.replace('_', ' '))}.")
    if not clauses:
        return "no finger touches the object."
    return " ".join(clauses)
