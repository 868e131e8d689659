"""Sweep results store: one SQLite row per (design, grasp) evaluation, resumable.

A store is one SQLite file in WAL mode with two tables:

* ``meta (key TEXT PRIMARY KEY, value TEXT)``: ``format_version``, ``run_hash``, ``inputs``
  (canonical JSON, see :func:`canonical_json`), ``columns`` (JSON list of ``{name, kind}``),
  ``created_at`` (UTC, ISO 8601) and ``underact_version``;
* ``results (design INTEGER, grasp INTEGER, <value columns>, PRIMARY KEY (design, grasp))``,
  a ``WITHOUT ROWID`` table, so rows are stored and read in (design, grasp) order.

Every value column carries a ``CHECK`` on its storage class (``integer`` / ``real`` / ``text``,
or NULL), and the keys must be integers ≥ 0, so a wrongly typed value fails the write instead of
being stored silently (a numpy integer, for instance, would otherwise bind as an 8-byte blob).

Durability: each :meth:`SweepStore.write` is one transaction; with ``journal_mode=WAL`` and
``synchronous=NORMAL`` a committed transaction survives the writing process being killed
(a power cut may lose the last transactions, never corrupt the file). Re-writing a row that is
already stored is a no-op (``ON CONFLICT (design, grasp) DO NOTHING``), so a replayed chunk is
harmless. There is a single writer (the sweep driver); readers may open the file concurrently
(:meth:`SweepStore.open_read_only`, or any SQLite client).
"""

from __future__ import annotations

import csv
import json
import os
import re
import sqlite3
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from hashlib import sha256
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, get_args

import numpy as np

from underact.atomic import discard_temporary, sibling_temp_file
from underact.exceptions import InputError, MissingDependency
from underact.typed import BoolArray

__all__ = ["FORMAT_VERSION", "Column", "ColumnKind", "SweepStore", "canonical_json",
           "inputs_hash", "lock_file", "writer_lock"]

FORMAT_VERSION = 1
"""Version of the store layout written by this module; another version is refused."""

ColumnKind = Literal["integer", "real", "text"]

_KEYS = ("design", "grasp")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_SQLITE_HEADER = b"SQLite format 3\x00"
_FETCH = 16384  # rows per fetchmany in done_mask (≈ 2.5 MB of Python tuples)
_BUSY_TIMEOUT = 10.0  # [s] wait this long for a lock held by another connection


@dataclass(frozen=True, slots=True)
class Column:
    """A value column of the results table (the keys ``design``, ``grasp`` are implicit).

    Attributes
    ----------
    name
        An identifier (letters, digits, underscore; not ``design`` or ``grasp``).
    kind
        ``"integer"``, ``"real"`` or ``"text"``; every column also accepts NULL (``None``, and
        NaN, which SQLite stores as NULL).
    """

    name: str
    kind: ColumnKind

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise InputError(f"column name must be an identifier, got {self.name!r}")
        if self.name.lower() in _KEYS:
            raise InputError(f"column name {self.name!r} is reserved for the key")
        if self.kind not in get_args(ColumnKind):
            raise InputError(f"column {self.name!r}: kind must be one of "
                             f"{', '.join(get_args(ColumnKind))}, got {self.kind!r}")

    def to_dict(self) -> dict[str, str]:
        """``{"name": ..., "kind": ...}``, as recorded in the store's meta table."""
        return {"name": self.name, "kind": self.kind}


def canonical_json(document: Any) -> str:
    """Canonical JSON: sorted keys, no spaces, floats as ``repr``, tuples as lists.

    numpy scalars and arrays are converted to Python numbers and lists. ``1`` and ``1.0`` are
    different documents.

    Raises
    ------
    InputError
        NaN or infinity, or a value JSON cannot hold (the message names its type).
    """
    try:
        return json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                          allow_nan=False, default=_jsonable)
    except (TypeError, ValueError) as err:  # NaN, inf, a circular reference, mixed key types
        raise InputError(f"inputs are not canonical JSON: {err}") from err


def inputs_hash(inputs: Mapping[str, Any]) -> str:
    """Hex sha256 of :func:`canonical_json` of ``inputs`` (independent of key order)."""
    return sha256(canonical_json(dict(inputs)).encode("utf-8")).hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise InputError(f"inputs are not JSON: a value of type {type(value).__name__}")


class SweepStore:
    """An open results store (module docstring). Use :meth:`open` or :meth:`open_read_only`.

    Also a context manager that closes the connection on exit. A store that :meth:`open`
    created is removed again when the block ends with an exception before any row was written
    (an input refused by the first task, a Ctrl-C during start-up), so that the same command,
    corrected, can run again without --resume.
    """

    __slots__ = ("_conn", "_created", "_insert", "_lock", "_read_only", "columns", "inputs",
                 "path", "run_hash")

    def __init__(self, conn: sqlite3.Connection, *, path: Path, run_hash: str,
                 inputs: dict[str, Any], columns: tuple[Column, ...], read_only: bool) -> None:
        self._conn = conn
        self._read_only = read_only
        self._created = False  # by this open(): removed again if the run dies with no row
        self._lock: int | None = None  # the writer's lock file descriptor (open())
        self.path = path
        """The store file."""
        self.run_hash = run_hash
        """The run hash the store was created with."""
        self.inputs = inputs
        """The inputs the store was created with (parsed from the meta table)."""
        self.columns = columns
        """The value columns, in row order after ``design, grasp``."""
        names = ", ".join(_quote(n) for n in self.column_names)
        marks = ", ".join("?" * len(self.column_names))
        self._insert = (f"INSERT INTO results ({names}) VALUES ({marks}) "
                        "ON CONFLICT (design, grasp) DO NOTHING")

    # ---- opening -------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str | Path, *, run_hash: str, inputs: Mapping[str, Any],
             columns: Sequence[Column], resume: bool) -> SweepStore:
        """Create a new store at ``path``, or reopen the one there to resume the same run.

        Parameters
        ----------
        path
            The store file (conventionally ``*.sqlite``). Its folder must exist.
        run_hash
            Identifies the run (e.g. :func:`inputs_hash` of ``inputs`` plus anything else the
            results depend on); a store is only resumed by the same hash.
        inputs
            JSON-able description of the run, stored as canonical JSON; on a hash mismatch the
            error names the keys (dotted paths) whose values differ.
        columns
            The value columns.
        resume
            Reopen an existing store of the same run. Without it an existing file is refused,
            never overwritten. With it and no file, a new store is created.

        Raises
        ------
        InputError
            The file exists and ``resume`` is false; it is not an SQLite file, not a sweep store,
            of another format version or with other columns; ``run_hash`` differs; the folder
            is missing or not writable. Every message names the file.
        """
        path = Path(path)
        columns = tuple(columns)
        _check_columns(columns)
        inputs_text = canonical_json(dict(inputs))
        lock = _writer_lock(path)
        try:
            created = not path.exists()
            if not created and not resume:
                if _stored_rows(path) != 0:
                    raise InputError(f"{path}: a sweep store already exists here; resume it "
                                     "(--resume; resume=True), or choose another folder (--out)")
                _remove_store(path)  # the stub of a run killed before its first row
                created = True
            if created:
                _create(path, run_hash=run_hash, inputs_text=inputs_text, columns=columns)
            store = cls._attach(path, read_only=False)
        except BaseException:
            _unlock(path, lock)
            raise
        store._created, store._lock = created, lock
        try:
            _check_same_run(store, path, columns=columns, run_hash=run_hash,
                            inputs_text=inputs_text)
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def open_read_only(cls, path: str | Path) -> SweepStore:
        """Open an existing store for reading (export, reports), whatever run wrote it.

        Safe while the writer is running: each query sees the last committed state.

        Raises
        ------
        InputError
            The file is missing, not an SQLite file, not a sweep store or of another format
            version.
        """
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no such sweep store")
        return cls._attach(path, read_only=True)

    @classmethod
    def _attach(cls, path: Path, *, read_only: bool) -> SweepStore:
        """Connect to an existing store file and read its meta (closed again on failure)."""
        _check_header(path)
        conn = _connect(path, read_only=read_only)
        try:
            return cls._from_meta(conn, path, _read_meta(conn, path), read_only=read_only)
        except BaseException:
            conn.close()
            raise

    @classmethod
    def _from_meta(cls, conn: sqlite3.Connection, path: Path, meta: dict[str, str], *,
                   read_only: bool) -> SweepStore:
        try:
            inputs = json.loads(meta["inputs"])
            columns = tuple(Column(c["name"], c["kind"]) for c in json.loads(meta["columns"]))
            run_hash = meta["run_hash"]
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(f"{path}: the meta table of this sweep store is damaged "
                             f"({type(err).__name__}: {err})") from err
        return cls(conn, path=path, run_hash=run_hash, inputs=inputs, columns=columns,
                   read_only=read_only)

    # ---- context manager -----------------------------------------------------------------

    def close(self) -> None:
        """Close the connection and release the writer's lock (idempotent)."""
        self._conn.close()
        _unlock(self.path, self._lock)
        self._lock = None

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        empty = exc_type is not None and self._created and self._is_empty()
        self.close()
        if empty:
            _remove_store(self.path)

    def _is_empty(self) -> bool:
        try:
            return self.count() == 0
        except sqlite3.Error:
            return False

    # ---- reading -------------------------------------------------------------------------

    @property
    def column_names(self) -> tuple[str, ...]:
        """Names of a full row: ``("design", "grasp", *value column names)``."""
        return _KEYS + tuple(c.name for c in self.columns)

    def row(self, design: int, grasp: int) -> dict[str, Any] | None:
        """The stored row (design, grasp) by column name, or None when it is not stored."""
        names = ", ".join(_quote(n) for n in self.column_names)
        found = self._conn.execute(f"SELECT {names} FROM results WHERE design = ? AND grasp = ?",
                                   (int(design), int(grasp))).fetchone()
        return None if found is None else dict(zip(self.column_names, found, strict=True))

    def design_rows(self, design: int) -> list[tuple[Any, ...]]:
        """The stored rows ``(design, grasp, *values)`` of one design, in grasp order."""
        names = ", ".join(_quote(n) for n in self.column_names)
        return self._conn.execute(f"SELECT {names} FROM results WHERE design = ? "
                                  "ORDER BY grasp", (int(design),)).fetchall()

    def count(self) -> int:
        """Number of stored rows."""
        return int(self._conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])

    def done_mask(self, n_designs: int, n_grasps: int) -> BoolArray:
        """Which (design, grasp) evaluations are stored.

        Reads the keys in chunks, so memory is the mask plus one chunk, whatever the row count.

        Returns
        -------
        (n_designs, n_grasps) bool
            True where a row is stored.

        Raises
        ------
        InputError
            A stored key lies outside the grid (the store belongs to another grid).
        """
        mask = np.zeros((n_designs, n_grasps), dtype=bool)
        cursor = self._conn.execute("SELECT design, grasp FROM results")
        while chunk := cursor.fetchmany(_FETCH):
            keys = np.array(chunk, dtype=np.int64)
            outside = (keys[:, 0] >= n_designs) | (keys[:, 1] >= n_grasps)
            if outside.any():
                design, grasp = keys[np.argmax(outside)]
                raise InputError(f"{self.path}: holds the row (design {design}, grasp {grasp}) "
                                 f"outside the {n_designs} × {n_grasps} grid")
            mask[keys[:, 0], keys[:, 1]] = True
        return mask

    def iter_rows(self, batch: int = 10000) -> Iterator[tuple[Any, ...]]:
        """Stored rows ``(design, grasp, *values)`` in (design, grasp) order.

        Rows are fetched ``batch`` at a time; NULL values come back as ``None``. The rows are a
        consistent snapshot taken when iteration starts.
        """
        for rows in self._batches(batch):
            yield from rows

    def _batches(self, batch: int) -> Iterator[list[tuple[Any, ...]]]:
        if batch < 1:
            raise InputError(f"batch must be ≥ 1, got {batch!r}")
        names = ", ".join(_quote(n) for n in self.column_names)
        cursor = self._conn.execute(f"SELECT {names} FROM results ORDER BY design, grasp")
        while rows := cursor.fetchmany(batch):
            yield rows

    # ---- writing -------------------------------------------------------------------------

    def write(self, rows: Sequence[tuple[Any, ...]]) -> int:
        """Store ``rows`` in one transaction; rows already stored are left as they are.

        Parameters
        ----------
        rows
            Tuples ``(design, grasp, *values)``, values in column order: Python ``int``,
            ``float``, ``str`` or ``None`` (numpy floats are fine, numpy integers are not).

        Returns
        -------
        int
            Rows newly stored (replayed rows are not counted).

        Raises
        ------
        InputError
            The store is read-only, a row has the wrong length, a key is not an integer ≥ 0 or
            a value has the wrong type (the message names the row and the column); SQLite
            cannot write (a full disk): the transaction is rolled back, earlier rows stay.
        """
        if self._read_only:
            raise InputError(f"{self.path}: opened read-only")
        width = len(self.column_names)
        for i, row in enumerate(rows):
            if len(row) != width:
                raise InputError(f"{self.path}: row {i} has {len(row)} values, expected {width} "
                                 f"({', '.join(self.column_names)})")
        try:
            with _transaction(self._conn):
                cursor = self._conn.executemany(self._insert, rows)
        except (sqlite3.IntegrityError, sqlite3.ProgrammingError) as err:
            raise InputError(f"{self.path}: {_bad_value(rows, self.column_names, self.columns)}"
                             f" ({err})") from err
        except sqlite3.Error as err:  # the disk is full, the file system went read-only, …
            raise InputError(f"{self.path}: cannot store results: {err}. The rows stored so "
                             "far are kept; fix that, then run the same command again with "
                             "--resume (resume=True)") from err
        return max(cursor.rowcount, 0)

    # ---- export --------------------------------------------------------------------------

    def export_csv(self, path: str | Path, *, batch: int = 10000) -> int:
        """Write all rows to a CSV file with a header row, atomically.

        NULL values are empty fields; floats are written with ``repr`` (exact round trip).

        Returns
        -------
        int
            Rows written.

        Raises
        ------
        InputError
            The target folder is missing or not writable.
        """
        written = 0
        with _atomic_output(Path(path)) as tmp, tmp.open("w", newline="",
                                                         encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.column_names)
            for rows in self._batches(batch):
                writer.writerows(rows)
                written += len(rows)
        return written

    def export_parquet(self, path: str | Path, *, batch: int = 65536) -> int:
        """Write all rows to a Parquet file (one row group per batch), atomically.

        Types: keys and integer columns int64, real float64, text string, all nullable. The
        schema metadata holds ``underact.run_hash`` and ``underact.inputs``.

        Returns
        -------
        int
            Rows written.

        Raises
        ------
        MissingDependency
            pyarrow is not installed (``pip install 'underact[parquet]'``).
        InputError
            The target folder is missing or not writable.
        """
        pa, pq = _import_pyarrow()
        types = {"integer": pa.int64(), "real": pa.float64(), "text": pa.string()}
        fields = [pa.field(k, pa.int64(), nullable=False) for k in _KEYS]
        fields += [pa.field(c.name, types[c.kind]) for c in self.columns]
        schema = pa.schema(fields, metadata={"underact.run_hash": self.run_hash,
                                             "underact.inputs": canonical_json(self.inputs)})
        written = 0
        with _atomic_output(Path(path)) as tmp, pq.ParquetWriter(str(tmp), schema) as writer:
            for rows in self._batches(batch):
                arrays = [pa.array(values, type=f.type)
                          for values, f in zip(zip(*rows, strict=True), fields, strict=True)]
                writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
                written += len(rows)
        return written


# ---- helpers -------------------------------------------------------------------------------


def _quote(name: str) -> str:
    return f'"{name}"'  # names are validated identifiers


def _check_columns(columns: tuple[Column, ...]) -> None:
    names = [c.name.lower() for c in columns]
    if len(set(names)) != len(names):
        raise InputError(f"column names must be unique, got {[c.name for c in columns]}")


def _schema(columns: tuple[Column, ...]) -> str:
    keys = [f"{k} INTEGER NOT NULL CHECK (typeof({k}) = 'integer' AND {k} >= 0)" for k in _KEYS]
    values = [f"{_quote(c.name)} {c.kind.upper()} "
              f"CHECK (typeof({_quote(c.name)}) IN ('{c.kind}', 'null'))" for c in columns]
    return (f"CREATE TABLE results ({', '.join(keys + values)}, "
            "PRIMARY KEY (design, grasp)) WITHOUT ROWID")


def _connect(path: Path, *, read_only: bool) -> sqlite3.Connection:
    """A connection in autocommit mode (transactions are explicit), WAL, synchronous=NORMAL."""
    try:
        if read_only:
            conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True,
                                   timeout=_BUSY_TIMEOUT, isolation_level=None)
        else:
            conn = sqlite3.connect(path, timeout=_BUSY_TIMEOUT, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
    except sqlite3.Error as err:
        raise InputError(f"{path}: cannot open as a sweep store: {err}") from err
    return conn


def lock_file(path: Path) -> Path:
    """The lock file a run holds while it writes the store at ``path`` (hidden, beside it)."""
    return path.with_name(f".{path.name}.lock")


_HELD_LOCKS: set[int] = set()  # this process's writer-lock descriptors


def _close_inherited_locks() -> None:
    """In a forked child (a local worker): drop the driver's lock descriptors.

    A flock lasts while any descriptor of it is open, so a worker that kept its copy would keep
    the store locked after the driver died, and ``--resume`` would be refused.
    """
    for fd in _HELD_LOCKS:
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_inherited_locks)


@contextmanager
def writer_lock(path: Path, *, what: str) -> Iterator[None]:
    """Hold the writer's lock of ``path`` (:func:`lock_file`) for the block: one run at a time.

    ``what`` names what is written in the refusal (``"run folder"``), as the store's lock names
    the store.

    Raises
    ------
    InputError
        Another process holds it, or the folder is not writable.
    """
    lock = _writer_lock(path, what=what)
    try:
        yield
    finally:
        _unlock(path, lock)


def _writer_lock(path: Path, *, what: str = "store") -> int | None:
    """Hold an exclusive lock on :func:`lock_file` for as long as a run writes the store.

    Returns the descriptor (None where nothing can be locked: no ``flock``, or a file system
    without locks). A second run on the same
    store is refused rather than left to compute the same rows (or to replace a store a run has
    just created).

    Raises
    ------
    InputError
        Another process holds the lock, or the folder is not writable.
    """
    try:
        import fcntl
    except ImportError:  # no flock (Windows): runs are not guarded against each other
        return None
    try:
        fd = os.open(lock_file(path), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as err:
        raise InputError(f"{path}: cannot write a {what} here: "
                         f"{err.strerror or err}") from err
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise InputError(f"{path}: another underact run is writing this {what} now; let it "
                         "finish (or stop it), or choose another --out") from None
    except OSError:  # a file system without locks: run unguarded rather than not at all
        os.close(fd)
        lock_file(path).unlink(missing_ok=True)
        return None
    _HELD_LOCKS.add(fd)
    return fd


def _unlock(path: Path, lock: int | None) -> None:
    """Release the writer's lock; its file goes with it, so a run leaves none behind."""
    if lock is not None:
        lock_file(path).unlink(missing_ok=True)
        _HELD_LOCKS.discard(lock)
        os.close(lock)  # closing the descriptor releases its flock


def _stored_rows(path: Path) -> int | None:
    """Rows in the store at ``path``; None where it is not a readable store."""
    try:
        with SweepStore.open_read_only(path) as store:
            return store.count()
    except (InputError, sqlite3.Error):
        return None


def _remove_store(path: Path) -> None:
    """Delete a store's files (its lock file goes when its writer closes it)."""
    for suffix in ("", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)


def _create(path: Path, *, run_hash: str, inputs_text: str, columns: tuple[Column, ...]) -> None:
    """Build the store in a temporary file next to ``path``, then link it into place."""
    from underact import __version__

    meta = {"format_version": str(FORMAT_VERSION), "run_hash": run_hash, "inputs": inputs_text,
            "columns": json.dumps([c.to_dict() for c in columns]),
            "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
            "underact_version": __version__}
    try:
        fd, tmp = sibling_temp_file(path, ".creating")
    except OSError as err:
        raise InputError(f"{path}: cannot create a sweep store here: "
                         f"{err.strerror or err}") from err
    os.close(fd)
    try:
        conn = _connect(tmp, read_only=False)
        try:
            with _transaction(conn):
                conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                conn.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())
                conn.execute(_schema(columns))
        finally:
            conn.close()  # the last connection checkpoints and removes the -wal file
        _link_into_place(tmp, path)
    finally:
        discard_temporary(tmp)


def _link_into_place(tmp: Path, path: Path) -> None:
    """Give ``tmp`` the name ``path`` without ever replacing an existing file."""
    try:
        os.link(tmp, path)
    except FileExistsError as err:
        raise InputError(f"{path}: a sweep store already exists here; resume it (--resume; "
                         "resume=True), or choose another folder (--out)") from err
    except OSError:  # a file system without hard links
        if path.exists():
            raise InputError(f"{path}: a sweep store already exists here") from None
        os.replace(tmp, path)


def _check_header(path: Path) -> None:
    """Refuse anything but an SQLite file before SQLite opens (and may initialise) it."""
    try:
        with path.open("rb") as handle:
            header = handle.read(len(_SQLITE_HEADER))
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err.strerror or err}") from err
    if header != _SQLITE_HEADER:
        raise InputError(f"{path}: not an SQLite file, so not a sweep store")


def _read_meta(conn: sqlite3.Connection, path: Path) -> dict[str, str]:
    try:
        rows = conn.execute("SELECT key, value FROM meta").fetchall()
        conn.execute("SELECT design, grasp FROM results LIMIT 0")
    except sqlite3.DatabaseError as err:
        raise InputError(f"{path}: an SQLite file but not an underact sweep store "
                         f"({err})") from err
    meta = {str(k): str(v) for k, v in rows}
    version = meta.get("format_version")
    if version != str(FORMAT_VERSION):
        raise InputError(f"{path}: a sweep store of format version {version}; this underact "
                         f"reads version {FORMAT_VERSION}")
    return meta


def _check_same_run(store: SweepStore, path: Path, *, columns: tuple[Column, ...],
                    run_hash: str, inputs_text: str) -> None:
    if store.columns == columns and store.run_hash == run_hash:
        return
    inputs = json.loads(inputs_text)
    stored_kind, kind = _run_kind(store.inputs), _run_kind(inputs)
    if stored_kind != kind:
        raise InputError(f"{path}: holds a {stored_kind} run, not a {kind}; resume it with "
                         f"'underact {stored_kind} ... --resume', or choose another --out")
    differing = _differences(store.inputs, inputs)
    stored_names, names = [c.name for c in store.columns], [c.name for c in columns]
    if store.columns != columns and sorted(stored_names) == sorted(names):
        grid = [n for n in stored_names if n in store.inputs.get("grid", {})] or stored_names
        raise InputError(f"{path}: the stored run has its design parameters in another order "
                         f"({', '.join(grid)}); give them in that order to resume it, or "
                         "choose another --out")
    if differing:
        what = (f"the inputs differ in: {', '.join(differing[:12])}"
                + (f" and {len(differing) - 12} more" if len(differing) > 12 else ""))
    elif store.columns != columns:
        what = (f"the recorded inputs are equal but the value columns differ (stored: "
                f"{', '.join(stored_names)}; now: {', '.join(names)})")
    else:
        what = ("the recorded inputs are equal but the run hash differs (stored "
                f"{store.run_hash[:12]}…, now {run_hash[:12]}…)")
    raise InputError(f"{path}: holds results of another run, so it cannot be resumed: {what}; "
                     "choose another --out for the new run")


def _run_kind(inputs: Mapping[str, Any]) -> str:
    """What wrote a store: a search records its method, a sweep does not."""
    return "search" if "search" in inputs else "sweep"


def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """Dotted paths of the keys whose values differ between two JSON documents."""
    if isinstance(old, dict) and isinstance(new, dict):
        found: list[str] = []
        for key in sorted(set(old) | set(new)):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in old:
                found.append(f"{name} (new)")
            elif key not in new:
                found.append(f"{name} (no longer given)")
            else:
                found.extend(_differences(old[key], new[key], name))
        return found
    return [] if canonical_json(old) == canonical_json(new) else [prefix or "(all inputs)"]


def _bad_value(rows: Sequence[tuple[Any, ...]], names: tuple[str, ...],
               columns: tuple[Column, ...]) -> str:
    """Describe the first value that SQLite refused (called only after a failed write)."""
    accepted: dict[str, tuple[type, ...]] = {"integer": (int,), "real": (int, float),
                                             "text": (str,)}
    kinds = ["key", "key"] + [c.kind for c in columns]
    for i, row in enumerate(rows):
        for name, kind, value in zip(names, kinds, row, strict=True):
            if kind == "key":
                ok = isinstance(value, int) and value >= 0
            else:
                ok = value is None or isinstance(value, accepted[kind])
            if not ok:
                wanted = "an int ≥ 0" if kind == "key" else f"{kind} or None"
                return f"row {i}, column {name!r}: expected {wanted}, got {value!r}"
    return "a row was refused"


@contextmanager
def _transaction(conn: sqlite3.Connection) -> Iterator[None]:
    conn.execute("BEGIN IMMEDIATE")
    committed = False
    try:
        yield
        conn.execute("COMMIT")
        committed = True
    finally:
        if not committed and conn.in_transaction:
            conn.execute("ROLLBACK")


@contextmanager
def _atomic_output(path: Path) -> Iterator[Path]:
    """A temporary path next to ``path``; on success it is fsynced and renamed to ``path``."""
    try:
        fd, tmp = sibling_temp_file(path, ".tmp")
    except OSError as err:
        raise InputError(f"{path}: cannot write here: {err.strerror or err}") from err
    os.close(fd)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as err:
        raise InputError(f"{path}: cannot write: {err.strerror or err}") from err
    finally:
        discard_temporary(tmp)


def _import_pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as err:
        raise MissingDependency("Parquet export needs pyarrow: pip install 'underact[parquet]'"
                                ) from err
    return pyarrow, pyarrow.parquet
