"""Trainer: exact resume (stopped at a checkpoint, or killed between checkpoints), logs, guards, DDP on CPU."""

from __future__ import annotations

import csv
import os
import socket

import pytest
import torch
from torch import nn

from dexgys.data.dataset import DexGYSDataset
from dexgys.training.config import OptimConfig, RunConfig
from dexgys.training.errors import TrainError
from dexgys.training.split import IndexSubset, split_objects
from dexgys.training.toy import write_toy_dataset
from dexgys.training.trainer import (
    TIME_COLUMNS,
    RunBatchSampler,
    Trainer,
    checkpoint_files,
    collate,
    cosine_factor,
    latest_checkpoint,
    load_checkpoint,
)


class TinyModel(nn.Module):
    """Follows the IDGC/QGC protocol: loss(batch) -> dict; uses dropout and global-RNG noise like a diffusion model."""

    def __init__(self, dof: int = 22, noise: bool = True) -> None:
        super().__init__()
        self.enc = nn.Linear(3, 16)
        self.head = nn.Linear(16, 6 + dof)
        self.drop = nn.Dropout(0.2 if noise else 0.0)
        self.noise = noise
        self.frozen = nn.Linear(2, 2)  # stands in for a frozen text backbone
        self.frozen.requires_grad_(False)

    def loss(self, batch):
        assert isinstance(batch["guidance"], list) and isinstance(batch["guidance"][0], str)
        f = self.drop(torch.relu(self.enc(batch["points"]).amax(1)))
        pred = self.head(f)
        target = batch["pose"]
        if self.noise:
            target = target + 0.01 * torch.randn_like(target)
        mse = ((pred - target) ** 2).mean()
        reg = 1e-4 * sum((p**2).sum() for p in self.head.parameters())
        return {"loss": mse + reg, "mse": mse, "reg": reg}


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = write_toy_dataset(tmp_path_factory.mktemp("toy"), records_per_object=3)
    ds = DexGYSDataset(root, "train", objects=root / "objects", n_points=32)
    val_ds = DexGYSDataset(root, "train", objects=root / "objects", n_points=32)
    sp = split_objects(ds.records, 0.5, seed=0)
    return IndexSubset(ds, sp.train), IndexSubset(val_ds, sp.val)


OPT = OptimConfig(lr=1e-2, lr_min=1e-3, weight_decay=1e-4, batch_size=2, epochs=1, max_steps=12, grad_clip=1.0)
RUN = RunConfig(seed=3, device="cpu", checkpoint_every=4, log_every=2, val_every=4, tensorboard=False)


def _train(data, out, resume=False, stop_after=None, on_step=None, workers=0, run=RUN, opt=OPT):
    torch.manual_seed(0)
    model = TinyModel()
    tr, va = data
    t = Trainer(
        model,
        tr,
        out,
        opt,
        run,
        va,
        name="tiny",
        resume=resume,
        stop_after=stop_after,
        progress=False,
        on_step=on_step,
        num_workers=workers,
        meta={"what": "tiny"},
    )
    return model, t.fit()


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k not in TIME_COLUMNS} for r in csv.DictReader(f)]


def _same_weights(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_resume_is_exact(data, tmp_path):
    full, summary = _train(data, tmp_path / "full")
    assert summary["finished"] and summary["step"] == 12
    # Stopped at a checkpoint (step 8 of 12, mid-epoch: 3 batches an epoch), then resumed.
    _, s1 = _train(data, tmp_path / "cut", stop_after=8)
    assert s1["step"] == 8 and not s1["finished"]
    assert [s for s, _ in checkpoint_files(tmp_path / "cut")][-1] == 8
    resumed, s2 = _train(data, tmp_path / "cut", resume=True)
    assert s2["finished"]
    assert _same_weights(full, resumed)
    full_rows, cut_rows = _rows(tmp_path / "full" / "metrics.csv"), _rows(tmp_path / "cut" / "metrics.csv")
    assert [r["step"] for r in full_rows] == ["2", "4", "6", "8", "10", "12"]
    assert full_rows == cut_rows  # incl. the loss of the first row logged after the resume (step 10)
    assert float(full_rows[1]["val_loss"]) > 0 and full_rows[0]["val_loss"] == ""
    best = load_checkpoint(tmp_path / "full" / "best.pt")
    assert best["kind"] == "best" and best["meta"] == {"what": "tiny"} and "frozen.weight" not in best["model"]
    assert best["val"]["loss"] == min(float(r["val_loss"]) for r in full_rows if r["val_loss"])


def test_killed_between_checkpoints(data, tmp_path):
    """A crash at step 7 (after the step-6 row was logged): resume from step 4 redoes 5-7 and de-duplicates rows."""
    full, _ = _train(data, tmp_path / "full", workers=1)

    def kill(step, row):
        if step == 7:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _train(data, tmp_path / "killed", on_step=kill, workers=1)
    assert latest_checkpoint(tmp_path / "killed").name == "step_00000004.pt"
    assert [r["step"] for r in _rows(tmp_path / "killed" / "metrics.csv")] == ["2", "4", "6"]
    resumed, _ = _train(data, tmp_path / "killed", resume=True, workers=1)
    assert _same_weights(full, resumed)
    assert _rows(tmp_path / "full" / "metrics.csv") == _rows(tmp_path / "killed" / "metrics.csv")
    assert [s for s, _ in checkpoint_files(tmp_path / "killed")] == [4, 8, 12]  # keep_checkpoints = 3


def test_guards_and_logs(data, tmp_path):
    run = RunConfig(seed=0, device="cpu", checkpoint_every=3, log_every=1, val_every=0, tensorboard=True)
    opt = OptimConfig(batch_size=2, max_steps=3)
    _train(data, tmp_path, run=run, opt=opt)
    with pytest.raises(TrainError, match="already holds a training run; pass --resume"):
        _train(data, tmp_path, run=run, opt=opt)
    _, again = _train(data, tmp_path, resume=True, run=run, opt=opt)  # finished: nothing left to do
    assert again["finished"] and again["step"] == 3
    assert any(p.name.startswith("events.out.tfevents") for p in (tmp_path / "tb").iterdir())
    rows = _rows(tmp_path / "metrics.csv")
    assert [r["step"] for r in rows] == ["1", "2", "3"] and "val_loss" in rows[-1] and rows[-1]["val_loss"]
    assert {"lr", "loss", "mse", "reg", "epoch"} <= set(rows[0])
    ck = load_checkpoint(latest_checkpoint(tmp_path))
    assert {"model", "optimizer", "scheduler", "rng", "step", "epoch", "batch_in_epoch"} <= set(ck)
    assert set(ck["rng"]) >= {"torch", "numpy", "python"}
    # --resume in an empty folder starts a fresh run.
    _, fresh = _train(data, tmp_path / "new", resume=True, run=run, opt=opt)
    assert fresh["step"] == 3


def test_batches_depend_only_on_seed_and_epoch():
    a = list(RunBatchSampler(10, 3, seed=1, start_epoch=0, start_batch=0, steps=7))
    b = list(RunBatchSampler(10, 3, seed=1, start_epoch=1, start_batch=1, steps=3))
    assert a[4:] == b  # epoch 1 batch 1 onwards
    assert [len(x) for x in a] == [3] * 7 and {e for x in a for e, _ in x} == {0, 1, 2}
    halves = [list(RunBatchSampler(10, 4, 1, 0, 0, 2, rank=r, world=2)) for r in (0, 1)]
    whole = list(RunBatchSampler(10, 4, 1, 0, 0, 2))
    assert [h0 + h1 for h0, h1 in zip(*halves)] == whole


def test_cosine_and_collate():
    assert cosine_factor(0, 100, 2e-4, 2e-5) == pytest.approx(1.0)
    assert cosine_factor(100, 100, 2e-4, 2e-5) == pytest.approx(0.1)
    assert cosine_factor(50, 100, 2e-4, 2e-5) == pytest.approx(0.55)
    b = collate([{"x": torch.zeros(2), "s": "a", "i": 1}, {"x": torch.ones(2), "s": "b", "i": 2}])
    assert b["x"].shape == (2, 2) and b["s"] == ["a", "b"] and b["i"].tolist() == [1, 2]


# ----- DistributedDataParallel on CPU (gloo, 2 processes) ------------------------------------------------------
class _Points(torch.utils.data.Dataset):
    def __init__(self, n=16):
        g = torch.Generator().manual_seed(0)
        self.x = torch.randn(n, 8, 3, generator=g)
        self.y = torch.randn(n, 28, generator=g)

    def __len__(self):
        return len(self.x)

    def __getitem__(self, i):
        return {"points": self.x[i], "pose": self.y[i], "guidance": f"item {i}"}


def _ddp_worker(rank, world, port, out):
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world), LOCAL_RANK=str(rank)
    )
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = TinyModel(noise=False)
    run = RunConfig(seed=0, device="cpu", checkpoint_every=3, log_every=1, val_every=3, tensorboard=False)
    Trainer(
        model, _Points(), out, OptimConfig(lr=1e-2, batch_size=4, max_steps=6), run, _Points(6), progress=False
    ).fit()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_gloo_matches_single_process(tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_ddp_worker, args=(2, _free_port(), tmp_path / "ddp"), nprocs=2, join=True)
    torch.manual_seed(0)
    single = TinyModel(noise=False)
    run = RunConfig(seed=0, device="cpu", checkpoint_every=3, log_every=1, val_every=3, tensorboard=False)
    Trainer(
        single,
        _Points(),
        tmp_path / "one",
        OptimConfig(lr=1e-2, batch_size=4, max_steps=6),
        run,
        _Points(6),
        progress=False,
    ).fit()
    ddp = load_checkpoint(latest_checkpoint(tmp_path / "ddp"))
    assert ddp["world_size"] == 2 and ddp["step"] == 6
    for k, v in single.state_dict().items():
        if k in ddp["model"]:
            assert torch.allclose(ddp["model"][k], v, atol=1e-6), k
    ddp_rows, one_rows = _rows(tmp_path / "ddp" / "metrics.csv"), _rows(tmp_path / "one" / "metrics.csv")
    assert float(ddp_rows[2]["val_loss"]) == pytest.approx(float(one_rows[2]["val_loss"]), rel=1e-5)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message shown where CUDA is missing")
def test_cuda_asked_for_without_cuda(data, tmp_path):
    with pytest.raises(TrainError, match="CUDA is not available here"):
        Trainer(TinyModel(), data[0], tmp_path, OPT, RUN, device="cuda")
