"""An append-only log of finished evaluation queries, so that a killed `evaluate_model` run continues where it was.

The file is JSON lines: a header `{"format", "key"}` naming the run (its settings, split, model weights and
query list), then one row per finished query, in query order. A row is written and flushed to disk before the
next query starts; a line cut off by a kill is dropped when the log is opened again. JSON floats round-trip
exactly, so the rows read back are the values that were written, and a resumed run scores what an
uninterrupted one does.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from dexgys.errors import DexgysError

FORMAT = "dexgys-evaluate-model-queries/1"


class QueryLogError(DexgysError, ValueError):
    """A log that belongs to another run, or one that is not a query log."""


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    """The dotted path of the first field where two JSON values differ (None: equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{where}{k}"
            d = _first_difference(a[k], b[k], f"{where}{k}.")
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}length" if where else "length"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{where}{i}.")
            if d is not None:
                return d
        return None
    return None if a == b else where.rstrip(".") or "value"


class QueryLog:
    """Finished query rows of one run in `path`, read on opening; `append` adds the next one."""

    def __init__(self, path: str | Path, key: dict[str, Any]):
        self.path = Path(path)
        self.key = json.loads(json.dumps(key))  # as it will read back (tuples become lists)
        self.rows: list[dict[str, Any]] = []
        if self.path.exists():
            self._read()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._write_line({"format": FORMAT, "key": self.key}, mode="w")

    def _read(self) -> None:
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            # The last line was cut off by a kill: drop it, and the file continues after the last whole row.
            with open(self.path, "r+b") as f:
                f.truncate(end)
        lines = data[:end].decode("utf-8", "replace").splitlines()
        if not lines:
            # Nothing whole was written (a kill during the header): the log starts afresh.
            self._write_line({"format": FORMAT, "key": self.key}, mode="w")
            return
        try:
            head = json.loads(lines[0]) if lines else None
        except json.JSONDecodeError:
            head = None
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise QueryLogError(f"{self.path}: not a query log of `dexgys evaluate-model` (no {FORMAT!r} header)")
        diff = _first_difference(head.get("key"), self.key)
        if diff is not None:
            raise QueryLogError(
                f"{self.path}: written by another run (it differs in {diff!r}); remove it to "
                "start afresh, or rerun with the settings it was written with"
            )
        for n, line in enumerate(lines[1:], start=2):
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise QueryLogError(f"{self.path}, line {n}: not JSON ({exc.msg})") from None
            if not isinstance(row, dict) or row.get("query") != len(self.rows):
                raise QueryLogError(f"{self.path}, line {n}: expected the row of query {len(self.rows)}")
            self.rows.append(row)

    def _write_line(self, doc: dict[str, Any], mode: str = "a") -> None:
        with open(self.path, mode, encoding="utf-8") as f:
            f.write(json.dumps(doc, separators=(",", ":")) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def append(self, row: dict[str, Any]) -> None:
        """Write the row of the next query (`row["query"]` must be the count so far)."""
        if row.get("query") != len(self.rows):
            raise ValueError(f"the next row is query {len(self.rows)}, got {row.get('query')!r}")
        self._write_line(row)
        self.rows.append(json.loads(json.dumps(row)))

    def remove(self) -> None:
        """Delete the log (the run's result is written elsewhere)."""
        self.path.unlink(missing_ok=True)


def partial_path(out: str | Path) -> Path:
    """Where a run that writes its scores to `out` keeps its finished queries until it is done."""
    out = Path(out)
    return out.with_name(out.name + ".partial.jsonl")


def drop_torn_log(log: Path) -> bool:
    """Remove a query log that a kill cut off inside its first line (no whole line: nothing to continue from)."""
    if not log.is_file():
        return False
    with open(log, "rb") as f:
        head = f.read(1 << 20)
    if b"\n" in head:
        return False
    log.unlink()
    return True
