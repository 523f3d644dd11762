"""A build whose per-object work runs as Ray tasks writes the files a local build writes, byte for byte."""

import json
import shutil
from pathlib import Path

import pytest

from dexgys.build.builder import BuildConfig, BuildError, DatasetBuilder

ray = pytest.importorskip("ray", reason="Ray is the optional `cluster` extra (pip install 'dexgys[cluster]')")

KW = dict(preset="tiny", categories=["mug"])


def _files(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(root.glob("*.json"))}


def _work(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted((root / ".work").rglob("*.json"))}


@pytest.mark.slow
def test_ray_build_matches_the_local_build(tmp_path):
    import torch

    from dexgys.cluster import RayPool

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the tasks' count: poses are bit-reproducible for one thread count only
    try:
        local = DatasetBuilder(BuildConfig(out=tmp_path / "local", **KW)).run()
        # One Ray build does a fresh object and resumes another: from a copy of the local build, the first
        # object loses every stage file, the second its robot and sim stages; the objects and outputs go too.
        half = tmp_path / "half"
        shutil.copytree(tmp_path / "local", half)
        for p in half.glob("*.json"):
            p.unlink()
        shutil.rmtree(half / "objects")
        work = next((half / ".work").iterdir())
        first, second = sorted(p.stem for p in next(work.glob("human-*")).glob("*.json"))
        for stage in ("human-*", "robot-*", "sim-*"):
            (folder,) = work.glob(stage)
            (folder / f"{first}.json").unlink()
            if stage != "human-*":
                (folder / f"{second}.json").unlink()
        with RayPool(num_cpus=2, threads=1) as pool:
            with pytest.raises(BuildError, match="drop --shard"):
                DatasetBuilder(BuildConfig(out=tmp_path / "x", shard=(0, 2), **KW)).run_ray(pool)
            summary = DatasetBuilder(BuildConfig(out=half, **KW)).run_ray(pool)
    finally:
        torch.set_num_threads(threads)
    assert local is not None and summary["counts"] == local["counts"]
    same = lambda root: {k: v for k, v in _files(root).items() if k != "build_summary.json"}  # noqa: E731 (it names out)
    assert same(half) == same(tmp_path / "local") and _work(half) == _work(tmp_path / "local")
    assert json.loads((half / "train.json").read_text()) or json.loads((half / "test.json").read_text())
