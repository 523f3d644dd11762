"""The dataset builder: determinism, resumption, sharding, and the kept records' verdicts."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dexgys.build.builder import BuildConfig, BuildError, DatasetBuilder, plan_objects

# One category, two objects, two grasps each: the whole pipeline in well under a minute.
KW = dict(preset="tiny", categories=["mug"])


def _files(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(root.glob("*.json"))}


def _build(out: Path, **kw) -> dict:
    cfg = BuildConfig(out=out, **{**KW, **kw})
    return DatasetBuilder(cfg).run()


def test_plan_and_bad_arguments(tmp_path):
    assert plan_objects(BuildConfig(out=tmp_path, preset="tiny")) == [("mug", 0), ("mug", 1), ("cup", 0), ("cup", 1)]
    with pytest.raises(BuildError, match="unknown preset"):
        plan_objects(BuildConfig(out=tmp_path, preset="huge"))
    with pytest.raises(BuildError, match="unknown categories"):
        plan_objects(BuildConfig(out=tmp_path, categories=["spaceship"]))


@pytest.mark.slow
def test_build_resume_and_shards(tmp_path, monkeypatch):
    import dexgys.objects.sdf as sdf_module

    built: list[int] = []

    class CountingSDF(sdf_module.SignedDistanceField):
        def __init__(self, mesh, *args, **kwargs):
            built.append(len(mesh.vertices))
            super().__init__(mesh, *args, **kwargs)

    monkeypatch.setattr(sdf_module, "SignedDistanceField", CountingSDF)
    a = _build(tmp_path / "a")
    assert a["counts"]["objects"] == 2 and a["counts"]["human"] >= 1
    assert len(built) == 2  # one field per object for all three stages (each object runs them back to back)
    monkeypatch.undo()
    files = _files(tmp_path / "a")
    assert {"train.json", "test.json", "train_extras.json", "test_extras.json", "build_summary.json"} <= set(files)
    # Every kept record passed the quality filter, and names its hand.
    for split in ("train", "test"):
        extras = json.loads(files[f"{split}_extras.json"])
        for e in extras.values():
            assert e["metrics"]["success"] and e["metrics"]["max_penetration"] <= 0.005 and e["hand"] == "shadow"
    # Interrupted after some objects' stages: drop work files and rebuild -> identical files.
    work = next((tmp_path / "a" / ".work").iterdir())
    for stage in ("robot-*", "sim-dexgys-gravity6-*"):
        (folder,) = work.glob(stage)
        for p in sorted(folder.glob("*.json"))[:1]:
            p.unlink()
    _build(tmp_path / "a")
    assert _files(tmp_path / "a") == files
    # Two shards, in either order, give the same files.
    assert _build(tmp_path / "b", shard=(1, 2)) is None
    half = DatasetBuilder(BuildConfig(out=tmp_path / "b", **KW)).stage_counts()
    assert half["objects"] == 1  # the one object shard 1/2 has done
    _build(tmp_path / "b", shard=(0, 2))
    b = _files(tmp_path / "b")
    done = DatasetBuilder(BuildConfig(out=tmp_path / "b", **KW)).stage_counts()
    assert done == {k: a["counts"][k] for k in ("objects", "human", "robot", "passed_quality")}
    assert {k: v for k, v in b.items() if k != "build_summary.json"} == {
        k: v for k, v in files.items() if k != "build_summary.json"
    }


@pytest.mark.slow
def test_sigkill_and_resume_gives_identical_files(tmp_path):
    ref = tmp_path / "ref"
    _build(ref)
    expected = {k: v for k, v in _files(ref).items() if k != "build_summary.json"}
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "dexgys.cli.main",
        "data",
        "build",
        "--preset",
        "tiny",
        "--categories",
        "mug",
        "--out",
        str(out),
    ]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    kills = int(os.environ.get("DEXGYS_KILLS", "3"))
    for k in range(kills):
        proc = subprocess.Popen(
            cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
        )
        time.sleep(3.0 + 4.0 * k)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    got = {k: v for k, v in _files(out).items() if k != "build_summary.json"}
    assert got == expected
    assert not list(out.rglob(".*.tmp")) and not list(out.rglob(".part-*"))


@pytest.mark.slow
def test_verify_recomputes_the_kept_records(tmp_path, capsys):
    from dexgys.build.verify import verify_dataset
    from dexgys.cli.main import main

    # The penetration-only filter keeps records even where the tiny preset's grasps fail the simulation.
    summary = _build(tmp_path / "v", quality="penetration")
    kept = summary["train"] + summary["test"]
    assert kept >= 1
    steps = []
    rep = verify_dataset(tmp_path / "v", progress=lambda done, total: steps.append((done, total)))
    assert rep.records == kept and not rep.mismatches
    assert rep.stored_pass == rep.verdict_same == rep.contacts_same == kept
    assert steps[-1] == (2 * kept, 2 * kept) and [d for d, _ in steps] == sorted(d for d, _ in steps)
    # Simulated in worker processes, grouped by object: the same report.
    assert verify_dataset(tmp_path / "v", workers=2) == rep
    assert main(["data", "verify", str(tmp_path / "v"), "--no-sim"]) == 0
    assert f"recomputed contact information agrees: {kept} (100.0%)" in capsys.readouterr().out


@pytest.mark.slow
def test_grounded_sentences_say_what_the_grasp_measures(tmp_path):
    """Each kept record's sentence states facts measured on its own grasp, and reads back to them."""
    import torch

    from dexgys.data.dataset import DexGYSDataset, record_key
    from dexgys.hands import load_hand
    from dexgys.language import parse_guidance
    from dexgys.metrics.intent import approach_of, named_contact_scores

    summary = _build(tmp_path / "g", quality="penetration")
    assert summary["train"] + summary["test"] >= 1
    hand = load_hand("shadow")
    for split in ("train", "test"):
        ds = DexGYSDataset(tmp_path / "g", split, hand="shadow")
        for rec in ds.records:
            st = ds.extras[record_key(rec)]["stated"]
            obj = ds.object(rec.obj_id)
            pose = torch.tensor([rec.dex_grasp], dtype=hand.dtype)
            named = [(f, p) for p, fs in st["mentions"] for f in fs]
            share, _ = named_contact_scores(hand, pose, obj, named)
            assert share[0] == 1.0  # every named contact holds at 1 cm
            if "approach" in st:
                assert approach_of(hand, pose)[0] == st["approach"]
            parsed = parse_guidance(rec.guidance, obj.part_names, rec.cate_id)
            assert sorted(parsed.mentions) == sorted((p, tuple(f)) for p, f in st["mentions"])
            assert parsed.approach == st.get("approach")


def test_stage_keys_follow_the_settings_each_stage_depends_on(tmp_path):
    from dexgys.build.builder import stage_key

    a = BuildConfig(out=tmp_path)
    two = BuildConfig(out=tmp_path, human_oversample=3)
    raw = BuildConfig(out=tmp_path, settle=False)
    other = BuildConfig(out=tmp_path, protocol="dexgys-fc")
    assert stage_key(a, "human") != stage_key(two, "human")  # a human setting redoes every stage
    assert stage_key(a, "robot") != stage_key(two, "robot")
    assert stage_key(a, "human") == stage_key(raw, "human")  # settling: the robot stage on
    assert stage_key(a, "robot") != stage_key(raw, "robot")
    assert stage_key(a, "robot") == stage_key(other, "robot")  # the protocol: only the verdicts
    assert stage_key(a, "sim") != stage_key(other, "sim")
    with pytest.raises(BuildError, match="human_oversample"):
        BuildConfig(out=tmp_path, human_oversample=0).sizes()


def test_stage_keys_follow_the_convex_decomposition(tmp_path, monkeypatch):
    """Settling and simulation collide with CoACD's pieces: its settings key the robot and sim stages."""
    from dexgys.build import builder
    from dexgys.objects import decompose

    cfg = BuildConfig(out=tmp_path)
    before = {s: builder.stage_key(cfg, s) for s in builder.STAGES}
    monkeypatch.setitem(decompose.DEFAULTS, "mcts_iterations", 7)
    builder._stage_key.cache_clear()
    try:
        after = {s: builder.stage_key(cfg, s) for s in builder.STAGES}
    finally:
        monkeypatch.undo()
        builder._stage_key.cache_clear()
    assert after["human"] == before["human"]
    assert after["robot"] != before["robot"] and after["sim"] != before["sim"]
