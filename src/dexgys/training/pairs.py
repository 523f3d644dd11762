"""QGC's training pairs: IDGC's coarse grasp of every training record, matched to the nearest ground truth.

The match is searched among the ground-truth grasps of the same (obj_id, action_id). With `match = "pose"`
(the release's kind of matcher) the cost is
    ||t_a - t_b|| (m) + w_r * angle(R_a^T R_b) (rad) + w_q * ||q_a - q_b|| (rad),
where the angle is the geodesic distance on SO(3) computed from rotation matrices (the release applied a
quaternion formula to Euler angles instead). With `match = "chamfer"` it is the mean-reduced chamfer
distance (m^2) between the two hands' surface clouds: the distance the CD metric measures intent by, so that
QGC learns to move towards the target the metric will call nearest (the pose cost picks another one for
36 % of the coarse grasps of the default build). Coarse grasps are made in seeded batches, each saved on
its own under `<pairs file>.work/`, so a killed run resumes where it stopped; the final file is written atomically.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable, Hashable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, cast

import torch
from torch import Tensor, nn
from torch.utils.data import Dataset
from tqdm import tqdm

from dexgys.atomic import write_text_atomic
from dexgys.geometry import axis_angle_to_matrix, rotation_angle
from dexgys.models.checkpoint import save_torch
from dexgys.training.config import PairsConfig
from dexgys.training.errors import TrainError
from dexgys.training.trainer import collate, mix_seed

PAIRS_FORMAT = "dexgys-qgc-pairs"
PAIRS_VERSION = 1


# ----- cost and matching ---------------------------------------------------------------------------------------
def grasp_cost(a: Tensor, b: Tensor, w_r: float, w_q: float) -> Tensor:
    """Cost matrix [M, K] between dex_grasp rows a [M, 6+J] and b [K, 6+J] (float64)."""
    a, b = a.double(), b.double()
    ra, rb = axis_angle_to_matrix(a[:, 3:6]), axis_angle_to_matrix(b[:, 3:6])
    dt = torch.cdist(a[:, :3], b[:, :3])
    dq = torch.cdist(a[:, 6:], b[:, 6:])
    dr = rotation_angle(ra[:, None], rb[None, :])
    return dt + w_r * dr + w_q * dq


def chamfer_cost(hand: Any, n_points: int = 1024, pair_chunk: int = 32) -> Callable[[Tensor, Tensor], Tensor]:
    """A cost function (a [M, 6+J], b [K, 6+J]) -> [M, K] float64: mean-reduced hand chamfer (m^2) of the poses.

    The surface clouds are the hand's fixed-seed samples (`hand.surface_points(pose, n_points)`, the same as
    the evaluation's CD); pairs are compared `pair_chunk` at a time to bound the [pairs, n, n] distance tensor.
    """
    from dexgys.metrics import hand_chamfer  # local: dexgys.metrics loads trimesh and pyrender (seconds)

    def cost(a: Tensor, b: Tensor) -> Tensor:
        with torch.no_grad():
            pa = hand.surface_points(a.to(device=hand.device, dtype=hand.dtype), n=n_points)
            pb = hand.surface_points(b.to(device=hand.device, dtype=hand.dtype), n=n_points)
            ia, ib = torch.meshgrid(
                torch.arange(len(a), device=hand.device), torch.arange(len(b), device=hand.device), indexing="ij"
            )
            ia, ib = ia.reshape(-1), ib.reshape(-1)
            out = torch.cat(
                [
                    hand_chamfer(pa[ia[lo : lo + pair_chunk]], pb[ib[lo : lo + pair_chunk]], reduction="mean")
                    for lo in range(0, len(ia), pair_chunk)
                ]
            )
        return out.reshape(len(a), len(b)).double().cpu()

    return cost


def match_nearest(
    coarse: Tensor,
    coarse_groups: Sequence[Hashable],
    targets: Tensor,
    target_groups: Sequence[Hashable],
    w_r: float = 0.0,
    w_q: float = 0.0,
    chunk: int = 1024,
    cost_fn: Callable[[Tensor, Tensor], Tensor] | None = None,
) -> tuple[Tensor, Tensor]:
    """For each coarse grasp, the index of the cheapest target of its group, and that cost ([M] long, [M]).

    The cost is `grasp_cost(., ., w_r, w_q)` unless `cost_fn` (e.g. `chamfer_cost(hand)`) is given.
    """
    if cost_fn is None:
        cost_fn = lambda a, b: grasp_cost(a, b, w_r, w_q)  # noqa: E731
    if len(coarse_groups) != len(coarse) or len(target_groups) != len(targets):
        raise ValueError("one group key is needed per grasp")
    by_group: dict[Hashable, list[int]] = {}
    for k, g in enumerate(target_groups):
        by_group.setdefault(g, []).append(k)
    rows: dict[Hashable, list[int]] = {}
    for m, g in enumerate(coarse_groups):
        rows.setdefault(g, []).append(m)
    index = torch.full((len(coarse),), -1, dtype=torch.long)
    cost = torch.full((len(coarse),), float("inf"), dtype=torch.float64)
    for g, ms in rows.items():
        if g not in by_group:
            raise TrainError(f"no ground-truth grasp for group {g!r}")
        ks = torch.tensor(by_group[g])
        for lo in range(0, len(ms), chunk):
            sel = torch.tensor(ms[lo : lo + chunk])
            c = cost_fn(coarse[sel], targets[ks])
            best, arg = c.min(dim=1)
            index[sel], cost[sel] = ks[arg], best
    return index, cost


# ----- making the pairs ----------------------------------------------------------------------------------------
def pairs_identity(identity: dict[str, Any] | None, cfg: PairsConfig, n_records: int) -> dict[str, Any]:
    """What a pairs file is made from (the caller's identity, the pair settings, the record count), as JSON data."""
    return json.loads(json.dumps({**(identity or {}), "pairs": _pairs_dict(cfg), "records": n_records}))


def pairs_ready(path: str | Path, identity: dict[str, Any]) -> bool:
    """Whether `path` holds finished pairs of exactly this `pairs_identity`."""
    path = Path(path)
    if not path.is_file():
        return False
    try:
        return torch.load(path, map_location="cpu", weights_only=False).get("identity") == identity
    except Exception:  # an unreadable file is simply remade
        return False


def make_pairs(
    idgc: nn.Module,
    dataset: Any,
    path: str | Path,
    cfg: PairsConfig,
    device: torch.device | str,
    identity: dict[str, Any] | None = None,
    progress: bool = True,
) -> Path:
    """Run IDGC over every record of `dataset` (a DexGYSDataset), match, and save the pairs to `path`.

    `identity` (JSON-able: which IDGC, which data) is stored; an existing file with the same identity is reused,
    and batches already done under `<path>.work/` for it are kept.
    """
    path = Path(path)
    identity = pairs_identity(identity, cfg, len(dataset))
    if pairs_ready(path, identity):
        return path
    work = path.with_name(path.name + ".work")
    key_file = work / "identity.json"
    if work.is_dir() and (not key_file.is_file() or json.loads(key_file.read_text()) != identity):
        shutil.rmtree(work)  # left by another IDGC or config: its batches do not apply
    work.mkdir(parents=True, exist_ok=True)
    write_text_atomic(key_file, json.dumps(identity, sort_keys=True))
    device = torch.device(device)
    n = len(dataset)
    bs = cfg.batch_size
    if hasattr(dataset, "set_epoch"):
        dataset.set_epoch(0)
    chunks = []
    idgc = idgc.to(device).eval()
    sample = cast(Callable[..., Tensor], idgc.sample)  # every generator-stage model has sample(); see models/
    with tqdm(total=n, desc="qgc pairs", unit="rec", file=sys.stderr, disable=not progress) as bar:
        for c, lo in enumerate(range(0, n, bs)):
            f = work / f"chunk_{c:06d}.pt"
            hi = min(n, lo + bs)
            if not f.is_file():
                batch = collate([dataset[i] for i in range(lo, hi)])
                g = torch.Generator().manual_seed(mix_seed(cfg.seed, c, 0x9A1))
                out = sample(
                    batch["points"].to(device),
                    batch["guidance"],
                    n=cfg.samples_per_record,
                    sampler=cfg.sampler,
                    steps=cfg.steps or None,
                    generator=g,
                )
                save_torch(out.reshape(hi - lo, cfg.samples_per_record, -1).detach().cpu().float(), f)
            chunks.append(torch.load(f, map_location="cpu"))
            bar.update(hi - lo)
    coarse = torch.cat(chunks).reshape(n * cfg.samples_per_record, -1)
    record_index = torch.arange(n).repeat_interleave(cfg.samples_per_record)
    recs = dataset.records
    targets = torch.tensor([r.dex_grasp for r in recs], dtype=torch.float64)
    groups = [(r.obj_id, r.action_id) for r in recs]
    cost_fn = chamfer_cost(idgc.hand, cfg.match_points) if cfg.match == "chamfer" else None
    target_index, cost = match_nearest(
        coarse,
        [groups[i] for i in record_index.tolist()],
        targets,
        groups,
        cfg.w_r,
        cfg.w_q,
        chunk=256 if cost_fn else 1024,
        cost_fn=cost_fn,
    )
    doc = {
        "format": PAIRS_FORMAT,
        "version": PAIRS_VERSION,
        "identity": identity,
        "record_index": record_index,
        "coarse": coarse,
        "target_index": target_index,
        "target": targets[target_index].float(),
        "cost": cost.float(),
    }
    save_torch(doc, path)
    shutil.rmtree(work, ignore_errors=True)
    return path


def _pairs_dict(cfg: PairsConfig) -> dict[str, Any]:
    d = asdict(cfg)
    if d["match"] == "pose":
        # Pairs files from before the chamfer matcher carry no `match` key: keep their identity valid.
        del d["match"], d["match_points"]
    return d


def load_pairs(path: str | Path) -> dict[str, Any]:
    """Read a pairs file written by `make_pairs` (TrainError when it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise TrainError(f"{path}: no QGC pairs file (make it with train_qgc or `dexgys train qgc`)")
    doc = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(doc, dict) or doc.get("format") != PAIRS_FORMAT:
        raise TrainError(f"{path}: not a QGC pairs file")
    return doc


class QGCPairDataset(Dataset):
    """Pairs as training items: the record's object points and guidance, `coarse` and the matched `pose`."""

    def __init__(self, base: Any, pairs: dict[str, Any], records: Sequence[int] | None = None) -> None:
        self.base = base
        keep = torch.ones(len(pairs["record_index"]), dtype=torch.bool)
        if records is not None:
            allowed = torch.zeros(len(base), dtype=torch.bool)
            allowed[torch.as_tensor(list(records), dtype=torch.long)] = True
            keep = allowed[pairs["record_index"]]
        self.record_index = pairs["record_index"][keep]
        self.coarse = pairs["coarse"][keep].float()
        self.target = pairs["target"][keep].float()
        self.target_index = pairs["target_index"][keep]

    def __len__(self) -> int:
        return len(self.record_index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        item = dict(self.base[int(self.record_index[i])])
        item["pose"] = self.target[i]
        item["coarse"] = self.coarse[i]
        item["target_index"] = int(self.target_index[i])
        return item

    def set_epoch(self, epoch: int) -> None:
        """Fresh object points per epoch, as for IDGC."""
        if hasattr(self.base, "set_epoch"):
            self.base.set_epoch(epoch)
