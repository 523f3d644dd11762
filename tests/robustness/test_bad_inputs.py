"""Issue 28's corpus: every command refuses each malformed input before any work, with one clear line.

Each case asserts its exit code, one `error:` line naming the problem (the last thing printed), no traceback,
and no file left behind, neither beside the inputs nor where the outputs would have gone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corpus import CASES, build_env, problems, run_case, snapshot  # noqa: E402

COMMANDS = (
    "generate",
    "evaluate-grasps",
    "evaluate-model",
    "data stats",
    "data verify",
    "data objects",
    "data build",
    "data filter",
    "train idgc",
    "train qgc",
    "train all",
    "train export",
    "export",
    "hands show",
    "hands export",
    "hands gallery",
    "objects make",
    "objects show",
    "synth human",
    "retarget",
)


@pytest.fixture(scope="module")
def env(tmp_path_factory) -> dict[str, str]:
    return build_env(tmp_path_factory.mktemp("corpus"))


def test_corpus_size_and_reach() -> None:
    assert len(CASES) >= 150
    assert len({c.id for c in CASES}) == len(CASES)  # ids name the cases in reports: no two alike
    covered = {c.command for c in CASES}
    assert set(COMMANDS) <= covered, f"commands without bad cases: {sorted(set(COMMANDS) - covered)}"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, env, tmp_path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    before = snapshot(Path(env["root"]), tmp_path)
    res = run_case(case, env, out)
    assert not problems(case, res), "\n".join(problems(case, res))
    assert snapshot(Path(env["root"]), tmp_path) == before, "the case left files behind"


def test_no_case_prints_a_traceback(tmp_path) -> None:
    """Every case again, in a fresh interpreter: no traceback anywhere in what it printed."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("DEXGYS_DEBUG", None)
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("corpus.py"))],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["cases"] == len(CASES) and report["tracebacks"] == [], report["tracebacks"]
    assert proc.returncode == 0
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
