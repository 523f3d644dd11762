"""QueryLog: rows read back as written, a cut-off last line dropped, another run's log refused."""

from __future__ import annotations

import json

import pytest

from dexgys.inference.query_log import FORMAT, QueryLog, QueryLogError, drop_torn_log, partial_path

KEY = {"config": {"n": 8, "sampler": "ddim", "protocols": ["dexgys-fc"]}, "queries": [["P1", "hold it"], ["P2", "x"]]}


def _row(k: int) -> dict:
    return {"query": k, "per": {"idgc": {"cd_cm2": [0.1 + k, 1 / 3]}}, "poses": {"idgc": [[1e-7, -2.5, 3.0]]}}


def test_rows_read_back_exactly(tmp_path):
    path = tmp_path / "sub" / "scores.json.partial.jsonl"
    log = QueryLog(path, KEY)
    assert log.rows == [] and json.loads(path.read_text().splitlines()[0]) == {"format": FORMAT, "key": KEY}
    log.append(_row(0))
    log.append(_row(1))
    again = QueryLog(path, {**KEY, "config": {**KEY["config"], "protocols": ("dexgys-fc",)}})  # tuples read as lists
    assert again.rows == [_row(0), _row(1)]
    assert again.rows[0]["per"]["idgc"]["cd_cm2"][1] == 1 / 3  # floats round-trip bit for bit
    with pytest.raises(ValueError, match="the next row is query 2, got 0"):
        again.append(_row(0))
    again.remove()
    assert not path.exists()


def test_a_line_cut_off_by_a_kill_is_dropped(tmp_path):
    path = tmp_path / "log.jsonl"
    log = QueryLog(path, KEY)
    log.append(_row(0))
    whole = path.read_bytes()
    path.write_bytes(whole + json.dumps(_row(1)).encode()[:17])  # killed in the middle of a write
    again = QueryLog(path, KEY)
    assert again.rows == [_row(0)] and path.read_bytes() == whole
    again.append(_row(1))
    assert QueryLog(path, KEY).rows == [_row(0), _row(1)]


def test_another_runs_log_is_refused(tmp_path):
    path = tmp_path / "log.jsonl"
    QueryLog(path, KEY).append(_row(0))
    other = {**KEY, "config": {**KEY["config"], "n": 4}}
    with pytest.raises(QueryLogError, match=r"log.jsonl: written by another run \(it differs in 'config.n'\)"):
        QueryLog(path, other)
    fewer = {**KEY, "queries": KEY["queries"][:1]}
    with pytest.raises(QueryLogError, match="differs in 'queries.length'"):
        QueryLog(path, fewer)
    bad = tmp_path / "scores.json"
    bad.write_text('{"stages": {}}\n')
    with pytest.raises(QueryLogError, match="scores.json: not a query log"):
        QueryLog(bad, KEY)
    path.write_text(path.read_text() + "{oops\n")
    with pytest.raises(QueryLogError, match="line 3: not JSON"):
        QueryLog(path, KEY)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], json.dumps(_row(1))]) + "\n")
    with pytest.raises(QueryLogError, match="line 2: expected the row of query 0"):
        QueryLog(path, KEY)


def test_a_header_torn_by_a_kill_starts_the_log_afresh(tmp_path) -> None:
    path = tmp_path / "run.partial.jsonl"
    path.write_bytes(b'{"format": "dexgys-evalu')  # killed while writing the first line
    log = QueryLog(path, KEY)
    assert log.rows == []
    assert QueryLog(path, KEY).rows == []  # and reads back as a fresh log


def test_partial_path_is_beside_the_scores(tmp_path) -> None:
    assert partial_path(tmp_path / "scores.json") == tmp_path / "scores.json.partial.jsonl"
    assert str(partial_path("a/b.json")) == "a/b.json.partial.jsonl"  # a str path too


def test_torn_query_log_is_removed(tmp_path) -> None:
    log = tmp_path / "s.json.partial.jsonl"
    log.write_text('{"format": "dexgys-evaluate-mo')  # killed while the header was written
    assert drop_torn_log(log) and not log.exists()
    log.write_text('{"format": "x"}\n{"query": 0')  # a whole header: the log continues, its torn row is dropped later
    assert not drop_torn_log(log) and log.exists()
    assert not drop_torn_log(tmp_path / "absent.jsonl")
