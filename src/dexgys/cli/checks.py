"""Checks the commands run on their inputs and output paths before any work starts.

Each check raises `InputError` (a DexgysError: one `error: ...` line, exit code 2) naming the option, the path
or value, and what is wrong. Output paths are probed by creating (and removing) a temporary file where the output
will go, so that an unwritable place is found before hours of work, not after; nothing is left behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import click
import torch

from dexgys.data.dataset import EXTRAS_FILE, SPLIT_FILES
from dexgys.errors import DexgysError
from dexgys.hands import available_hands
from dexgys.inference.generator import MAX_TEXT_CHARS
from dexgys.objects import ObjectError
from dexgys.objects.loaders import oakink_ids

# Seeds feed numpy (non-negative) and torch generators; 2**32 - 1 is what every RNG in the pipeline accepts.
MAX_SEED = 2**32 - 1
SEED = click.IntRange(0, MAX_SEED)
# Picture sizes: MuJoCo's offscreen buffer is 2048 px a side (dexgys.viz.render).
PIXELS = click.IntRange(16, 2048)
_DEVICE = re.compile(r"^(auto|cpu|cuda|cuda:\d+|mps)$")


class InputError(DexgysError, ValueError):
    """A command-line input or output path is unusable; the message names the option, the value and the fault."""


class FiniteRange(click.FloatRange):
    """click.FloatRange that also refuses nan and infinities (FloatRange lets nan through: no comparison fails)."""

    name = "float range"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        """The number, checked finite and in range."""
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{rv!r} is not a finite number", param, ctx)
        return rv


# ----- output paths ------------------------------------------------------------------------------------------
def _same(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (existing: same inode; else the same resolved path)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(path: Path, folder: Path) -> bool:
    """Whether `path` is `folder` or lies under it."""
    p, f = path.resolve(), folder.resolve()
    return p == f or f in p.parents


def _existing_ancestor(path: Path) -> Path:
    """The nearest part of `path` (itself or a parent) that exists."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def probe_writable(folder: Path, option: str, target: Path) -> None:
    """Raise InputError unless a file can be created in `folder` (or where it would be made); leaves nothing."""
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise InputError(f"{option} {target}: {base} is a file, not a folder, so nothing can be written under it")
    try:
        fd, tmp = tempfile.mkstemp(dir=base, prefix=".dexgys-probe-")
    except OSError as exc:
        raise InputError(f"{option} {target}: cannot write in {base} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(
    path: Path, option: str, inputs: Iterable[tuple[str, Path | None]] = (), suffixes: tuple[str, ...] | None = None
) -> Path:
    """Refuse an output file that is a folder, would overwrite an input (`(what, path)` pairs), has the wrong
    suffix, or cannot be written; returns it."""
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name")
    for what, inp in inputs:
        if inp is not None and _same(path, inp):
            raise InputError(
                f"{option} {path}: is the {what} this command reads; writing it would destroy that "
                "input, choose another path"
            )
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise InputError(f"{option} {path}: expected a {' or '.join(suffixes)} file")
    probe_writable(path.parent, option, path)
    return path


def check_output_dir(path: Path, option: str, inputs: Iterable[tuple[str, Path | None]] = ()) -> Path:
    """Refuse an output folder that is a file, holds or is an input (`(what, path)` pairs), or cannot be written."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: is a file, not a folder")
    for what, inp in inputs:
        if inp is not None and (_same(path, inp) or _inside(inp, path)):
            raise InputError(
                f"{option} {path}: holds the {what} this command reads ({inp}); writing there could "
                "destroy it, choose another folder"
            )
    probe_writable(path, option, path)
    return path


# ----- values ------------------------------------------------------------------------------------------------
def positive_finite(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """click callback: None, or a finite number > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise click.BadParameter(f"must be a finite number > 0, got {value!r}", ctx=ctx, param=param)
    return value


def device_name(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """click callback: a device torch knows (auto, cpu, cuda, cuda:N, mps), available on this machine."""
    if value is None:
        return value
    v = value.strip().lower()
    if not _DEVICE.match(v):
        raise click.BadParameter(f"{value!r} is not a device; use auto, cpu, cuda or cuda:N", ctx=ctx, param=param)
    if v.startswith("cuda"):
        if not torch.cuda.is_available():
            raise click.BadParameter(f"{value!r}: CUDA is not available here (use cpu or auto)", ctx=ctx, param=param)
        if ":" in v and int(v.split(":")[1]) >= torch.cuda.device_count():
            raise click.BadParameter(
                f"{value!r}: this machine has {torch.cuda.device_count()} CUDA device(s)", ctx=ctx, param=param
            )
    return v


def check_text(text: str, option: str = "--text") -> str:
    """A guidance sentence: words (at least one letter), at most the generator's MAX_TEXT_CHARS characters."""
    if not text.strip():
        raise InputError(f"{option}: the sentence is empty (or only spaces)")
    if not any(c.isalpha() for c in text):
        raise InputError(f"{option} {text[:40]!r}: has no words (no letter at all); write the sentence to follow")
    if len(text) > MAX_TEXT_CHARS:
        raise InputError(
            f"{option}: the sentence has {len(text)} characters; at most {MAX_TEXT_CHARS} (the model "
            "reads about 30 words)"
        )
    return text


# ----- input files -------------------------------------------------------------------------------------------
def read_json_file(path: Path, what: str = "file") -> Any:
    """A JSON file's content; InputError naming the file when it is unreadable, not UTF-8 or not JSON."""
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a {what}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); expected a JSON {what}"
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:
        raise InputError(f"{path}: JSON nested too deeply to read") from None


def check_json_list(path: Path, what: str = "records") -> list[Any]:
    """A JSON file holding a non-empty list; InputError otherwise."""
    data = read_json_file(path, f"list of {what}")
    if not isinstance(data, list):
        raise InputError(f"{path}: expected a JSON list of {what}, got a {type(data).__name__}")
    if not data:
        raise InputError(f"{path}: holds no {what} (an empty list)")
    return data


def check_shape_folder(folder: Path, option: str = "--objects") -> list[str]:
    """The object ids of an OakInk-style shape folder; InputError when it is none or holds no object."""
    try:
        ids = oakink_ids(folder)
    except ObjectError as exc:
        raise InputError(f"{option}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{option} {folder}: a meta file is not UTF-8 text ({exc.reason})") from None
    if not ids:
        raise InputError(f"{option} {folder}: the shape folder lists no objects")
    return ids


def check_hand(name: str, option: str = "--hand") -> str:
    """A hand name dexgys knows."""
    names = available_hands()
    if name not in names:
        raise InputError(f"{option}: unknown hand {name!r}; choose from {', '.join(names)}")
    return name


def check_dataset(
    root: Path, option: str = "ROOT", splits: tuple[str, ...] = ("train", "test", "val"), need: tuple[str, ...] = ()
) -> dict[str, Path]:
    """The record files of a DexGYSNet folder ({split: path}), each checked to be readable JSON: a list of
    records, its extras and build summary JSON objects. `need`: splits that must be there."""
    found: dict[str, Path] = {}
    for split in splits:
        for pattern in SPLIT_FILES:
            p = root / pattern.format(split=split)
            if p.is_file():
                found[split] = p
                break
    if not found:
        names = " or ".join(p.format(split="train") for p in SPLIT_FILES)
        raise InputError(f"{option} {root}: no train/test record files ({names}); not a DexGYSNet dataset folder")
    missing = [s for s in need if s not in found]
    if missing:
        names = " or ".join(p.format(split=missing[0]) for p in SPLIT_FILES)
        raise InputError(f"{option} {root}: no {names}")
    for split, path in found.items():
        data = read_json_file(path, "list of records")
        if not isinstance(data, list):
            raise InputError(f"{path}: expected a JSON list of records, got a {type(data).__name__}")
        extras = root / EXTRAS_FILE.format(split=split)
        if extras.is_file() and not isinstance(read_json_file(extras, "extras object"), dict):
            raise InputError(f"{extras}: expected a JSON object (record key -> extra fields)")
    summary = root / "build_summary.json"
    if summary.is_file() and not isinstance(read_json_file(summary, "build summary"), dict):
        raise InputError(f"{summary}: expected a JSON object (the build's summary)")
    return found
