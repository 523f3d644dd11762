"""The resumable file of human synthesis over an object folder (`dexgys synth human`): format, resume, writing.

The file is one JSON object: `format`, the `settings` it was made with, the objects `done` (in the plan's
order) and their `grasps`. It is rewritten atomically after every object, so a killed run resumes with the
objects done so far; a file made with other settings is never extended.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dexgys.synthesis.human import SynthesisConfig
from dexgys.synthesis.parallel import ObjectSpec, synthesize_objects
from dexgys.synthesis.records import RecordError, write_json_atomic

HUMAN_FORMAT = "dexgys-human-grasps/1"


class HumanFileError(RecordError):
    """An existing human-grasp file that cannot be resumed; `reason`: "json" (unreadable) or "settings" (others)."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


def human_settings(
    grasps_per_object: int, seed: int, config: SynthesisConfig, intents: str | Path | None = None
) -> dict[str, Any]:
    """The settings a human-grasp file records: a file resumes only under the same ones."""
    return {
        "grasps_per_object": grasps_per_object,
        "seed": seed,
        "candidates": config.candidates,
        "iterations": config.iterations,
        "intents": str(intents) if intents else None,
    }


class HumanGraspFile:
    """A human-grasp file being written: a new one, or an existing one with the same settings (resumed)."""

    def __init__(self, path: Path, settings: dict[str, Any]) -> None:
        self.path = path
        self.doc: dict[str, Any] = {"format": HUMAN_FORMAT, "settings": settings, "done": [], "grasps": []}
        if path.exists():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise HumanFileError(f"{path}: exists but is not valid JSON ({exc})", "json") from exc
            if not (isinstance(old, dict) and old.get("settings") == settings):
                raise HumanFileError(f"{path}: exists with other settings", "settings")
            self.doc = old
        self._by_obj: dict[str, list[dict[str, Any]]] = {oid: [] for oid in self.doc["done"]}
        for g in self.doc["grasps"]:
            self._by_obj.setdefault(g["obj_id"], []).append(g)
        self._rank: dict[str, int] = {}

    @property
    def done(self) -> list[str]:
        """Ids of the objects done, in the plan's order."""
        return self.doc["done"]

    @property
    def grasps(self) -> list[dict[str, Any]]:
        """The grasp records of the objects done."""
        return self.doc["grasps"]

    def todo(self, plan: list[tuple[str, str]]) -> list[tuple[str, str]]:
        """The (obj_id, category) pairs of `plan` not done yet; the file lists objects in the plan's order."""
        self._rank = {oid: k for k, (oid, _) in enumerate(plan)}
        return [(o, c) for o, c in plan if o not in self._by_obj]

    def save(self, obj_id: str, records: list[dict[str, Any]]) -> None:
        """Add one object's grasps and rewrite the file."""
        # Objects finish in any order; the file always lists them in the plan's order.
        self._by_obj[obj_id] = records
        done = sorted(self._by_obj, key=lambda o: self._rank.get(o, len(self._rank)))
        self.doc["done"] = done
        self.doc["grasps"] = [g for o in done for g in self._by_obj[o]]
        write_json_atomic(self.path, self.doc)


def synthesize_into(
    file: HumanGraspFile,
    todo: list[tuple[str, str]],
    objects_dir: str | Path,
    grasps_per_object: int,
    seed: int = 0,
    config: SynthesisConfig | None = None,
    workers: int = 1,
    intents: str | Path | None = None,
    on_saved: Callable[[HumanGraspFile], None] | None = None,
) -> None:
    """Human grasps for the objects of `todo` (from `file.todo`), each saved to `file` as soon as it is done."""
    saved = on_saved or (lambda f: None)

    def save(i: int, recs: list[dict[str, Any]]) -> None:
        file.save(todo[i][0], recs)
        saved(file)

    specs = [ObjectSpec(o, root=str(objects_dir), category=c) for o, c in todo]
    synthesize_objects(
        specs, grasps_per_object, seed=seed, config=config, workers=workers, intents=intents, on_done=save
    )
