from __future__ import annotations

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from underact.design import store as store_module
from underact.design.store import (
    FORMAT_VERSION,
    Column,
    SweepStore,
    canonical_json,
    inputs_hash,
)
from underact.exceptions import InputError, MissingDependency

COLUMNS = (Column("epsilon", "real"), Column("contacts", "integer"), Column("status", "text"))
INPUTS: dict[str, Any] = {"hand": "sha-abc", "grid": {"n": 3, "step": 0.1},
                          "approaches": [[0.0, 1.0], [2.0, 3.0]], "seed": 1}


def _rows(n_designs: int, n_grasps: int) -> list[tuple[Any, ...]]:
    return [(d, g, d + g / 8, d * n_grasps + g, "stable" if g % 2 else None)
            for d in range(n_designs) for g in range(n_grasps)]


def _open(path: Path, *, resume: bool = False, inputs: dict[str, Any] | None = None,
          columns: tuple[Column, ...] = COLUMNS) -> SweepStore:
    inputs = INPUTS if inputs is None else inputs
    return SweepStore.open(path, run_hash=inputs_hash(inputs), inputs=inputs, columns=columns,
                           resume=resume)


def test_roundtrip_and_meta(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    rows = _rows(3, 4)
    with _open(path) as store:
        assert store.write(rows[::-1]) == len(rows)
        assert store.count() == len(rows)
        assert store.column_names == ("design", "grasp", "epsilon", "contacts", "status")
        assert list(store.iter_rows(batch=5)) == rows  # (design, grasp) order
    with _open(path, resume=True) as store:
        assert list(store.iter_rows()) == rows
        assert store.inputs == json.loads(canonical_json(INPUTS))
        assert store.run_hash == inputs_hash(INPUTS)
        assert store.columns == COLUMNS
    conn = sqlite3.connect(path)
    meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
    assert meta["format_version"] == str(FORMAT_VERSION)
    assert meta["inputs"] == canonical_json(INPUTS)
    assert json.loads(meta["columns"]) == [c.to_dict() for c in COLUMNS]
    assert {"created_at", "underact_version", "run_hash"} <= set(meta)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.sqlite"]  # no temp files


def test_existing_file_without_resume_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    with _open(path) as store:
        store.write(_rows(1, 3))
    with pytest.raises(InputError, match="--resume") as info:
        _open(path)
    assert str(path) in str(info.value) and "--out" in str(info.value)
    with _open(path, resume=True) as store:
        assert store.count() == 3  # untouched


def test_resume_with_other_inputs_names_the_keys(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    _open(path).close()
    other = {**INPUTS, "grid": {"n": 3, "step": 0.2}, "extra": True}
    del other["seed"]
    with pytest.raises(InputError) as info:
        _open(path, resume=True, inputs=other)
    message = str(info.value)
    assert str(path) in message
    for key in ("grid.step", "seed", "extra"):
        assert key in message
    assert "hand" not in message and "grid.n" not in message


def test_resume_with_other_hash_but_same_inputs(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    _open(path).close()
    with pytest.raises(InputError, match="run hash differs"):
        SweepStore.open(path, run_hash="another", inputs=INPUTS, columns=COLUMNS, resume=True)


def test_resume_without_a_file_creates_one(tmp_path: Path) -> None:
    with _open(tmp_path / "new.sqlite", resume=True) as store:
        assert store.count() == 0


def test_resume_with_other_columns_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    _open(path).close()
    with pytest.raises(InputError, match="columns") as info:
        _open(path, resume=True, columns=COLUMNS[:2])
    assert str(path) in str(info.value)


def test_other_format_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    _open(path).close()
    with sqlite3.connect(path) as conn:
        conn.execute("UPDATE meta SET value = '99' WHERE key = 'format_version'")
    conn.close()
    with pytest.raises(InputError, match="format version 99") as info:
        _open(path, resume=True)
    assert str(path) in str(info.value)


def test_text_file_is_not_a_store(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    path.write_text("design,grasp\n0,0\n")
    for opener in (lambda: _open(path, resume=True), lambda: SweepStore.open_read_only(path)):
        with pytest.raises(InputError, match="not an SQLite file") as info:
            opener()
        assert str(path) in str(info.value)
    assert path.read_text() == "design,grasp\n0,0\n"


def test_empty_file_is_not_initialised(tmp_path: Path) -> None:
    path = tmp_path / "empty.sqlite"
    path.touch()
    with pytest.raises(InputError, match="not an SQLite file"):
        _open(path, resume=True)
    assert path.stat().st_size == 0


def test_other_sqlite_file_is_not_a_store(tmp_path: Path) -> None:
    path = tmp_path / "other.sqlite"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE t (x)")
    conn.close()
    with pytest.raises(InputError, match="not an underact sweep store") as info:
        _open(path, resume=True)
    assert str(path) in str(info.value)


def test_replayed_chunk_is_ignored(tmp_path: Path) -> None:
    rows = _rows(2, 3)
    with _open(tmp_path / "s.sqlite") as store:
        assert store.write(rows) == 6
        assert store.write(rows) == 0
        changed = [(d, g, -1.0, -1, "changed") for d, g, *_ in rows[:3]]
        assert store.write(changed + [(5, 0, 1.0, 1, "x")]) == 1
        assert store.count() == 7
        assert list(store.iter_rows())[:6] == rows  # the first write wins


def test_write_validates_rows(tmp_path: Path) -> None:
    with _open(tmp_path / "s.sqlite") as store:
        with pytest.raises(InputError, match="row 1 has 4 values, expected 5"):
            store.write([(0, 0, 1.0, 1, "a"), (0, 1, 1.0, 1)])
        with pytest.raises(InputError, match="row 1, column 'epsilon'"):
            store.write([(1, 0, 1.0, 1, "a"), (1, 1, "high", 1, "a")])
        with pytest.raises(InputError, match="column 'contacts'"):
            store.write([(1, 0, 1.0, 2.5, "a")])
        with pytest.raises(InputError, match="column 'design'"):
            store.write([(np.int64(1), 0, 1.0, 1, "a")])  # would bind as a blob
        with pytest.raises(InputError, match="column 'grasp'"):
            store.write([(1, -1, 1.0, 1, "a")])
        assert store.count() == 0  # a refused write stores nothing of its rows
        assert store.write([(0, 0, np.float64(0.5), 3, None), (0, 1, float("nan"), 2.0, "x")])
        assert list(store.iter_rows()) == [(0, 0, 0.5, 3, None), (0, 1, None, 2, "x")]


def test_columns_are_validated() -> None:
    with pytest.raises(InputError, match="identifier"):
        Column("eps; DROP TABLE results", "real")
    with pytest.raises(InputError, match="reserved"):
        Column("Design", "integer")
    with pytest.raises(InputError, match="kind"):
        Column("x", "float")  # type: ignore[arg-type]


def test_duplicate_columns_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="unique"):
        _open(tmp_path / "s.sqlite", columns=(Column("a", "real"), Column("A", "text")))
    assert not (tmp_path / "s.sqlite").exists()


def test_done_mask(tmp_path: Path) -> None:
    with _open(tmp_path / "s.sqlite") as store:
        assert not store.done_mask(4, 5).any()
        written = [(d, g, 0.0, 0, None) for d, g in [(0, 0), (3, 4), (2, 1), (2, 2)]]
        store.write(written)
        mask = store.done_mask(4, 5)
        assert mask.shape == (4, 5) and mask.dtype == np.bool_
        assert sorted(zip(*np.nonzero(mask), strict=True)) == [(0, 0), (2, 1), (2, 2), (3, 4)]
        with pytest.raises(InputError, match=r"design 3, grasp 4\) outside the 4 × 4 grid"):
            store.done_mask(4, 4)


@pytest.mark.slow
def test_done_mask_memory_is_flat_for_a_million_rows(tmp_path: Path) -> None:
    n_designs, n_grasps = 1000, 1000
    with _open(tmp_path / "s.sqlite", columns=(Column("epsilon", "real"),)) as store:
        for d in range(n_designs):
            store.write([(d, g, 0.5) for g in range(n_grasps) if (d + g) % 7])
        expected = store.count()
        tracemalloc.start()
        mask = store.done_mask(n_designs, n_grasps)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert int(mask.sum()) == expected > 800_000
    assert peak < mask.nbytes + 8 * 2**20  # a Python set of the keys would take > 100 MB


def test_export_csv(tmp_path: Path) -> None:
    rows = _rows(3, 5)
    with _open(tmp_path / "s.sqlite") as store:
        store.write(rows)
        assert store.export_csv(tmp_path / "out.csv", batch=4) == len(rows)
    with (tmp_path / "out.csv").open(newline="") as handle:
        table = list(csv.reader(handle))
    assert table[0] == ["design", "grasp", "epsilon", "contacts", "status"]
    parsed = [(int(d), int(g), float(e), int(c), s or None) for d, g, e, c, s in table[1:]]
    assert parsed == rows
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "s.sqlite"]


def test_export_parquet(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    rows = _rows(3, 5)
    with _open(tmp_path / "s.sqlite") as store:
        store.write(rows)
        assert store.export_parquet(tmp_path / "out.parquet", batch=4) == len(rows)
        assert store.export_parquet(tmp_path / "out.parquet") == len(rows)  # replaces
    table = pq.read_table(tmp_path / "out.parquet")
    assert table.column_names == ["design", "grasp", "epsilon", "contacts", "status"]
    assert [tuple(r.values()) for r in table.to_pylist()] == rows
    assert str(table.schema.field("epsilon").type) == "double"
    assert table.schema.metadata[b"underact.run_hash"].decode() == inputs_hash(INPUTS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.parquet", "s.sqlite"]


def test_export_empty_store(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    with _open(tmp_path / "s.sqlite") as store:
        assert store.export_parquet(tmp_path / "out.parquet") == 0
        assert store.export_csv(tmp_path / "out.csv") == 0
    assert pq.read_table(tmp_path / "out.parquet").num_rows == 0
    assert (tmp_path / "out.csv").read_text().strip() == "design,grasp,epsilon,contacts,status"


def test_export_parquet_without_pyarrow(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with _open(tmp_path / "s.sqlite") as store:
        with pytest.raises(MissingDependency, match=r"pip install 'underact\[parquet\]'"):
            store.export_parquet(tmp_path / "out.parquet")
    assert not (tmp_path / "out.parquet").exists()


def test_export_to_a_missing_folder(tmp_path: Path) -> None:
    with _open(tmp_path / "s.sqlite") as store:
        with pytest.raises(InputError, match="nowhere"):
            store.export_csv(tmp_path / "nowhere" / "out.csv")


def test_read_only_view_while_writing(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with _open(path) as writer:
        writer.write(_rows(1, 2))
        with SweepStore.open_read_only(path) as reader:
            assert reader.count() == 2 and reader.columns == COLUMNS
            writer.write(_rows(2, 2))
            assert reader.count() == 4  # sees each committed write
            with pytest.raises(InputError, match="read-only"):
                reader.write(_rows(1, 1))
    with pytest.raises(InputError, match="no such sweep store"):
        SweepStore.open_read_only(tmp_path / "missing.sqlite")


def test_inputs_hash_is_canonical() -> None:
    a = {"b": [1, 2.5], "a": {"y": 0.1, "x": "s"}}
    b = {"a": {"x": "s", "y": 0.1}, "b": (1, 2.5)}
    assert inputs_hash(a) == inputs_hash(b)
    assert inputs_hash({"a": np.float64(0.1), "b": np.arange(2)}) == inputs_hash(
        {"a": 0.1, "b": [0, 1]})
    assert inputs_hash({"a": 1}) != inputs_hash({"a": 1.0})
    assert inputs_hash({"a": 0.1 + 0.2}) != inputs_hash({"a": 0.3})  # repr, not rounded
    assert canonical_json(a) == '{"a":{"x":"s","y":0.1},"b":[1,2.5]}'
    with pytest.raises(InputError, match="JSON"):
        inputs_hash({"a": float("nan")})
    with pytest.raises(InputError, match="set"):
        inputs_hash({"a": {1, 2}})


_CHILD = textwrap.dedent("""
    import sys
    from underact.design.store import Column, SweepStore
    path, chunk = sys.argv[1], int(sys.argv[2])
    store = SweepStore.open(path, run_hash="h", inputs={"a": 1}, resume=True,
                            columns=[Column("value", "real"), Column("label", "text")])
    k = store.count() // chunk
    while True:
        store.write([(k, g, k + g / 1024, f"{k}-{g}" * 8) for g in range(chunk)])
        print(k, flush=True)
        k += 1
""")


def test_sigkill_between_writes_keeps_every_committed_chunk(tmp_path: Path) -> None:
    path, chunk = tmp_path / "s.sqlite", 400
    rng = np.random.default_rng(7)
    committed = -1
    for _ in range(3):  # kill, resume the killed store, kill again
        child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(chunk)],
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None
        target = committed + int(rng.integers(5, 25))
        try:
            for line in child.stdout:
                committed = int(line)
                if committed >= target:
                    break
        finally:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
            child.stdout.close()
        assert child.returncode == -signal.SIGKILL
        conn = sqlite3.connect(path)
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        conn.close()
        with SweepStore.open(path, run_hash="h", inputs={"a": 1}, resume=True,
                             columns=[Column("value", "real"), Column("label", "text")]) as store:
            rows = list(store.iter_rows())
        n_chunks = len(rows) // chunk
        assert len(rows) == n_chunks * chunk  # whole chunks only
        assert n_chunks >= committed + 1  # nothing reported as committed is lost
        assert rows == [(k, g, k + g / 1024, f"{k}-{g}" * 8)
                        for k in range(n_chunks) for g in range(chunk)]  # a prefix, intact
        committed = n_chunks - 1


def test_a_full_disk_is_one_error_and_keeps_what_was_stored(tmp_path: Path) -> None:
    """SQLite's own SQLITE_FULL (the file may not grow): no traceback, no row lost, resumable."""
    path = tmp_path / "sweep.sqlite"
    first, rest = _rows(2, 4), [(k, g, 0.5, 1, "x" * 4000) for k in range(2, 40) for g in range(4)]
    with _open(path) as store:
        store.write(first)
        pages = store._conn.execute("PRAGMA page_count").fetchone()[0]
        store._conn.execute(f"PRAGMA max_page_count = {pages}")  # the disk is full now
        with pytest.raises(InputError, match=r"cannot store results: database or disk is full.*"
                                             r"--resume"):
            store.write(rest)
        assert sorted(store.iter_rows()) == sorted(first)  # the failed batch left nothing
        store._conn.execute("PRAGMA max_page_count = 1073741823")  # space freed
        assert store.write(rest) == len(rest)
    with _open(path, resume=True) as store:
        assert store.count() == len(first) + len(rest)


def test_a_second_writer_is_refused_while_a_run_holds_the_store(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = tmp_path / "sweep.sqlite"
    with _open(path):
        with pytest.raises(InputError, match="another underact run is writing this store"):
            _open(path, resume=True)
        # another process too (flock is per open file, so this is the case that matters)
        code = ("import sys; from pathlib import Path; from underact.design.store import "
                "SweepStore, inputs_hash\n"
                f"inputs = {INPUTS!r}\n"
                "try:\n"
                f"    SweepStore.open(Path({str(path)!r}), run_hash=inputs_hash(inputs), "
                "inputs=inputs, columns=(), resume=True)\n"
                "except Exception as err:\n"
                "    print(err); sys.exit(3)\n")
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 3 and "another underact run" in done.stdout, done
    with _open(path, resume=True):  # released with the store
        pass


@pytest.mark.skipif(not hasattr(os, "fork"), reason="forked workers only")
def test_a_forked_worker_does_not_keep_the_writers_lock(tmp_path: Path) -> None:
    """A local worker forked while the driver writes: when the driver dies first, the lock
    must go with it, or the worker's copy keeps a --resume locked out."""
    path = tmp_path / "sweep.sqlite"
    store = _open(path)
    child = os.fork()
    if child == 0:  # the worker: its copy of the lock descriptor is closed
        try:
            os.fstat(store._lock)  # type: ignore[arg-type]
        except OSError:
            os._exit(0)
        os._exit(1)
    _, status = os.waitpid(child, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    lock, store._lock = store._lock, None  # the driver dies: its descriptor closes, no cleanup
    store_module._HELD_LOCKS.discard(lock)  # type: ignore[arg-type]
    os.close(lock)  # type: ignore[arg-type]
    with _open(path, resume=True):  # a new run is not refused
        pass
    store.close()


def test_the_stub_of_a_run_killed_before_its_first_row_is_replaced(tmp_path: Path) -> None:
    path = tmp_path / "sweep.sqlite"
    _open(path).close()  # created, then the run died (SIGKILL: no cleanup) with no row
    other = {**INPUTS, "grid": {"n": 4}}
    with _open(path, inputs=other) as store:  # no --resume needed, other inputs are fine
        assert store.inputs == other and store.count() == 0
        store.write([(0, 0, 0.1, 3, "ok")])
    with pytest.raises(InputError, match="already exists"):  # with a row it is kept
        _open(path, inputs=INPUTS)
