"""The intent library: per object category, DexGYSNet's four intents as contact specs with a grasp type."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

from dexgys.config import parse_toml
from dexgys.errors import DexgysError
from dexgys.objects.generator import category_table

INTENTS = {"use": "0001", "hold": "0002", "lift": "0003", "handover": "0004"}
INTENT_WORDS = {"use": "use", "hold": "hold", "lift": "lift up", "handover": "hand over"}
FINGERS = ("thumb", "index", "middle", "ring", "little", "palm")
SEGMENTS = ("proximal", "middle", "distal", "palm")
GRASP_TYPES = ("power_wrap", "precision_pinch", "tripod", "hook", "lateral_pinch", "index_press")
APPROACHES = ("any", "side", "top", "bottom")


class IntentError(DexgysError, ValueError):
    """A malformed intent library entry (the message names the file, the entry and the field)."""


@dataclass(frozen=True)
class Contact:
    """Fingers (or "palm") that must touch a part, with the finger segments allowed to make the contact."""

    fingers: tuple[str, ...]
    part: str
    segments: tuple[str, ...] = ()


@dataclass(frozen=True)
class IntentVariant:
    """One way of grasping a category for an intent."""

    category: str
    intent: str
    name: str
    grasp: str
    contacts: tuple[Contact, ...]
    place: str
    approach: str = "any"
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def action_id(self) -> str:
        """DexGYSNet / OakInk action id ("0001" use ... "0004" hand over)."""
        return INTENTS[self.intent]

    @property
    def key(self) -> str:
        """Stable identifier "category/intent/name"."""
        return f"{self.category}/{self.intent}/{self.name}"

    def finger_parts(self) -> dict[str, str]:
        """The part each specified finger must touch."""
        return {f: c.part for c in self.contacts for f in c.fingers}


def _parse_variant(src: str, category: str, intent: str, i: int, entry: dict, parts: list[str] | None) -> IntentVariant:
    where = f"{src}: {category}.{intent}[{i}]"
    if not isinstance(entry, dict):
        raise IntentError(f"{where}: expected a table, got {type(entry).__name__}")
    for key in ("name", "grasp", "contacts"):
        if key not in entry:
            raise IntentError(f"{where}: missing field {key!r}")
    grasp = entry["grasp"]
    if grasp not in GRASP_TYPES:
        raise IntentError(f"{where}: grasp {grasp!r} is not one of {list(GRASP_TYPES)}")
    approach = entry.get("approach", "any")
    if approach not in APPROACHES:
        raise IntentError(f"{where}: approach {approach!r} is not one of {list(APPROACHES)}")
    contacts = []
    if not isinstance(entry["contacts"], list) or not entry["contacts"]:
        raise IntentError(f"{where}: contacts must be a non-empty list")
    seen: set[str] = set()
    for j, c in enumerate(entry["contacts"]):
        cw = f"{where}.contacts[{j}]"
        if not isinstance(c, dict) or "fingers" not in c or "part" not in c:
            raise IntentError(f"{cw}: needs fields 'fingers' and 'part'")
        fingers = tuple(c["fingers"])
        bad = [f for f in fingers if f not in FINGERS]
        if bad or not fingers:
            raise IntentError(f"{cw}: fingers {list(fingers)} must be a non-empty subset of {list(FINGERS)}")
        dup = seen.intersection(fingers)
        if dup:
            raise IntentError(f"{cw}: fingers {sorted(dup)} are listed in two contacts")
        seen.update(fingers)
        segs = tuple(c.get("segments", ()))
        badseg = [s for s in segs if s not in SEGMENTS]
        if badseg:
            raise IntentError(f"{cw}: segments {badseg} must be among {list(SEGMENTS)}")
        if parts is not None and c["part"] not in parts:
            raise IntentError(f"{cw}: part {c['part']!r} is not a part of {category} ({parts})")
        contacts.append(Contact(fingers, str(c["part"]), segs))
    place = entry.get("place", contacts[0].part)
    if parts is not None and place not in parts:
        raise IntentError(f"{where}: place {place!r} is not a part of {category} ({parts})")
    known = {"name", "grasp", "contacts", "place", "approach"}
    return IntentVariant(
        category,
        intent,
        str(entry["name"]),
        grasp,
        tuple(contacts),
        place,
        approach,
        {k: v for k, v in entry.items() if k not in known},
    )


def parse_library(
    text: str, source: str = "<intents>", category_parts: dict[str, list[str]] | None = None
) -> dict[str, dict[str, list[IntentVariant]]]:
    """Parse an intent-library TOML text into {category: {intent: [variants]}}; errors name the entry."""
    doc = parse_toml(text, source, IntentError)  # variants keep unknown fields in `extra`: checked by hand below
    lib: dict[str, dict[str, list[IntentVariant]]] = {}
    for cat, table in doc.items():
        parts = None if category_parts is None else category_parts.get(cat)
        if category_parts is not None and parts is None:
            raise IntentError(f"{source}: unknown category {cat!r} (known: {sorted(category_parts)})")
        if not isinstance(table, dict):
            raise IntentError(f"{source}: {cat} must be a table of intents")
        lib[cat] = {}
        for intent, entries in table.items():
            if intent not in INTENTS:
                raise IntentError(f"{source}: {cat}.{intent}: intent must be one of {list(INTENTS)}")
            if not isinstance(entries, list):
                raise IntentError(f"{source}: {cat}.{intent} must be an array of tables ([[{cat}.{intent}]])")
            variants = [_parse_variant(source, cat, intent, i, e, parts) for i, e in enumerate(entries)]
            names = [v.name for v in variants]
            if len(set(names)) != len(names):
                raise IntentError(f"{source}: {cat}.{intent}: variant names repeat: {names}")
            lib[cat][intent] = variants
    return lib


def _category_parts() -> dict[str, list[str]]:
    return {c: list(t["parts"]) for c, t in category_table().items()}


@lru_cache(maxsize=4)
def _load(path: str | None) -> dict[str, dict[str, list[IntentVariant]]]:
    if path is None:
        text = resources.files("dexgys.synthesis").joinpath("intents.toml").read_text()
        return parse_library(text, "dexgys/synthesis/intents.toml", _category_parts())
    p = Path(path)
    if not p.is_file():
        raise IntentError(f"{p}: intent library file not found")
    return parse_library(p.read_text(), str(p), None)


def load_intents(path: str | Path | None = None) -> dict[str, dict[str, list[IntentVariant]]]:
    """The intent library (the packaged one, or a user TOML file in the same format)."""
    return _load(None if path is None else str(path))


def variants_for(
    category: str, intent: str | None = None, library: dict | None = None, parts: list[str] | None = None
) -> list[IntentVariant]:
    """All variants for a category (optionally one intent), keeping those whose parts the object has."""
    lib = library if library is not None else load_intents()
    if category not in lib:
        raise IntentError(f"no intents for category {category!r}; the library covers {sorted(lib)}")
    if intent is not None and intent not in INTENTS:
        inv = {v: k for k, v in INTENTS.items()}
        if intent in inv:
            intent = inv[intent]
        else:
            raise IntentError(f"intent {intent!r} must be one of {list(INTENTS)} or an action id")
    out = [v for i, vs in lib[category].items() if intent in (None, i) for v in vs]
    if parts is not None:
        out = [v for v in out if v.place in parts and all(c.part in parts for c in v.contacts)]
    return out
