"""The synthesis pipeline that `dexgys synth human`, `dexgys retarget` and the dataset builder share.

Human grasps of one object over its intent variants (`human_records`); human grasp records with MANO
parameters turned into keypoints (`human_batch_with_mano`); HOIR over a batch of human grasps on any mix of
objects (`retarget_batch`); and the DexGYSNet-format records of the result with per-finger contacts
(`robot_records`). Objects come from a folder or are procedural, loaded once by an `ObjectStore`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from dexgys.objects import ObjectAsset, load_object
from dexgys.objects.loaders import oakink_ids
from dexgys.synthesis.geometry import ObjectCloud
from dexgys.synthesis.hoir import HOIR
from dexgys.synthesis.human import HumanGraspSynthesizer
from dexgys.synthesis.intents import IntentError, IntentVariant, variants_for
from dexgys.synthesis.mano import ManoError, has_mano_params, load_mano_model, mano_records
from dexgys.synthesis.records import HumanBatch, human_batch, robot_record

CONTACT_CLOUD = 4096  # object samples for per-finger part contacts
CLOUD_SEED = 11


def object_ids(root: str | Path) -> list[str]:
    """Ids of the objects in an OakInk-style folder."""
    return oakink_ids(root)


def human_records(
    synth: HumanGraspSynthesizer,
    obj: Any,
    grasps: int,
    seed: int,
    library: dict[str, dict[str, list[IntentVariant]]] | None = None,
) -> list[dict[str, Any]]:
    """Up to `grasps` human grasp records on one object, over its intent variants (none if it has none)."""
    try:
        vs = variants_for(obj.category, library=library, parts=list(obj.part_names))
    except IntentError:
        vs = []
    if not vs:
        return []
    return [g.to_record() for g in synth.synthesize_object(obj, grasps, seed=seed, variants=vs)]


class ObjectStore:
    """Loads objects of one folder on demand and keeps them (meshes, SDFs, clouds) for reuse."""

    def __init__(self, root: str | Path | None) -> None:
        self.root = None if root is None else Path(root)
        self._cache: dict[str, Any] = {}
        self._clouds: dict[tuple[str, int, int], ObjectCloud] = {}

    def put(self, obj: Any) -> ObjectStore:
        """Keep an object already in memory under its id (it is then never loaded); returns the store."""
        self._cache[obj.obj_id] = obj
        return self

    def get(self, obj_id: str, category: str | None = None) -> ObjectAsset:
        """The object with this id (from the folder, or a procedural id when no folder is given)."""
        if obj_id not in self._cache:
            self._cache[obj_id] = load_object(obj_id, root=self.root, category=category)
        return self._cache[obj_id]

    def cloud(self, obj_id: str, n: int, seed: int) -> ObjectCloud:
        """A cached surface sample of an object."""
        key = (obj_id, n, seed)
        if key not in self._clouds:
            self._clouds[key] = ObjectCloud.sample(self.get(obj_id), n, seed)
        return self._clouds[key]


def finger_contacts(
    hoir: HOIR,
    poses: Tensor,
    obj_ids: list[str],
    store: ObjectStore,
    threshold: float = 0.01,
    seed: int = CLOUD_SEED,
    chunk: int = 8,
) -> list[dict[str, str | None]]:
    """Per grasp, the part each robot finger touches (nearest part within `threshold`, else None)."""
    out: list[dict[str, str | None]] = []
    dist = finger_part_distance_list(hoir, poses, obj_ids, store, seed, chunk)
    for d, oid in zip(dist, obj_ids):
        parts = store.get(oid).part_names
        row: dict[str, str | None] = {}
        for fi, f in enumerate(hoir.robot.finger_names):
            m, p = d[fi].min(0)
            row[f] = parts[int(p)] if float(m) <= threshold else None
        out.append(row)
    return out


def finger_part_distance_list(
    hoir: HOIR, poses: Tensor, obj_ids: list[str], store: ObjectStore, seed: int = CLOUD_SEED, chunk: int = 8
) -> list[Tensor]:
    """Per grasp, distances [F, n_parts] from each robot finger's anchors to each part."""
    res: list[Tensor] = []
    for s in range(0, len(obj_ids), chunk):
        ids = obj_ids[s : s + chunk]
        clouds = [store.cloud(o, CONTACT_CLOUD, seed) for o in ids]
        n_parts = max(len(c.part_names) for c in clouds)
        pts = torch.stack([c.points for c in clouds]).to(poses)
        pid = torch.stack([c.part_ids for c in clouds]).to(poses.device)
        d = hoir.finger_part_distances(poses[s : s + chunk], pts, pid, n_parts)
        for k, c in enumerate(clouds):
            res.append(d[k, :, : len(c.part_names)])
    return res


def object_points(obj_ids: list[str], store: ObjectStore, n: int, seed: int) -> Tensor:
    """Each grasp's object cloud stacked [B, n, 3]."""
    return torch.stack([store.cloud(o, n, seed).points for o in obj_ids])


def retarget_batch(
    hoir: HOIR,
    batch: HumanBatch,
    store: ObjectStore,
    seed: int = 0,
    steps: tuple[int, ...] = (1, 2, 3),
    mode: str = "three_stage",
    progress: Callable[[int], None] | None = None,
) -> Tensor:
    """HOIR over every grasp of a human batch (any mix of objects); returns robot poses [B, 6 + J]."""
    ids = [r["obj_id"] for r in batch.records]
    for r in batch.records:
        store.get(r["obj_id"], r.get("cate_id"))
    op = object_points(ids, store, hoir.cfg.object_points, seed)
    return hoir.retarget_batched(batch.poses, batch.keypoints, op, steps, mode, progress)


def mano_missing(recs: list[Any]) -> list[int]:
    """Indices of the records that carry MANO parameters but no keypoints (HOIR needs keypoints)."""
    return [i for i, r in enumerate(recs) if has_mano_params(r) and r.get("keypoints") is None]


def human_batch_with_mano(
    recs: list[Any], source: str | Path, mano_model: str | Path | None = None, translation: str = "wrist"
) -> HumanBatch:
    """Human grasp records ready for HOIR; those with MANO parameters but no keypoints get them from `mano_model`.

    `translation`: "wrist" (OakInk: MANO's translation is the wrist's position) or "raw" (smplx: added to the
    model's output). Errors name `source`.
    """
    need = mano_missing(recs)
    if need:
        if mano_model is None:
            raise ManoError(
                f"{source}: {len(need)} record(s) (first: record {need[0]}) carry MANO parameters but "
                "no 'keypoints'; a MANO model (MANO_RIGHT.pkl or .npz) is needed to compute them"
            )
        recs = mano_records(
            recs, load_mano_model(mano_model), translation=translation, only_missing=True, source=source
        )
    return human_batch(recs, source)


def robot_records(hoir: HOIR, hand: str, batch: HumanBatch, poses: Tensor, store: ObjectStore) -> list[dict[str, Any]]:
    """DexGYSNet-format records of retargeted grasps (`retarget_batch`'s poses), with each finger's contact part."""
    ids = [r["obj_id"] for r in batch.records]
    contacts = finger_contacts(hoir, poses, ids, store)
    return [robot_record(r, hand, poses[i].tolist(), contacts[i], i) for i, r in enumerate(batch.records)]
