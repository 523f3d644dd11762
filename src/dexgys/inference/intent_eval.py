"""What a query's sentence asks for, and the intent scores of a model's grasps: named contacts, approach, swap.

A query's named contacts and approach come from the dataset's extras (what the sentence was written to say:
`stated`, or the contact information a sentence names), else from reading the sentence itself
(`dexgys.language.parse_guidance`, for sentences written by people). The swap test asks whether a sentence changes
the grasp the way it says: for each query, the grasps made (same object, same seed) for another sentence of the
same object that names other contacts should be farther from the query's own targets than the query's grasps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from dexgys.data.dataset import record_key
from dexgys.language import parse_guidance
from dexgys.metrics.intent import approach_scores, named_contact_scores, set_distance


@dataclass(frozen=True)
class QueryIntent:
    """What one sentence asks: (finger, part) contacts, and the approach (None: not stated)."""

    named: tuple[tuple[str, str], ...]
    approach: str | None = None


def query_intent(ds: Any, index: int, text: str | None = None) -> QueryIntent:
    """The intent of record `index`'s sentence (or of `text`, read from the words, for another sentence)."""
    rec = ds.records[index]
    extra = ds.extras.get(record_key(rec), {}) if text is None else {}
    stated = extra.get("stated")
    if stated is not None:
        named = tuple((f, p) for p, fingers in stated.get("mentions", []) for f in fingers)
        return QueryIntent(named=tuple(sorted(set(named))), approach=stated.get("approach"))
    if "contacts" in extra:
        # Sentences of builds before `stated` name exactly the record's contact information.
        return QueryIntent(named=tuple(sorted((f, p) for f, p in extra["contacts"].items() if p is not None)))

    obj = ds.object(rec.obj_id)
    parsed = parse_guidance(text if text is not None else rec.guidance, obj.part_names, rec.cate_id)
    named = tuple((f, p) for p, fingers in parsed.mentions for f in fingers)
    return QueryIntent(named=tuple(sorted(set(named))), approach=parsed.approach)


def intent_scores(hand: Any, poses: Tensor, obj: Any, intent: QueryIntent) -> dict[str, list[float]]:
    """Per grasp: share of named contacts held (nan: none named), all held (0/1), approach right (if stated)."""
    share, all_held = named_contact_scores(hand, poses, obj, intent.named)
    out = {"named_share": share.tolist(), "named_all": all_held.astype(float).tolist() if intent.named else []}
    if not intent.named:
        out["named_share"] = []
    out["approach_ok"] = approach_scores(hand, poses, intent.approach).astype(float).tolist() if intent.approach else []
    return out


def partner(
    ds: Any, qs: Sequence[tuple[int, str, list[int]]], k: int, among: Sequence[tuple[int, str, list[int]]] | None = None
) -> int | None:
    """Index into `among` (default `qs`) of another query of qs[k]'s object whose sentence names the most
    different contacts."""
    among = qs if among is None else among
    first = qs[k][0]
    own = set(query_intent(ds, first).named)
    obj_id = ds.records[first].obj_id
    best, best_score = None, 0.0
    for j, (other, text, _) in enumerate(among):
        if other == first or ds.records[other].obj_id != obj_id or text == qs[k][1]:
            continue
        theirs = set(query_intent(ds, other).named)
        union = own | theirs
        score = 1.0 - len(own & theirs) / len(union) if union else 0.0
        if score > best_score:
            best, best_score = j, score
    return best


def swap_test(
    gen: Any,
    ds: Any,
    qs: Sequence[tuple[int, str, list[int]]],
    n: int,
    seed: int,
    generate_kw: dict[str, Any],
    chamfer: Callable[[Tensor, Tensor], Tensor],
    contact_gap: Callable[[Tensor, Tensor, Any], Tensor],
    progress: Callable[[int, int], None] | None = None,
    among: Sequence[tuple[int, str, list[int]]] | None = None,
) -> dict[str, Any]:
    """Own sentence against a partner sentence of the same object, same seed: which grasps are nearer the targets.

    Partners are looked for among `among` (default `qs`): an evaluation of a subsample of the queries passes
    all of them, since a subsample rarely holds two sentences of one object.

    `chamfer(poses, targets)` and `contact_gap(poses, targets, obj)` give each grasp's distance to its nearest
    target (the evaluation's CD and Con.); the targets are the records that carry the query's own sentence.
    Returns the share of pairs where the own sentence's grasps are nearer (by CD, by Con.) and the mean distance
    between the two sets of grasps (root translation cm, rotation degrees).
    """
    hand = gen.hand
    rows: list[dict[str, Any]] = []  # JSON rows: query index, partner sentence, distances
    for k, (first, text, _) in enumerate(qs):
        j = partner(ds, qs, k, among)
        if progress:
            progress(k + 1, len(qs))
        if j is None:
            continue
        rec = ds.records[first]
        obj = ds.object(rec.obj_id)
        own_targets = [i for i, r in enumerate(ds.records) if r.obj_id == rec.obj_id and r.guidance == text]
        targets = torch.tensor([ds.records[i].dex_grasp for i in own_targets], dtype=hand.dtype)
        a = gen.generate(obj, text, n=n, seed=seed + k, **generate_kw).poses.to(hand.dtype)
        other = (qs if among is None else among)[j][1]
        b = gen.generate(obj, other, n=n, seed=seed + k, **generate_kw).poses.to(hand.dtype)
        cd_a, cd_b = float(chamfer(a, targets).mean()), float(chamfer(b, targets).mean())
        con_a, con_b = float(contact_gap(a, targets, obj).mean()), float(contact_gap(b, targets, obj).mean())
        rows.append(
            {
                "query": k,
                "partner": other,
                "cd_own": cd_a,
                "cd_other": cd_b,
                "con_own": con_a,
                "con_other": con_b,
                **set_distance(a, b),
            }
        )
    if not rows:
        return {"pairs": 0}
    return {
        "pairs": len(rows),
        "own_nearer_cd": float(np.mean([r["cd_own"] < r["cd_other"] for r in rows])),
        "own_nearer_con": float(np.mean([r["con_own"] < r["con_other"] for r in rows])),
        "set_translation_cm": float(np.mean([r["translation_cm"] for r in rows])),
        "set_rotation_deg": float(np.mean([r["rotation_deg"] for r in rows])),
        "rows": rows,
    }
