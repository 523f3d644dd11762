"""Exit codes and the edges of a run (issue 28): help is 0, a bug is one line (1), MuJoCo's log does not stay in the
working folder, a torn query log is cleared, a failed training start leaves nothing that refuses the next one."""

from __future__ import annotations

import json

import click
import pytest

from dexgys.cli import errors
from dexgys.cli.main import main


def test_help_and_version_exit_0(capsys):
    assert main(["--help"]) == 0
    assert main(["generate", "--help"]) == 0
    out = capsys.readouterr().out
    # The ranges --help shows are the ones enforced.
    assert "0<=x<=4294967295]" in out and "[0.0<=x<=2.0]" in out and "[64<=x<=2048]" in out
    assert main(["--version"]) == 0


def test_a_bug_is_one_line_and_exit_1(capsys, monkeypatch):
    @click.command("crash")
    def crash() -> None:
        raise KeyError("boom")

    group = click.Group(commands={"crash": crash})
    assert errors.run_guarded(group, ["crash"]) == errors.EXIT_INTERNAL
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (KeyError: 'boom')" in err and "Traceback" not in err
    monkeypatch.setenv("DEXGYS_DEBUG", "1")
    with pytest.raises(KeyError):
        errors.run_guarded(group, ["crash"])


def test_message_on_one_line(capsys):
    @click.command("two")
    def two() -> None:
        from dexgys.errors import DexgysError

        raise DexgysError("first line\nsecond line")

    assert errors.run_guarded(click.Group(commands={"two": two}), ["two"]) == errors.EXIT_INPUT
    assert capsys.readouterr().err == "error: first line; second line\n"


def test_mujoco_log_is_reported_and_removed(tmp_path, monkeypatch, capsys):
    import mujoco

    from dexgys.cli import main as main_module

    monkeypatch.chdir(tmp_path)

    def warn() -> None:  # a real MuJoCo warning: it appends to MUJOCO_LOG.TXT in the working folder
        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
        )
        data = mujoco.MjData(model)
        data.qvel[:] = 1e30
        mujoco.mj_step(model, data)

    warn()
    assert (tmp_path / "MUJOCO_LOG.TXT").is_file()
    main_module._tidy_mujoco_log(None)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "note: MuJoCo warned 1 time(s) (first: Nan, Inf or huge value in QVEL" in capsys.readouterr().err
    # A log that was there before the run is cut back to what it held.
    (tmp_path / "MUJOCO_LOG.TXT").write_text("older line\n")
    before = main_module._mujoco_log_size()
    warn()
    main_module._tidy_mujoco_log(before)
    assert (tmp_path / "MUJOCO_LOG.TXT").read_text() == "older line\n"


def test_failed_training_start_leaves_nothing(tmp_path, capsys):
    """A start that fails (a record without dex_grasp) leaves no run folder: the fixed command is not refused."""
    from dexgys.training.config import load_train_config
    from dexgys.training.run import CONFIG_FILE, _prepare_dir
    from dexgys.training.toy import write_toy_dataset

    data = write_toy_dataset(tmp_path / "data", categories=("mug",), objects_per_category=1, records_per_object=1)
    recs = json.loads((data / "train.json").read_text())
    broken = [dict(recs[0])]
    del broken[0]["dex_grasp"]
    (data / "train.json").write_text(json.dumps(broken))
    run = tmp_path / "run"
    for stage in ("idgc", "all"):
        assert main(["train", stage, "--data", str(data), "--config", "toy", "--out", str(run), "--no-progress"]) == 2
        assert "missing field `dex_grasp`" in capsys.readouterr().err
        assert not run.exists()
    # Into a folder that exists (empty): it stays, empty.
    run.mkdir()
    assert main(["train", "all", "--data", str(data), "--config", "toy", "--out", str(run), "--no-progress"]) == 2
    assert list(run.iterdir()) == []
    # The corrected start is accepted, with any config: nothing says "not empty" or "the config differs".
    (data / "train.json").write_text(json.dumps(recs))
    cfg = load_train_config("toy").with_overrides(root=data.resolve(), max_steps=5)
    _prepare_dir(run, cfg, resume=False)
    assert (run / CONFIG_FILE).is_file()
