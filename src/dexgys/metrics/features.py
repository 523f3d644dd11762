"""Table 1's distribution metrics with networks trained here: `P-FID (dexgys PointNet)` and `FID (dexgys CNN)`.

The paper's P-FID takes Point-E's PointNet++ features of hand + object clouds and its FID Inception features of
renders; neither set of weights can be had here, so these use the small networks of `feature_nets` trained on the
DexGYSNet-format training split (docs/metrics_features.md). Their values are comparable only among runs that use
the same shipped weights, never with the paper's numbers.

Typical use, once per evaluation stage (poses [N, 6+J] in each object's frame, one ObjectAsset per pose)::

    t1 = Table1Features(hand)
    ref = t1.statistics(gt_poses, gt_objects)              # the ground-truth set, once
    t1.distances_to(ref, pred_poses, pred_objects)         # {"pfid_dexgys": ..., "fid_dexgys": ...}
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import Tensor

from dexgys.metrics.clouds import CLOUD_POINTS, label_points, object_points
from dexgys.metrics.feature_nets import CloudPointNet, FeatureNets, RenderCNN, load_feature_nets
from dexgys.metrics.frechet import feature_statistics, frechet_distance
from dexgys.metrics.renders import RENDER_POINTS, RESOLUTION, render_points

if TYPE_CHECKING:
    from dexgys.hands import HandModel

PFID_KEY = "pfid_dexgys"
FID_KEY = "fid_dexgys"
METRIC_NAMES = {PFID_KEY: "P-FID (dexgys PointNet)", FID_KEY: "FID (dexgys CNN)"}
Statistics = dict[str, tuple[np.ndarray, np.ndarray]]


def _as_poses(poses: Tensor | np.ndarray | Sequence[Any]) -> Tensor:
    """Poses as one float32 [N, D] tensor (from a tensor, an array or a list of [D] vectors)."""
    if isinstance(poses, Tensor):
        out = poses.detach().to(device="cpu", dtype=torch.float32)
    elif isinstance(poses, np.ndarray):
        out = torch.as_tensor(poses, dtype=torch.float32)
    elif len(poses) == 0:
        out = torch.zeros(0, 0)
    else:
        out = torch.stack([torch.as_tensor(p, dtype=torch.float32).reshape(-1) for p in poses])
    if out.ndim != 2:
        raise ValueError(f"poses must be [N, 6+J], got shape {tuple(out.shape)}")
    return out


def _as_objects(objects: Any, n: int) -> list[Any]:
    """One object per pose: a single ObjectAsset is repeated, a sequence must have one entry per pose."""
    if hasattr(objects, "sample_points"):
        return [objects] * n
    objs = list(objects)
    if len(objs) != n:
        raise ValueError(f"{len(objs)} objects for {n} poses: pass one object per pose, or a single object")
    return objs


def split_pairs(pairs: Sequence[tuple[Any, Any]]) -> tuple[Tensor, list[Any]]:
    """(poses [N, D], objects [N]) of a list of (pose, ObjectAsset) pairs."""
    return _as_poses([p for p, _ in pairs]), [o for _, o in pairs]


class Table1Features:
    """Features and Frechet distances of grasp sets under the shipped dexgys PointNet and CNN (deterministic, CPU)."""

    def __init__(
        self,
        hand: HandModel,
        nets: FeatureNets | None = None,
        batch_size: int = 128,
        seed: int = 0,
        allow_other_hand: bool = False,
    ) -> None:
        self.hand = hand
        self.nets = nets if nets is not None else load_feature_nets()
        trained_on = self.nets.config.get("hand", "shadow")
        if getattr(hand, "name", None) != trained_on and not allow_other_hand:
            raise ValueError(
                f"the feature networks were trained on the {trained_on!r} hand, not "
                f"{getattr(hand, 'name', None)!r}; pass allow_other_hand=True to use them anyway"
            )
        self.batch_size = int(batch_size)
        self.seed = int(seed)
        self.cloud_points = int(self.nets.config.get("cloud_points", CLOUD_POINTS))
        self.render_points = int(self.nets.config.get("render_points", RENDER_POINTS))
        self.resolution = int(self.nets.config.get("resolution", RESOLUTION))

    @property
    def weights_id(self) -> str:
        """Id (SHA-256 prefix) of the feature networks' weights: record it beside every distance reported."""
        return self.nets.weights_id

    # ----- inputs ------------------------------------------------------------------------------------------------
    def _chunks(self, poses: Tensor, objs: list[Any]) -> Iterator[tuple[np.ndarray, list[tuple[Any, slice]]]]:
        """Chunks of at most batch_size indices, grouped by object: (indices, [(object, slice in chunk)]).

        Objects are told apart by identity (the same ObjectAsset instance), never by id string, so two different
        meshes that share an id are not mixed up; pass one instance per object to have it sampled once.
        """
        keys = [id(o) for o in objs]
        first: dict[int, int] = {}
        for i, k in enumerate(keys):
            first.setdefault(k, i)
        # Stable order by each object's first appearance: every group is contiguous, results do not depend on ids.
        order = np.array(sorted(range(len(objs)), key=lambda i: (first[keys[i]], i)), dtype=np.int64)
        for s in range(0, len(order), self.batch_size):
            idx = order[s : s + self.batch_size]
            groups: list[tuple[Any, slice]] = []
            start = 0
            for j in range(1, len(idx) + 1):
                if j == len(idx) or keys[idx[j]] != keys[idx[start]]:
                    groups.append((objs[idx[start]], slice(start, j)))
                    start = j
            yield idx, groups

    def _object_samples(self, cache: dict[int, tuple[Tensor, Tensor]], obj: Any, like: Tensor) -> tuple[Tensor, Tensor]:
        if id(obj) not in cache:
            cache[id(obj)] = (
                object_points(obj, self.cloud_points, self.seed, like),
                object_points(obj, self.render_points, self.seed, like),
            )
        return cache[id(obj)]

    def inputs(self, poses: Tensor | np.ndarray | Sequence[Any], objects: Any) -> tuple[Tensor, Tensor]:
        """The network inputs of N grasps, in input order: clouds [N, 2n, 4] and renders [N, 6, R, R]."""
        pose = _as_poses(poses)
        objs = _as_objects(objects, pose.shape[0])
        cache: dict[int, tuple[Tensor, Tensor]] = {}
        clouds, renders, order = [], [], []
        for idx, groups in self._chunks(pose, objs):
            got = self._chunk_inputs(pose[torch.from_numpy(idx)], groups, cache, (PFID_KEY, FID_KEY))
            clouds.append(got[PFID_KEY])
            renders.append(got[FID_KEY])
            order.append(idx)
        inv = torch.from_numpy(np.argsort(np.concatenate(order)))
        return torch.cat(clouds)[inv], torch.cat(renders)[inv]

    def _chunk_inputs(
        self,
        pose: Tensor,
        groups: list[tuple[Any, slice]],
        cache: dict[int, tuple[Tensor, Tensor]],
        keys: Sequence[str],
    ) -> dict[str, Tensor]:
        """Network inputs of one chunk (whose poses are grouped by object) for the metrics in `keys`."""
        out: dict[str, Tensor] = {}
        if PFID_KEY in keys:
            hand_pts = self.hand.surface_points(pose, n=self.cloud_points, seed=self.seed).to(torch.float32)
            out[PFID_KEY] = torch.cat(
                [label_points(self._object_samples(cache, obj, hand_pts)[0], hand_pts[sl]) for obj, sl in groups]
            )
        if FID_KEY in keys:
            hand_pts = self.hand.surface_points(pose, n=self.render_points, seed=self.seed).to(torch.float32)
            out[FID_KEY] = torch.cat(
                [
                    render_points(self._object_samples(cache, obj, hand_pts)[1], hand_pts[sl], self.resolution)
                    for obj, sl in groups
                ]
            )
        return out

    # ----- features ----------------------------------------------------------------------------------------------
    @torch.inference_mode()
    def features(
        self, poses: Tensor | np.ndarray | Sequence[Any], objects: Any, keys: Sequence[str] = tuple(METRIC_NAMES)
    ) -> dict[str, np.ndarray]:
        """Features of N grasps per metric key: {"pfid_dexgys": [N, 256], "fid_dexgys": [N, 256]} (float64)."""
        unknown = set(keys) - set(METRIC_NAMES)
        if unknown:
            raise ValueError(f"unknown metric keys {sorted(unknown)}; known: {list(METRIC_NAMES)}")
        pose = _as_poses(poses)
        if pose.shape[0] == 0:
            raise ValueError("no grasps to compute features of")
        objs = _as_objects(objects, pose.shape[0])
        nets: dict[str, CloudPointNet | RenderCNN] = {PFID_KEY: self.nets.pointnet, FID_KEY: self.nets.cnn}
        out: dict[str, np.ndarray] = {}
        cache: dict[int, tuple[Tensor, Tensor]] = {}
        for idx, groups in self._chunks(pose, objs):
            got = self._chunk_inputs(pose[torch.from_numpy(idx)], groups, cache, keys)
            for k in keys:
                # 32 inputs at a time keep the activations in cache (faster on a CPU); in eval mode every input
                # is computed on its own, so the chunking does not change what is computed.
                f = torch.cat([nets[k].features(x) for x in got[k].split(32)]).double().numpy()
                if k not in out:
                    out[k] = np.zeros((pose.shape[0], f.shape[1]))
                out[k][idx] = f
        return out

    def statistics(
        self, poses: Tensor | np.ndarray | Sequence[Any], objects: Any, keys: Sequence[str] = tuple(METRIC_NAMES)
    ) -> Statistics:
        """Per metric key, the (mean, covariance) of the features of N >= 2 grasps (to reuse as a reference)."""
        return {k: feature_statistics(f) for k, f in self.features(poses, objects, keys).items()}

    @staticmethod
    def distances_between(stats_a: Statistics, stats_b: Statistics) -> dict[str, float]:
        """Per metric key present in both, the Frechet distance between two sets' statistics."""
        return {k: frechet_distance(*stats_a[k], *stats_b[k]) for k in METRIC_NAMES if k in stats_a and k in stats_b}

    def distances_to(
        self, reference: Statistics, poses: Tensor | np.ndarray | Sequence[Any], objects: Any
    ) -> dict[str, float]:
        """Per metric key in `reference` (precomputed statistics), the distance of a grasp set to it."""
        return self.distances_between(reference, self.statistics(poses, objects, [k for k in reference]))

    def distances(
        self,
        poses_a: Tensor | np.ndarray | Sequence[Any],
        objects_a: Any,
        poses_b: Tensor | np.ndarray | Sequence[Any],
        objects_b: Any,
        keys: Sequence[str] = tuple(METRIC_NAMES),
    ) -> dict[str, float]:
        """{"pfid_dexgys", "fid_dexgys"} between grasp sets A and B (each: poses [N, 6+J], one object per pose)."""
        return self.distances_between(
            self.statistics(poses_a, objects_a, keys), self.statistics(poses_b, objects_b, keys)
        )

    def pair_distances(
        self, pairs_a: Sequence[tuple[Any, Any]], pairs_b: Sequence[tuple[Any, Any]]
    ) -> dict[str, float]:
        """As `distances`, for two lists of (pose [6+J], ObjectAsset) pairs."""
        return self.distances(*split_pairs(pairs_a), *split_pairs(pairs_b))


def table1_distances(
    hand: HandModel,
    poses_a: Tensor | np.ndarray | Sequence[Any],
    objects_a: Any,
    poses_b: Tensor | np.ndarray | Sequence[Any],
    objects_b: Any,
    keys: Sequence[str] = tuple(METRIC_NAMES),
) -> dict[str, float]:
    """{"pfid_dexgys": P-FID (dexgys PointNet), "fid_dexgys": FID (dexgys CNN)} between grasp sets A and B."""
    return Table1Features(hand).distances(poses_a, objects_a, poses_b, objects_b, keys)


def pfid(
    hand: HandModel,
    poses_a: Tensor | np.ndarray | Sequence[Any],
    objects_a: Any,
    poses_b: Tensor | np.ndarray | Sequence[Any],
    objects_b: Any,
) -> float:
    """P-FID (dexgys PointNet) between grasp sets A and B (poses [N, 6+J] in the object frame, one object each)."""
    return table1_distances(hand, poses_a, objects_a, poses_b, objects_b, (PFID_KEY,))[PFID_KEY]


def fid(
    hand: HandModel,
    poses_a: Tensor | np.ndarray | Sequence[Any],
    objects_a: Any,
    poses_b: Tensor | np.ndarray | Sequence[Any],
    objects_b: Any,
) -> float:
    """FID (dexgys CNN) between grasp sets A and B (poses [N, 6+J] in the object frame, one object each)."""
    return table1_distances(hand, poses_a, objects_a, poses_b, objects_b, (FID_KEY,))[FID_KEY]
