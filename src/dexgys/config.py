"""The one strict reader of config files: TOML (or plain data) -> (nested) dataclasses, every key and value checked.

Every config of the project goes through here, so a typo or a wrong type fails the same way everywhere, with one
line naming the file, the key and the value::

    paper.toml: unknown key `idgc.optim.lrr` = 0.001; [idgc.optim] knows: lr, lr_min, ...
    paper.toml: key `idgc.optim.batch_size` = 1.5: expected an integer
    paper.toml: key `data.val_fraction` = 1.0: must be in [0, 1)

- `read_toml` / `parse_toml`: a file or text -> plain data (a missing file or bad TOML is a one-line error).
- `from_dict(cls, data)`: plain data -> `cls`, recursing into nested dataclasses, `dict[str, <dataclass>]`,
  tuples, lists and `X | None`; fields left out take their defaults. A dataclass may declare value rules as a
  class attribute `RULES = {field: (predicate, "must be ...")}`.
- `load(cls, path)`: both at once.
- `parse_assignments` / `with_overrides`: command-line `KEY=VALUE` changes (`--settle-set iterations=60`) laid
  over a dataclass instance, each value read as its field's type (dotted keys reach nested dataclasses).
- `merge`: one table laid over another (a preset and the file that `extends` it).

Presets are TOML files read with `load` (training configs, build sizes, settling presets); each package keeps its
own error class (passed as `error`), which every project error derives from `DexgysError`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar, Union, get_type_hints

from dexgys.errors import DexgysError

T = TypeVar("T")
Rule = tuple[Callable[[Any], bool], str]
ErrorType = Callable[[str], Exception]


class ConfigError(DexgysError, ValueError):
    """A config file or value is missing or malformed (the message names the file, the key and the value)."""


# ----- tables -------------------------------------------------------------------------------------------------
def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """`base` with `over` on top: tables merge key by key, anything else in `over` replaces `base`'s."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


# ----- files --------------------------------------------------------------------------------------------------
def parse_toml(text: str, source: str, error: ErrorType = ConfigError) -> dict[str, Any]:
    """The plain data of TOML `text`; invalid TOML is `error` naming `source`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: not valid TOML ({exc})") from None


def read_toml(path: str | Path, error: ErrorType = ConfigError, what: str = "config") -> dict[str, Any]:
    """The plain data of TOML file `path`; a missing or unreadable file or invalid TOML is one `error` line."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise error(f"{what} {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{p}: cannot read ({exc})") from None
    return parse_toml(text, str(p), error)


def read_toml_extending(
    path: str | Path,
    locate: Callable[[str, Path], Path],
    error: ErrorType = ConfigError,
    what: str = "config",
    lay: Callable[[dict[str, Any], dict[str, Any]], dict[str, Any]] = merge,
    chain: tuple[Path, ...] = (),
) -> dict[str, Any]:
    """The plain data of TOML file `path` laid over the file its top-level `extends = "NAME"` names.

    `locate(NAME, path)` finds that file (a preset name, or a path relative to `path`'s folder); the base may
    extend another in turn (a circle is an error). `lay(base, over)` combines the two (default `merge`).
    """
    p = Path(path)
    if p.resolve() in chain:
        cycle = " -> ".join(str(c) for c in (*chain, p.resolve()))
        raise error(f"{p}: `extends` goes round in a circle: {cycle}")
    raw = read_toml(p, error, what)
    base = raw.pop("extends", None)
    if base is None:
        return raw
    if not isinstance(base, str) or not base.strip():
        raise error(f"{p}: key `extends` = {base!r}: expected a preset name or a config file path")
    under = read_toml_extending(locate(base, p), locate, error, what, lay, (*chain, p.resolve()))
    return lay(under, raw)


def load(cls: type[T], path: str | Path, error: ErrorType = ConfigError, what: str = "config") -> T:
    """Read TOML file `path` into dataclass `cls` (`read_toml`, then `from_dict`)."""
    return from_dict(cls, read_toml(path, error, what), source=str(path), error=error)


# ----- plain data -> dataclasses ------------------------------------------------------------------------------
def _is_optional(kind: Any) -> tuple[bool, Any]:
    """(True, X) for `X | None` / `Optional[X]`, else (False, kind)."""
    if typing.get_origin(kind) in (Union, types.UnionType):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(kind)) == 2:
            return True, args[0]
    return False, kind


def _typed(value: Any, kind: Any, key: str, source: str, error: ErrorType) -> Any:
    """`value` checked against (and read as) field type `kind`; ints are accepted (and made floats) for floats."""

    def bad(expected: str) -> Exception:
        return error(f"{source}: key `{key}` = {value!r}: expected {expected}")

    optional, kind = _is_optional(kind)
    if optional and value is None:
        return None
    if dataclasses.is_dataclass(kind) and isinstance(kind, type):
        return from_dict(kind, value, source=source, name=key, error=error)
    if kind is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        if not math.isfinite(value):
            raise bad("a finite number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise bad("an array")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(v, args[0], f"{key}[{i}]", source, error) for i, v in enumerate(value))
        if args and len(value) != len(args):
            raise bad(f"an array of {len(args)}")
        return tuple(_typed(v, a, f"{key}[{i}]", source, error) for i, (v, a) in enumerate(zip(value, args)))
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise bad("an array")
        return [_typed(v, args[0], f"{key}[{i}]", source, error) for i, v in enumerate(value)] if args else list(value)
    if origin is dict or kind is dict:
        if not isinstance(value, dict):
            raise bad(f"a table [{key}]")
        if len(args) == 2 and args[1] is not Any:
            return {k: _typed(v, args[1], f"{key}.{k}", source, error) for k, v in value.items()}
        return value
    return value  # Any and types the loader does not know: as given


def check_keys(
    raw: Mapping[str, Any], known: Iterable[str], name: str, source: str, error: ErrorType = ConfigError
) -> None:
    """Refuse the first key of table `name` that is not in `known` (listed in their order in the message)."""
    known = list(known)
    for k, v in raw.items():
        if k not in known:
            key, where = (f"{name}.{k}", f"[{name}]") if name else (k, "the file")
            raise error(f"{source}: unknown key `{key}` = {v!r}; {where} knows: {', '.join(known)}")


def from_dict(cls: type[T], raw: Any, source: str = "<dict>", name: str = "", error: ErrorType = ConfigError) -> T:
    """Build dataclass `cls` from table `raw` (named `name` in messages): unknown keys, missing keys without a
    default, wrong types and values breaking the class's `RULES` are one `error` line each."""
    if not isinstance(raw, dict):
        where = f"key `{name}` = {raw!r}" if name else f"{raw!r}"
        raise error(f"{source}: {where}: expected a table" + (f" [{name}]" if name else ""))
    fs = [f for f in dataclasses.fields(cls) if f.init]  # type: ignore[arg-type]
    check_keys(raw, [f.name for f in fs], name, source, error)
    hints = get_type_hints(cls)
    rules: dict[str, Rule] = getattr(cls, "RULES", {})
    kwargs: dict[str, Any] = {}
    for f in fs:
        key = f"{name}.{f.name}" if name else f.name
        if f.name not in raw:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise error(f"{source}: missing key `{key}`")
            continue
        v = _typed(raw[f.name], hints[f.name], key, source, error)
        if f.name in rules and not rules[f.name][0](v):
            raise error(f"{source}: key `{key}` = {v!r}: {rules[f.name][1]}")
        kwargs[f.name] = v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise error(f"{source}: [{name or cls.__name__}]: {exc}") from exc


# ----- KEY=VALUE overrides ------------------------------------------------------------------------------------
def parse_assignments(items: Iterable[str], error: ErrorType = ConfigError) -> dict[str, str]:
    """{key: value} from `KEY=VALUE` strings (spaces around either stripped); a malformed one is `error`."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise error(f"{item!r} is not KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


_BOOLS = {"true": True, "1": True, "false": False, "0": False}


def _override_value(value: Any, kind: type, key: str, what: str, error: ErrorType) -> Any:
    """`value` (a command-line string or plain data) as field type `kind`; an int must not lose a fraction."""
    try:
        if kind is bool and isinstance(value, str):
            return _BOOLS[value.lower()]
        out = kind(value)
        if kind is int and float(value) != out:
            raise ValueError  # 2.5 iterations would silently become 2
        return out
    except (KeyError, TypeError, ValueError):
        raise error(f"{what} {key}: {value!r} is not a {kind.__name__}") from None


def _field_kind(obj: Any, name: str, hints: dict[str, Any]) -> type:
    """The type a command-line value of field `name` is read as: its annotation's plain type, else its value's."""
    _, inner = _is_optional(hints.get(name))
    return inner if inner in (bool, int, float, str) else type(getattr(obj, name))


def with_overrides(
    base: T, overrides: Mapping[str, Any] | None, what: str = "setting", error: ErrorType = ConfigError
) -> T:
    """A copy of dataclass instance `base` with `overrides` (field name, dotted for a nested dataclass -> value;
    strings are read as the field's type); an unknown field or a value of the wrong type is one `error` line."""
    return _overridden(base, dict(overrides or {}), what, error, "")


def _overridden(base: T, overrides: dict[str, Any], what: str, error: ErrorType, prefix: str) -> T:
    names = [f.name for f in dataclasses.fields(base)]  # type: ignore[arg-type]
    hints = get_type_hints(type(base))
    changes: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        head, dot, rest = key.partition(".")
        if dot and head in names and dataclasses.is_dataclass(getattr(base, head)):
            nested.setdefault(head, {})[rest] = value
            continue
        if key not in names:
            raise error(f"unknown {what} {prefix + key!r}; known: {', '.join(prefix + n for n in names)}")
        changes[key] = _override_value(value, _field_kind(base, key, hints), prefix + key, what, error)
    for head, sub in nested.items():
        changes[head] = _overridden(getattr(base, head), sub, what, error, f"{prefix}{head}.")
    return dataclasses.replace(base, **changes)  # type: ignore[type-var]
