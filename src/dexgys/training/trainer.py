"""A generic, exactly resumable trainer for any nn.Module with `loss(batch) -> dict[str, Tensor]`.

Exactness: the batch order depends only on (seed, epoch); the model's randomness is reseeded before every step
from (seed, step, rank); data workers never draw from the global RNG; validation runs under a forked RNG.
A run killed anywhere and resumed from its latest checkpoint therefore makes the same steps with the same
batches and the same noise as an uninterrupted run, and ends with the same weights. Checkpoints also hold the
RNG states (torch CPU/CUDA, numpy, python `random`), restored on resume for code that uses them between steps.

Several GPUs: launch with torchrun (`torchrun --nproc_per_node 8 -m dexgys.cli.main train all ...`); each process
takes a contiguous share of every global batch (batch_size is global), gradients are averaged by
DistributedDataParallel (nccl on CUDA, gloo on CPU), validation sums are all-reduced, and only rank 0 writes.

Files in the run folder: `step_XXXXXXXX.pt` (the last `keep_checkpoints`), `best.pt` (lowest validation loss),
`metrics.csv` (one row per log or validation step), `tb/` (TensorBoard), `train_meta.json` (what is trained).
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import random
import sys
import time
from collections.abc import Callable, Iterator, Sequence, Sized
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from dexgys.atomic import write_text_atomic
from dexgys.models.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    checkpoint_files,
    latest_checkpoint,
    load_checkpoint,
    load_trainable_state_dict,
    resolve_device,
    save_torch,
    trainable_state_dict,
)
from dexgys.training.config import OptimConfig, RunConfig
from dexgys.training.errors import TrainError

RUN_MARKERS = ("metrics.csv", "best.pt", "tb")
TIME_COLUMNS = ("wall_s", "data_s", "step_s")  # wall-clock numbers: the only columns that differ between reruns


# ----- seeding and batching ------------------------------------------------------------------------------------
def mix_seed(*parts: int) -> int:
    """A 63-bit seed from integers: a hash of the tuple, so nearby tuples give unrelated seeds (~2 us)."""
    digest = hashlib.blake2b(",".join(str(int(p)) for p in parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def epoch_permutation(n: int, seed: int, epoch: int) -> list[int]:
    """The shuffled order of n items in an epoch: a function of (seed, epoch) only."""
    g = torch.Generator().manual_seed(mix_seed(seed, epoch, 0x5A3D))
    return torch.randperm(n, generator=g).tolist()


def steps_per_epoch(n: int, batch_size: int) -> int:
    """Batches per epoch: full batches only (the rest of the shuffle is dropped), one partial if n < batch."""
    if n <= 0:
        raise TrainError("the training set is empty")
    return max(1, n // batch_size)


def shard(batch: Sequence[int], rank: int, world: int) -> list[int]:
    """This process's contiguous share of a global batch (as DistributedSampler, but per batch)."""
    k, r = divmod(len(batch), world)
    lo = rank * k + min(rank, r)
    return list(batch[lo : lo + k + (1 if rank < r else 0)])


class RunBatchSampler:
    """Batches of (epoch, index) keys from a resume point to the last step, for one process of `world`."""

    def __init__(
        self,
        n: int,
        batch_size: int,
        seed: int,
        start_epoch: int,
        start_batch: int,
        steps: int,
        rank: int = 0,
        world: int = 1,
    ) -> None:
        self.n, self.batch_size, self.seed = n, batch_size, seed
        self.start_epoch, self.start_batch, self.steps = start_epoch, start_batch, steps
        self.rank, self.world = rank, world
        self.per_epoch = steps_per_epoch(n, batch_size)

    def __len__(self) -> int:
        return self.steps

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        epoch, b, done = self.start_epoch, self.start_batch, 0
        while done < self.steps:
            order = epoch_permutation(self.n, self.seed, epoch)
            while b < self.per_epoch and done < self.steps:
                batch = order[b * self.batch_size : (b + 1) * self.batch_size]
                yield [(epoch, i) for i in shard(batch, self.rank, self.world)]
                b += 1
                done += 1
            epoch, b = epoch + 1, 0


def _dataset_len(dataset: Dataset) -> int:
    """The length of a map-style dataset (torch's Dataset type declares no __len__; every one here has it)."""
    return len(cast(Sized, dataset))


class EpochKeyed(Dataset):
    """Indexes a dataset by (epoch, index), setting its epoch first: one DataLoader spans all epochs."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset
        self._epoch: int | None = None

    def __len__(self) -> int:
        return _dataset_len(self.dataset)

    def __getitem__(self, key: tuple[int, int]) -> Any:
        epoch, index = key
        if epoch != self._epoch and hasattr(self.dataset, "set_epoch"):
            self.dataset.set_epoch(epoch)
            self._epoch = epoch
        return self.dataset[index]


def collate(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack tensors, arrays and numbers; keep strings (and anything else) as lists."""
    out: dict[str, Any] = {}
    for key in items[0]:
        vals = [it[key] for it in items]
        v0 = vals[0]
        if isinstance(v0, Tensor):
            out[key] = torch.stack(vals)
        elif isinstance(v0, np.ndarray):
            out[key] = torch.as_tensor(np.stack(vals))
        elif isinstance(v0, (int, float, np.integer, np.floating)) and not isinstance(v0, bool):
            out[key] = torch.tensor(vals)
        else:
            out[key] = list(vals)
    return out


def to_device(batch: dict[str, Any], device: torch.device) -> dict[str, Any]:
    """Tensors of a batch moved to `device` (non-blocking from pinned memory); other values unchanged."""
    nb = device.type == "cuda"
    return {k: v.to(device, non_blocking=nb) if isinstance(v, Tensor) else v for k, v in batch.items()}


# ----- devices and processes -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class DistInfo:
    """This process's place among the processes torchrun started (rank 0 of 1 without torchrun)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        """Whether this process writes files."""
        return self.rank == 0


def dist_info() -> DistInfo:
    """Rank, world size and local rank from torchrun's environment."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    return DistInfo(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def seed_step(seed: int, device: torch.device) -> None:
    """Seed the global RNGs a step draws from: CPU, and the step's GPU (torch.manual_seed is ~100x slower)."""
    torch.default_generator.manual_seed(seed)
    if device.type == "cuda":
        torch.cuda.init()  # no-op once initialised; default_generators is empty before
        idx = device.index if device.index is not None else torch.cuda.current_device()
        torch.cuda.default_generators[idx].manual_seed(seed)


def init_process_group(device: torch.device) -> bool:
    """Join torchrun's process group (nccl on CUDA, gloo on CPU) unless alone or joined; True if this call joined.

    Join once per process: a group destroyed and made again under torchrun can hang, so a pipeline of several
    trainers (train_all) joins before the first and leaves after the last.
    """
    if dist_info().world <= 1 or dist.is_initialized():
        return False
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return True


def rng_state() -> dict[str, Any]:
    """All global RNG states (torch CPU and CUDA, numpy, python `random`)."""
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore states saved by `rng_state` (CUDA only when the device count matches)."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])


_LossFn = Callable[[dict[str, Any]], dict[str, Tensor]]


def _loss_fn(model: nn.Module) -> _LossFn:
    """The `loss` method every trainable model has (torch types a module's attributes as Tensor | Module)."""
    return cast(_LossFn, model.loss)


class _LossModule(nn.Module):
    """Routes `forward` to `loss`, so that DistributedDataParallel sees the computation it must synchronise."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: dict[str, Any]) -> dict[str, Tensor]:
        return _loss_fn(self.model)(batch)


def cosine_factor(step: int, total: int, lr: float, lr_min: float, warmup: int = 0) -> float:
    """lr(step) / lr: linear warm-up over `warmup` steps, then cosine from lr down to lr_min at `total`."""
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    span = max(1, total - warmup)
    s = min(max(step - warmup, 0), span)
    return (lr_min + 0.5 * (lr - lr_min) * (1.0 + math.cos(math.pi * s / span))) / lr


class MetricsLog:
    """metrics.csv: rows kept in memory and rewritten atomically; new columns widen the header."""

    def __init__(self, path: Path, enabled: bool = True) -> None:
        self.path = path
        self.enabled = enabled
        self.columns: list[str] = []
        self.rows: list[dict[str, Any]] = []
        if enabled and path.is_file():
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = list(reader.fieldnames or [])
                self.rows = [dict(r) for r in reader]

    def truncate(self, step: int) -> None:
        """Drop rows after `step` (they came from the part of a killed run that is redone)."""
        self.rows = [r for r in self.rows if int(float(r["step"])) <= step]
        self._write()

    def append(self, row: dict[str, Any]) -> None:
        """Add one row (columns step, epoch, lr first, time columns last) and rewrite the file."""
        for k in row:
            if k not in self.columns:
                self.columns.append(k)
        head = [c for c in ("step", "epoch", "lr") if c in self.columns]
        tail = [c for c in TIME_COLUMNS if c in self.columns]
        self.columns = head + [c for c in self.columns if c not in head and c not in tail] + tail
        self.rows.append(row)
        self._write()

    def _write(self) -> None:
        if not self.enabled:
            return
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in self.columns})
        write_text_atomic(self.path, buf.getvalue())


def _fmt(v: Any) -> Any:
    return repr(float(v)) if isinstance(v, float) else v


# ----- the trainer ---------------------------------------------------------------------------------------------
StepHook = Callable[[int, dict[str, float]], None]


class Trainer:
    """Adam + per-step cosine decay, clipping, seeded batches, atomic checkpoints, validation, CSV/TensorBoard.

    `model` needs `loss(batch) -> dict` with key `loss` (the total); any other entries are logged. Datasets
    yield dicts (collated by `collate`); a `set_epoch(e)` method, when present, is called with the epoch of
    every item. `meta` (JSON-able) is stored in every checkpoint, e.g. what is needed to rebuild the model.
    `stop_after` ends early (with a checkpoint) without changing the schedule, as a kill followed by resume would.
    """

    def __init__(
        self,
        model: nn.Module,
        train_set: Dataset,
        out: str | Path,
        optim: OptimConfig,
        run: RunConfig,
        val_set: Dataset | None = None,
        *,
        name: str = "train",
        num_workers: int = 0,
        resume: bool = False,
        device: str | torch.device | None = None,
        stop_after: int | None = None,
        progress: bool = True,
        meta: dict[str, Any] | None = None,
        find_unused_parameters: bool = False,
        on_step: StepHook | None = None,
    ) -> None:
        self.model = model
        self.train_set = train_set
        self.val_set = val_set if val_set is not None and _dataset_len(val_set) > 0 else None
        self.out = Path(out)
        self.optim_cfg = optim
        self.run_cfg = run
        self.name = name
        self.num_workers = num_workers
        self.resume = resume
        self.stop_after = stop_after
        self.progress = progress
        self.meta = dict(meta or {})
        self.on_step = on_step
        self.dist = dist_info()
        self.device = resolve_device(device if device is not None else run.device, self.dist.local_rank)
        self.find_unused_parameters = find_unused_parameters
        if optim.batch_size % self.dist.world:
            raise TrainError(f"batch_size {optim.batch_size} is not divisible by the {self.dist.world} processes")
        n = _dataset_len(train_set)
        if n < self.dist.world:
            raise TrainError(f"{n} training items cannot be shared by {self.dist.world} processes")
        self.steps_per_epoch = steps_per_epoch(n, optim.batch_size)
        self.total_steps = optim.total_steps(self.steps_per_epoch)
        if self.total_steps < 1:
            raise TrainError("nothing to train: 0 steps (set epochs or max_steps)")
        self._created_group = False

    # ----- set-up ----------------------------------------------------------------------------------------------
    def _check_run_dir(self) -> Path | None:
        """The checkpoint to resume from (None: fresh start); refuses to start afresh over an earlier run."""
        latest = latest_checkpoint(self.out)
        used = latest is not None or any((self.out / m).exists() for m in RUN_MARKERS)
        if not self.resume and used:
            raise TrainError(
                f"{self.out} already holds a training run; pass --resume to continue it or choose an empty --out folder"
            )
        return latest

    def _init_dist(self) -> None:
        self._created_group = init_process_group(self.device)

    def _optimizer(self, model: nn.Module) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
        o = self.optim_cfg
        params = [p for p in model.parameters() if p.requires_grad]
        if not params:
            raise TrainError(f"{self.name}: the model has no trainable parameters")
        opt = torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)
        total = self.total_steps
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda s: cosine_factor(s, total, o.lr, o.lr_min, o.warmup_steps)
        )
        return opt, sched

    # ----- the loop --------------------------------------------------------------------------------------------
    def fit(self) -> dict[str, Any]:
        """Train to the last step (or `stop_after`); returns a summary (step, best validation loss, files)."""
        main = self.dist.is_main
        self._init_dist()
        try:
            resume_from = self._check_run_dir()
            model = self.model.to(self.device)
            opt, sched = self._optimizer(model)
            st = _RunState() if resume_from is None else self._resume(resume_from, model, opt, sched)
            if main:
                self.out.mkdir(parents=True, exist_ok=True)
            log = MetricsLog(self.out / "metrics.csv", enabled=main)
            if main:
                log.truncate(st.step)
            tb = self._tensorboard(st.step) if main and self.run_cfg.tensorboard else None
            ddp = None
            if self.dist.world > 1:
                ids = [self.device.index] if self.device.type == "cuda" else None
                ddp = DistributedDataParallel(
                    _LossModule(model), device_ids=ids, find_unused_parameters=self.find_unused_parameters
                )
            last_ckpt = self._train(model, ddp, opt, sched, st, log, tb, resume_from)
            if tb is not None:
                tb.close()
            if ddp is not None:
                dist.barrier()
            return {
                "step": st.step,
                "total_steps": self.total_steps,
                "best_val": st.best if st.best < math.inf else None,
                "checkpoint": str(last_ckpt) if last_ckpt else None,
                "best": str(self.out / "best.pt") if (self.out / "best.pt").is_file() else None,
                "finished": st.step >= self.total_steps,
            }
        finally:
            if self._created_group and dist.is_initialized():
                dist.destroy_process_group()

    def _resume(self, path: Path, model: nn.Module, opt: torch.optim.Optimizer, sched: Any) -> _RunState:
        """Restore the weights, optimiser, schedule, RNG states and position of the checkpoint at `path`."""
        # On the CPU: RNG states must stay CPU tensors; the optimiser moves its state to the parameters.
        ck = load_checkpoint(path, map_location="cpu")
        load_trainable_state_dict(model, ck["model"], str(path))
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        st = _RunState(
            ck["step"],
            ck["epoch"],
            ck["batch_in_epoch"],
            ck["wall_time"],
            ck.get("best_val", math.inf),
            _Window.from_state(ck.get("window"), self.device),
        )
        set_rng_state(ck["rng"])
        o = self.optim_cfg
        for g in opt.param_groups:  # the same expression LambdaLR uses: exact when the schedule is unchanged
            g["lr"] = g["initial_lr"] * cosine_factor(st.step, self.total_steps, o.lr, o.lr_min, o.warmup_steps)
        if ck.get("total_steps") != self.total_steps and self.dist.is_main:
            print(
                f"{self.name}: schedule length changed from {ck.get('total_steps')} to "
                f"{self.total_steps} steps on resume",
                file=sys.stderr,
            )
        return st

    def _train(
        self,
        model: nn.Module,
        ddp: nn.Module | None,
        opt: torch.optim.Optimizer,
        sched: Any,
        st: _RunState,
        log: MetricsLog,
        tb: Any,
        last_ckpt: Path | None,
    ) -> Path | None:
        """The steps from `st` to the end (or `stop_after`), logged, validated and checkpointed; the last
        checkpoint written (`last_ckpt` when none is)."""
        forward: _LossFn = ddp if ddp is not None else _loss_fn(model)
        params = [p for p in model.parameters() if p.requires_grad]
        remaining = self.total_steps - st.step
        if self.stop_after is not None:
            remaining = min(remaining, max(0, self.stop_after - st.step))
        model.train()
        loader = self._loader(st.epoch, st.pos, remaining)
        t_seg = time.perf_counter()
        t_data = time.perf_counter()
        with tqdm(
            total=self.total_steps,
            initial=st.step,
            desc=self.name,
            unit="step",
            file=sys.stderr,
            disable=not (self.progress and self.dist.is_main),
            dynamic_ncols=True,
        ) as bar:
            for batch in loader if remaining > 0 else ():
                t0 = time.perf_counter()
                st.window.data_s += t0 - t_data
                lr = opt.param_groups[0]["lr"]
                self._step(forward, params, opt, sched, batch, st)
                st.window.step_s += time.perf_counter() - t0
                done = st.step >= self.total_steps or (self.stop_after is not None and st.step >= self.stop_after)
                row = self._row(model, st, done)
                now = st.wall + time.perf_counter() - t_seg
                if row and self.dist.is_main:
                    row = self._write_row(row, st, lr, now, log, tb, bar)
                bar.update(1)
                if self.on_step is not None:
                    self.on_step(st.step, {k: v for k, v in row.items() if isinstance(v, float)})
                if st.step % self.run_cfg.checkpoint_every == 0 or done:
                    last_ckpt = self._checkpoint(model, opt, sched, st.step, st.epoch, st.pos, now, st.best, st.window)
                    if tb is not None:
                        tb.flush()
                if done:
                    break
                t_data = time.perf_counter()
        return last_ckpt

    def _step(
        self,
        forward: _LossFn,
        params: list[nn.Parameter],
        opt: torch.optim.Optimizer,
        sched: Any,
        batch: dict[str, Any],
        st: _RunState,
    ) -> None:
        """One optimiser step on `batch` (the model's noise seeded by the step), then `st` one step on."""
        batch = to_device(batch, self.device)
        seed_step(mix_seed(self.run_cfg.seed, st.step, self.dist.rank, 0x7E1), self.device)
        opt.zero_grad(set_to_none=True)
        out = forward(batch)
        if "loss" not in out:
            raise TrainError(f"{self.name}: model.loss(batch) returned no 'loss' entry (keys: {sorted(out)})")
        out["loss"].backward()
        terms = {k: v.detach() for k, v in out.items() if isinstance(v, Tensor) and v.numel() == 1}
        if self.optim_cfg.grad_clip > 0:
            terms["grad_norm"] = torch.nn.utils.clip_grad_norm_(params, self.optim_cfg.grad_clip)
        opt.step()
        sched.step()
        st.step += 1
        st.pos += 1
        if st.pos >= self.steps_per_epoch:
            st.epoch, st.pos = st.epoch + 1, 0
        st.window.add(terms)

    def _row(self, model: nn.Module, st: _RunState, done: bool) -> dict[str, Any]:
        """The step's metrics row: the window's mean terms when a log row is due, the validation terms when
        validation is; `best.pt` saved on a new best validation loss."""
        row: dict[str, Any] = {}
        if st.step % self.run_cfg.log_every == 0 or done:
            row.update(st.window.flush(self.name, st.step))
        val_due = self.val_set is not None and (
            (self.run_cfg.val_every and st.step % self.run_cfg.val_every == 0) or st.step == self.total_steps
        )
        if val_due:
            val = self.validate(model)
            row.update({f"val_{k}": v for k, v in val.items()})
            if self.dist.is_main and val["loss"] < st.best:
                st.best = val["loss"]
                self._save_best(model, st.step, st.epoch, val)
        return row

    def _write_row(
        self, row: dict[str, Any], st: _RunState, lr: float, now: float, log: MetricsLog, tb: Any, bar: Any
    ) -> dict[str, Any]:
        """`row` with its step, epoch, lr and wall time, appended to metrics.csv (and TensorBoard) and shown."""
        row = {
            "step": st.step,
            "epoch": round(st.step / self.steps_per_epoch, 6),
            "lr": lr,
            **row,
            "wall_s": round(now, 3),
        }
        log.append(row)
        if tb is not None:
            self._tb_write(tb, row)
        if "loss" in row:
            bar.set_postfix(loss=f"{row['loss']:.4g}", refresh=False)
        return row

    def _loader(self, epoch: int, pos: int, steps: int) -> DataLoader:
        n = _dataset_len(self.train_set)
        sampler = RunBatchSampler(
            n, self.optim_cfg.batch_size, self.run_cfg.seed, epoch, pos, steps, self.dist.rank, self.dist.world
        )
        # A seeded generator: the loader's base seed then never comes from (or advances) the global RNG.
        gen = torch.Generator().manual_seed(mix_seed(self.run_cfg.seed, epoch, pos, 0xDA7A))
        return DataLoader(
            EpochKeyed(self.train_set),
            batch_sampler=sampler,
            collate_fn=collate,
            num_workers=self.num_workers,
            generator=gen,
            pin_memory=self.device.type == "cuda",
            persistent_workers=False,
        )

    @torch.no_grad()
    def validate(self, model: nn.Module | None = None) -> dict[str, float]:
        """Mean loss terms over the validation set (eval mode, no grad, fixed seed, global RNG untouched)."""
        model = model if model is not None else self.model
        assert self.val_set is not None
        was_training = model.training
        model.eval()
        n = _dataset_len(self.val_set)
        bs = max(1, self.optim_cfg.batch_size)
        batches = [list(range(i, min(n, i + bs))) for i in range(0, n, bs)]
        if self.run_cfg.val_batches:
            batches = batches[: self.run_cfg.val_batches]
        sums: dict[str, Tensor] = {}
        count = torch.zeros((), dtype=torch.float64, device=self.device)
        devices = [self.device.index or 0] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            torch.manual_seed(mix_seed(self.run_cfg.seed, 0x0A1))
            if hasattr(self.val_set, "set_epoch"):
                self.val_set.set_epoch(0)
            for b in batches:
                idx = shard(b, self.dist.rank, self.dist.world)
                if not idx:
                    continue
                batch = to_device(collate([self.val_set[i] for i in idx]), self.device)
                out = _loss_fn(model)(batch)
                for k, v in out.items():
                    if isinstance(v, Tensor) and v.numel() == 1:
                        sums[k] = sums.get(
                            k, torch.zeros((), dtype=torch.float64, device=self.device)
                        ) + v.detach().double() * len(idx)
                count += len(idx)
        if self.dist.world > 1:
            keys = sorted(sums)
            packed = torch.stack([count] + [sums[k] for k in keys])
            dist.all_reduce(packed)
            count, sums = packed[0], {k: packed[i + 1] for i, k in enumerate(keys)}
        model.train(was_training)
        return {k: float(v / count.clamp_min(1)) for k, v in sorted(sums.items())}

    # ----- outputs ---------------------------------------------------------------------------------------------
    def _tensorboard(self, step: int) -> Any:
        from torch.utils.tensorboard import SummaryWriter  # local: about 0.4 s to import, for runs that log there

        # purge_step hides events a killed run wrote after the checkpoint this run resumes from.
        tb_dir = self.out / "tb"
        return SummaryWriter(log_dir=str(tb_dir), purge_step=step + 1 if tb_dir.exists() else None)

    def _tb_write(self, tb: Any, row: dict[str, Any]) -> None:
        step = row["step"]
        for k, v in row.items():
            if k in ("step", "epoch") or k in TIME_COLUMNS or not isinstance(v, float):
                continue
            tag = f"val/{k[4:]}" if k.startswith("val_") else ("lr" if k == "lr" else f"train/{k}")
            tb.add_scalar(tag, v, step)

    def _state(self, model: nn.Module) -> dict[str, Tensor]:
        return {k: v.detach().cpu() for k, v in trainable_state_dict(model).items()}

    def _checkpoint(
        self,
        model: nn.Module,
        opt: torch.optim.Optimizer,
        sched: Any,
        step: int,
        epoch: int,
        pos: int,
        wall: float,
        best: float,
        acc: _Window,
    ) -> Path | None:
        acc.check_finite(self.name, step)
        if not self.dist.is_main:
            return None
        ck = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "name": self.name,
            "kind": "train",
            "model": self._state(model),
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "step": step,
            "epoch": epoch,
            "batch_in_epoch": pos,
            "total_steps": self.total_steps,
            "steps_per_epoch": self.steps_per_epoch,
            "wall_time": wall,
            "best_val": best,
            "window": acc.state(),
            "rng": rng_state(),
            "meta": self.meta,
            "world_size": self.dist.world,
        }
        path = save_torch(ck, self.out / f"step_{step:08d}.pt")
        for _, old in checkpoint_files(self.out)[: -self.run_cfg.keep_checkpoints]:
            old.unlink(missing_ok=True)
        return path

    def _save_best(self, model: nn.Module, step: int, epoch: int, val: dict[str, float]) -> None:
        ck = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "name": self.name,
            "kind": "best",
            "model": self._state(model),
            "step": step,
            "epoch": epoch,
            "val": val,
            "meta": self.meta,
        }
        save_torch(ck, self.out / "best.pt")


class _Window:
    """Sums of the loss terms since the last log row (kept in checkpoints so that resumed rows are exact)."""

    def __init__(self) -> None:
        self.sums: dict[str, Tensor] = {}
        self.count = 0
        self.data_s = 0.0
        self.step_s = 0.0

    def add(self, terms: dict[str, Tensor]) -> None:
        for k, v in terms.items():
            v = v.detach().double()
            self.sums[k] = self.sums[k] + v if k in self.sums else v
        self.count += 1

    def check_finite(self, name: str, step: int) -> None:
        bad = [k for k, v in self.sums.items() if not bool(torch.isfinite(v))]
        if bad:
            raise TrainError(
                f"{name}: non-finite {', '.join(bad)} by step {step}; resume from the previous "
                "checkpoint with a lower lr or a smaller grad_clip"
            )

    def flush(self, name: str, step: int) -> dict[str, float]:
        self.check_finite(name, step)
        n = max(1, self.count)
        row = {k: float(v) / n for k, v in sorted(self.sums.items())}
        row["data_s"] = self.data_s / n
        row["step_s"] = self.step_s / n
        self.sums, self.count, self.data_s, self.step_s = {}, 0, 0.0, 0.0
        return row

    def state(self) -> dict[str, Any]:
        return {"sums": {k: v.detach().cpu() for k, v in self.sums.items()}, "count": self.count}

    @classmethod
    def from_state(cls, state: dict[str, Any] | None, device: torch.device) -> _Window:
        w = cls()
        if state:
            w.sums = {k: v.to(device) for k, v in state["sums"].items()}
            w.count = int(state["count"])
        return w


@dataclass
class _RunState:
    """Where a run stands: steps done, the place in the epoch, training time, best validation loss, log window."""

    step: int = 0
    epoch: int = 0
    pos: int = 0
    wall: float = 0.0
    best: float = math.inf
    window: _Window = field(default_factory=_Window)
