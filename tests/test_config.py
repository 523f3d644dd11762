"""The one strict config loader: files and tables to dataclasses, KEY=VALUE overrides, errors naming file, key, value."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import pytest

from dexgys.config import (
    ConfigError,
    Rule,
    check_keys,
    from_dict,
    load,
    merge,
    parse_assignments,
    parse_toml,
    read_toml,
    read_toml_extending,
    with_overrides,
)
from dexgys.errors import DexgysError


@dataclass(frozen=True)
class Inner:
    kp: float
    kv: float = 0.0
    limit: float | None = None


@dataclass(frozen=True)
class Outer:
    name: str
    steps: int = 10
    on: bool = True
    friction: tuple[float, float] = (0.6, 0.02)
    links: tuple[str, ...] = ()
    inner: Inner = field(default_factory=lambda: Inner(1.0))
    hands: dict[str, Inner] = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    RULES: ClassVar[dict[str, Rule]] = {"steps": (lambda v: v >= 1, "must be >= 1")}


class MyError(DexgysError, ValueError):
    """A package's own error class, which the loader raises when given."""


def test_a_nested_table_becomes_nested_dataclasses() -> None:
    cfg = from_dict(
        Outer,
        {
            "name": "a",
            "steps": 3,
            "friction": [1, 0.5],
            "links": ["x", "y"],
            "inner": {"kp": 2},
            "hands": {"shadow": {"kp": 5.0, "limit": 3.0}},
            "extra": {"k": [1]},
        },
    )
    assert cfg == Outer("a", 3, True, (1.0, 0.5), ("x", "y"), Inner(2.0), {"shadow": Inner(5.0, 0.0, 3.0)}, {"k": [1]})
    assert type(cfg.friction[0]) is float and type(cfg.inner.kp) is float  # ints are read as floats for floats
    assert from_dict(Outer, {"name": "b"}) == Outer("b")  # defaults fill what is left out


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"name": "a", "stepz": 3}, "f.toml: unknown key `stepz` = 3; the file knows: name, steps, on, friction"),
        (
            {"name": "a", "inner": {"kp": 1, "kd": 2}},
            "f.toml: unknown key `inner.kd` = 2; [inner] knows: kp, kv, limit",
        ),
        ({"name": "a", "steps": 1.5}, "f.toml: key `steps` = 1.5: expected an integer"),
        ({"name": "a", "steps": True}, "f.toml: key `steps` = True: expected an integer"),
        ({"name": "a", "on": 1}, "f.toml: key `on` = 1: expected true or false"),
        ({"name": 3}, "f.toml: key `name` = 3: expected a string"),
        ({"name": "a", "friction": [1, 2, 3]}, "f.toml: key `friction` = [1, 2, 3]: expected an array of 2"),
        ({"name": "a", "friction": ["x", 2]}, "f.toml: key `friction[0]` = 'x': expected a number"),
        ({"name": "a", "inner": {"kp": float("nan")}}, "f.toml: key `inner.kp` = nan: expected a finite number"),
        ({"name": "a", "inner": 3}, "f.toml: key `inner` = 3: expected a table [inner]"),
        ({"name": "a", "hands": {"leap": {"kv": 1}}}, "f.toml: missing key `hands.leap.kp`"),
        ({"steps": 2}, "f.toml: missing key `name`"),
        ({"name": "a", "steps": 0}, "f.toml: key `steps` = 0: must be >= 1"),
    ],
)
def test_bad_tables_name_the_file_the_key_and_the_value(raw: dict, message: str) -> None:
    with pytest.raises(MyError, match=re.escape(message)):
        from_dict(Outer, raw, source="f.toml", error=MyError)


def test_the_default_error_is_a_dexgys_error_and_a_value_error() -> None:
    with pytest.raises(ConfigError) as exc:
        from_dict(Outer, [1])
    assert isinstance(exc.value, DexgysError) and isinstance(exc.value, ValueError)
    with pytest.raises(ConfigError, match=r"unknown key `t.b` = 2; \[t\] knows: a"):
        check_keys({"a": 1, "b": 2}, ["a"], "t", "src")


def test_files_missing_invalid_and_loaded(tmp_path: Path) -> None:
    with pytest.raises(MyError, match=rf"^widget config {re.escape(str(tmp_path / 'none.toml'))} does not exist$"):
        read_toml(tmp_path / "none.toml", MyError, "widget config")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}: not valid TOML \("):
        read_toml(bad)
    with pytest.raises(ConfigError, match=r"^<text>: not valid TOML"):
        parse_toml("a = ", "<text>")
    good = tmp_path / "good.toml"
    good.write_text('name = "g"\nfriction = [0.5, 0.1]\n[inner]\nkp = 4\n[hands.allegro]\nkp = 5.0\n')
    assert load(Outer, good) == Outer("g", friction=(0.5, 0.1), inner=Inner(4.0), hands={"allegro": Inner(5.0)})
    good.write_text('name = "g"\nbogus = 1\n')
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(good))}: unknown key `bogus` = 1"):
        load(Outer, good)


def test_extends_lays_a_file_over_its_base(tmp_path: Path) -> None:
    (tmp_path / "base.toml").write_text('name = "base"\nsteps = 4\n[inner]\nkp = 1.0\nkv = 2.0\n')
    (tmp_path / "v.toml").write_text('extends = "base"\n[inner]\nkv = 3.0\n')
    (tmp_path / "loop.toml").write_text('extends = "loop"\n')
    locate = lambda name, _: tmp_path / f"{name}.toml"  # noqa: E731
    raw = read_toml_extending(tmp_path / "v.toml", locate)
    assert from_dict(Outer, raw) == Outer("base", 4, inner=Inner(1.0, 3.0))
    with pytest.raises(ConfigError, match="`extends` goes round in a circle: .*loop.toml -> .*loop.toml"):
        read_toml_extending(tmp_path / "loop.toml", locate)
    assert merge({"a": {"b": 1, "c": 2}, "d": [1]}, {"a": {"c": 3}, "d": [2]}) == {"a": {"b": 1, "c": 3}, "d": [2]}


def test_key_value_overrides() -> None:
    assert parse_assignments(["steps=5", " on = false ", "name=a=b"]) == {"steps": "5", "on": "false", "name": "a=b"}
    for bad in ("steps", "=5"):
        with pytest.raises(ConfigError, match=f"{bad!r} is not KEY=VALUE"):
            parse_assignments([bad])
    base = Outer("a")
    cfg = with_overrides(base, {"steps": "7", "on": "0", "inner.kv": "0.5", "inner.limit": "2", "name": "b"})
    assert cfg == Outer("b", 7, False, inner=Inner(1.0, 0.5, 2.0)) and base == Outer("a")
    assert with_overrides(base, {"steps": 3.0, "inner.kp": 2}).steps == 3
    assert with_overrides(base, None) == base
    with pytest.raises(ConfigError, match="unknown setting 'stepz'; known: name, steps"):
        with_overrides(base, {"stepz": "1"})
    with pytest.raises(ConfigError, match=r"unknown widget setting 'inner.kd'; known: inner.kp, inner.kv"):
        with_overrides(base, {"inner.kd": "1"}, what="widget setting")
    with pytest.raises(ConfigError, match="setting steps: 2.5 is not a int"):
        with_overrides(base, {"steps": 2.5})
    with pytest.raises(ConfigError, match="setting steps: 'many' is not a int"):
        with_overrides(base, {"steps": "many"})
    with pytest.raises(ConfigError, match="setting on: 'yes' is not a bool"):
        with_overrides(base, {"on": "yes"})
