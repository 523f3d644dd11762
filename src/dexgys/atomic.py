"""Atomic file writes: write beside the target, then rename, so a killed job never leaves half a file."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def _file_mode() -> int:
    """The mode a plain open() would give a new file under the current umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` through a temp file in the same folder and os.replace."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        # mkstemp makes the file owner-only (0600); outputs are meant to be shared like any written file.
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Atomic write of UTF-8 text."""
    return write_bytes_atomic(path, text.encode())


def write_json_atomic(
    path: str | Path, data: Any, indent: int | None = None, compact: bool = False, newline: bool = True
) -> Path:
    """Atomic write of JSON (NaN and infinities refused; `compact` drops the spaces after separators)."""
    text = json.dumps(data, indent=indent, allow_nan=False, separators=(",", ":") if compact else None)
    return write_text_atomic(path, text + ("\n" if newline else ""))
