"""End-to-end helpers: objects from a folder, human synthesis over many objects, HOIR over record files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from dexgys.synthesis.geometry import ObjectCloud
from dexgys.synthesis.hoir import HOIR
from dexgys.synthesis.records import HumanBatch

CONTACT_CLOUD = 4096   # object samples for per-finger part contacts
CLOUD_SEED = 11


def object_ids(root: str | Path) -> list[str]:
    """Ids of the objects in an OakInk-style folder."""
    from dexgys.objects.loaders import oakink_ids
    return oakink_ids(root)


class ObjectStore:
    """Loads objects of one folder on demand and keeps them (meshes, SDFs, clouds) for reuse."""

    def __init__(self, root: str | Path | None) -> None:
        self.root = None if root is None else Path(root)
        self._cache: dict[str, Any] = {}
        self._clouds: dict[tuple[str, int, int], ObjectCloud] = {}

    def get(self, obj_id: str, category: str | None = None):  # type: ignore[no-untyped-def]
        """The object with this id (from the folder, or a procedural id when no folder is given)."""
        if obj_id not in self._cache:
            from dexgys.objects import load_object
            self._cache[obj_id] = load_object(obj_id, root=self.root, category=category)
        return self._cache[obj_id]

    def cloud(self, obj_id: str, n: int, seed: int) -> ObjectCloud:
        """A cached surface sample of an object."""
        key = (obj_id, n, seed)
        if key not in self._clouds:
            self._clouds[key] = ObjectCloud.sample(self.get(obj_id), n, seed)
        return self._clouds[key]


def finger_contacts(hoir: HOIR, poses: Tensor, obj_ids: list[str], store: ObjectStore,
                    threshold: float = 0.01, seed: int = CLOUD_SEED, chunk: int = 8) -> list[dict[str, str | None]]:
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


def finger_part_distance_list(hoir: HOIR, poses: Tensor, obj_ids: list[str], store: ObjectStore,
                              seed: int = CLOUD_SEED, chunk: int = 8) -> list[Tensor]:
    """Per grasp, distances [F, n_parts] from each robot finger's anchors to each part."""
    res: list[Tensor] = []
    for s in range(0, len(obj_ids), chunk):
        ids = obj_ids[s:s + chunk]
        clouds = [store.cloud(o, CONTACT_CLOUD, seed) for o in ids]
        n_parts = max(len(c.part_names) for c in clouds)
        pts = torch.stack([c.points for c in clouds]).to(poses)
        pid = torch.stack([c.part_ids for c in clouds]).to(poses.device)
        d = hoir.finger_part_distances(poses[s:s + chunk], pts, pid, n_parts)
        for k, c in enumerate(clouds):
            res.append(d[k, :, :len(c.part_names)])
    return res


def object_points(obj_ids: list[str], store: ObjectStore, n: int, seed: int) -> Tensor:
    """Each grasp's object cloud stacked [B, n, 3]."""
    return torch.stack([store.cloud(o, n, seed).points for o in obj_ids])


def retarget_batch(hoir: HOIR, batch: HumanBatch, store: ObjectStore, seed: int = 0,
                   steps: tuple[int, ...] = (1, 2, 3), mode: str = "three_stage",
                   progress: Callable[[int], None] | None = None) -> Tensor:
    """HOIR over every grasp of a human batch (any mix of objects); returns robot poses [B, 6 + J]."""
    ids = [r["obj_id"] for r in batch.records]
    for r in batch.records:
        store.get(r["obj_id"], r.get("cate_id"))
    op = object_points(ids, store, hoir.cfg.object_points, seed)
    return hoir.retarget_batched(batch.poses, batch.keypoints, op, steps, mode, progress)
