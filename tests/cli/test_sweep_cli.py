"""``underact sweep`` and ``underact search`` end to end: resume after SIGKILL, Dask, bad input.

Rows are compared exactly, every column, read with sqlite3 (read-only) in (design, grasp) order.
Interrupted runs are real subprocesses (``sys.executable -c "...main()"``: ``python -m
underact.cli.main`` has no ``__main__`` guard and would run nothing), each the leader of its own
process group, so a SIGKILL of the group also takes its worker processes. The rest runs in this
process through ``typer.testing.CliRunner``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Sequence
from contextlib import closing
from pathlib import Path
from typing import Any

import pytest
from tests.dask_cluster import dask_cluster
from typer.testing import CliRunner, Result

from underact.cli.main import app
from underact.design.sweep_builtin import sdm_design_space
from underact.model.sdm_hand import FINGER_NAMES, PROXIMAL_ARM, PROXIMAL_STIFFNESS, sdm_hand_xml

SMALL_GRID = "torque_ratio=0.2;0.6,stiffness_ratio=0.3;1.0"
SMALL = ("--approaches", "4", "--objects", "glass,mug", "--grid", SMALL_GRID)
SMALL_TOTAL = 4 * 2 * 4
# Several seconds on one worker: 3 tasks (one per object, each its 6 designs × 8 approaches);
# rows arrive task by task.
BIG = ("--approaches", "8", "--objects", "glass,mug,flask",
       "--grid", "torque_ratio=0.2;0.6,stiffness_ratio=0.3;0.6;1.0")
BIG_TOTAL = 6 * 3 * 8
CLI = (sys.executable, "-c", "from underact.cli.main import main; main()")


def _invoke(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def _ok(result: Result) -> Result:
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    return result


def _connect_read_only(store: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"{store.resolve().as_uri()}?mode=ro", uri=True, timeout=10.0)


def _rows(folder: Path) -> list[tuple[Any, ...]]:
    with closing(_connect_read_only(folder / "results.sqlite")) as conn:
        return conn.execute("SELECT * FROM results ORDER BY design, grasp").fetchall()


def _count(store: Path) -> int:
    with closing(_connect_read_only(store)) as conn:
        return int(conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])


def _summary(folder: Path) -> dict[str, Any]:
    document: dict[str, Any] = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    return document


def _sweep(folder: Path, *args: object) -> Path:
    _ok(_invoke("sweep", "sdm", "--out", folder, *args))
    return folder


@pytest.fixture(scope="module")
def small_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted one-worker run of the SMALL sweep."""
    return _sweep(tmp_path_factory.mktemp("small") / "run", *SMALL, "--workers", "1")


@pytest.fixture(scope="module")
def big_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted one-worker run of the BIG sweep."""
    return _sweep(tmp_path_factory.mktemp("big") / "run", *BIG, "--workers", "1")


# ---------------------------------------------------------------------------- subprocesses
def _start(args: Sequence[object], log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as handle:  # the child keeps its own descriptor
        return subprocess.Popen([*CLI, *(str(a) for a in args)], stdout=handle,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)


def _kill_group(process: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    process.wait(timeout=30)


def _wait_until_group_is_gone(pgid: int, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    pytest.fail(f"processes of group {pgid} still run {timeout:g} s after SIGKILL")


def _wait_for_rows(store: Path, process: subprocess.Popen[bytes], log: Path,
                   timeout: float = 180.0) -> int:
    """Poll the store (read-only) until it holds a row; the count seen."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"the sweep exited ({process.returncode}) before it was killed:\n"
                        f"{log.read_text(errors='replace')[-3000:]}")
        try:
            count = _count(store) if store.exists() else 0
        except sqlite3.Error:  # being created, or the WAL index not there yet
            count = 0
        if count:
            return count
        time.sleep(0.02)
    pytest.fail(f"no row in {store} after {timeout:g} s:\n{log.read_text(errors='replace')}")


def _signalled(args: Sequence[object], store: Path, log: Path,
               signum: signal.Signals) -> subprocess.Popen[bytes]:
    """Run the CLI; once its store holds a row, send ``signum`` to its group; the ended process."""
    process = _start(args, log)
    try:
        _wait_for_rows(store, process, log)
        os.killpg(process.pid, signum)
        process.wait(timeout=60)
    finally:
        _kill_group(process)
    return process


@pytest.mark.parametrize("raised", ["interrupt", "import-error-from-interrupt"])
def test_an_interrupt_however_it_arrives_is_reported_as_one(
        tmp_path: Path, raised: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A Ctrl-C during a C extension's import (matplotlib's contourpy, while fig3 is drawn)
    reaches Python as an ImportError caused by the KeyboardInterrupt."""
    import typer

    from underact.cli.sweep_run import EXIT_INTERRUPTED, _note_on_interrupt

    def interrupted() -> None:
        if raised == "interrupt":
            raise KeyboardInterrupt
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as interrupt:
            raise ImportError("initialization failed") from interrupt

    with pytest.raises(typer.Exit) as info:
        with _note_on_interrupt(tmp_path / "results.sqlite"):
            interrupted()
    assert info.value.exit_code == EXIT_INTERRUPTED
    assert "interrupted: nothing is stored" in capsys.readouterr().err
    with pytest.raises(ImportError):  # an ImportError of its own is not an interrupt
        with _note_on_interrupt(tmp_path / "results.sqlite"):
            raise ImportError("no module")


# ---------------------------------------------------------------------------- help
def test_sweep_help_explains_resume_scheduler_and_the_grid() -> None:
    text = _ok(_invoke("sweep", "--help")).stdout
    for word in ("--resume", "--scheduler", "NAME=START:STOP:STEP", "(inclusive)",
                 "NAME=V1;V2", "--workers"):
        assert word in text, word


# ---------------------------------------------------------------------------- kill and resume
@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkill_then_resume_gives_the_rows_of_an_uninterrupted_run(
        tmp_path: Path, big_reference: Path, workers: int) -> None:
    out, log = tmp_path / "killed", tmp_path / "killed.log"
    store = out / "results.sqlite"
    process = _signalled(["sweep", "sdm", "--out", out, *BIG, "--workers", workers], store, log,
                         signal.SIGKILL)  # the driver and its worker processes
    assert process.returncode == -signal.SIGKILL
    _wait_until_group_is_gone(process.pid)
    at_kill = _count(store)
    assert 0 < at_kill < BIG_TOTAL, at_kill
    assert not (out / "summary.json").exists()

    _ok(_invoke("sweep", "sdm", "--out", out, *BIG, "--workers", workers, "--resume"))
    assert _rows(out) == _rows(big_reference)
    assert len(_rows(out)) == BIG_TOTAL
    assert (out / "results.csv").read_bytes() == (big_reference / "results.csv").read_bytes()
    run, reference = _summary(out), _summary(big_reference)
    assert run["run"]["evaluations"] == run["run"]["rows"] == BIG_TOTAL
    assert run["run"]["computed_now"] == BIG_TOTAL - at_kill
    assert run["scores"] == reference["scores"] and run["inputs"] == reference["inputs"]


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:  # gone meanwhile
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_workers_of_a_killed_driver_exit_and_resume_is_not_locked_out(
        tmp_path: Path, big_reference: Path) -> None:
    """SIGKILL to the driver alone (``kill -9 PID``, the OOM killer): nobody stops its workers,
    which used to run on forever holding the store's lock, so that --resume was refused."""
    out, log = tmp_path / "orphaned", tmp_path / "orphaned.log"
    store = out / "results.sqlite"
    process = _start(["sweep", "sdm", "--out", out, *BIG, "--workers", 2], log)
    try:
        _wait_for_rows(store, process, log)
        workers = _children(process.pid)
        assert len(workers) == 2, workers
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
        _wait_until_group_is_gone(process.pid, timeout=15.0)  # the workers poll every second
    finally:
        _kill_group(process)
    _ok(_invoke("sweep", "sdm", "--out", out, *BIG, "--workers", 2, "--resume"))
    assert _rows(out) == _rows(big_reference)


@pytest.mark.slow
@pytest.mark.parametrize("executor", [("--workers", 2), ("--local-cluster", "--workers", 2)],
                         ids=["process-pool", "dask-local-cluster"])
def test_ctrl_c_says_what_is_stored_and_resume_finishes_it(
        tmp_path: Path, big_reference: Path, executor: tuple[object, ...]) -> None:
    """SIGINT to the process group, as a terminal's Ctrl-C sends it to the driver and workers:
    one line, no worker's traceback or cancelled-task warning."""
    if "--local-cluster" in executor:
        pytest.importorskip("distributed")
    out, log = tmp_path / "interrupted", tmp_path / "interrupted.log"
    store = out / "results.sqlite"
    process = _signalled(["sweep", "sdm", "--out", out, *BIG, *executor], store, log,
                         signal.SIGINT)
    _wait_until_group_is_gone(process.pid)
    stored = _count(store)
    text = log.read_text(errors="replace")
    assert process.returncode == 130, text
    assert (f"interrupted: {stored} evaluations are stored in {store}; the same command with "
            "--resume continues from there") in " ".join(text.split())
    assert "Traceback" not in text and "CancelledError" not in text, text
    assert 0 < stored < BIG_TOTAL
    _ok(_invoke("sweep", "sdm", "--out", out, *BIG, *executor, "--resume"))
    assert _rows(out) == _rows(big_reference)


def test_resume_of_a_finished_sweep_computes_nothing(tmp_path: Path,
                                                     small_reference: Path) -> None:
    out = tmp_path / "run"
    shutil.copytree(small_reference, out)
    _ok(_invoke("sweep", "sdm", "--out", out, *SMALL, "--resume"))
    assert _summary(out)["run"]["computed_now"] == 0
    assert _rows(out) == _rows(small_reference)


# ---------------------------------------------------------------------------- Dask
def test_dask_scheduler_gives_the_rows_of_one_local_worker(tmp_path: Path,
                                                          small_reference: Path) -> None:
    out = tmp_path / "dask"
    with dask_cluster(n_workers=2) as cluster:
        _sweep(out, *SMALL, "--scheduler", cluster.address)
    assert _rows(out) == _rows(small_reference)
    assert len(_rows(out)) == SMALL_TOTAL
    run = _summary(out)["run"]
    assert run["executor"] == f"dask {cluster.address} (2 workers)"
    assert run["computed_now"] == SMALL_TOTAL


@pytest.mark.slow
def test_killing_one_dask_worker_mid_run_still_gives_every_row(tmp_path: Path,
                                                              big_reference: Path) -> None:
    out, log = tmp_path / "dask", tmp_path / "dask.log"
    store = out / "results.sqlite"
    with dask_cluster(n_workers=2) as cluster:
        process = _start(["sweep", "sdm", "--out", out, *BIG, "--scheduler", cluster.address],
                         log)
        try:
            _wait_for_rows(store, process, log)
            cluster.kill_worker(0)
            left = BIG_TOTAL - _count(store)
            process.wait(timeout=300)
        finally:
            _kill_group(process)
    assert left > 0, "the sweep finished before the worker was killed"
    assert process.returncode == 0, log.read_text(errors="replace")
    assert _rows(out) == _rows(big_reference)
    run = _summary(out)["run"]
    assert run["computed_now"] == run["rows"] == BIG_TOTAL


# ---------------------------------------------------------------------------- HAND.xml
@pytest.fixture(scope="module")
def hand_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The SDM hand's MJCF and a DESIGN.toml equal to the built-in sdm design space."""
    folder = tmp_path_factory.mktemp("hand files")
    hand, design = folder / "hand.xml", folder / "design.toml"
    hand.write_text(sdm_hand_xml(), encoding="utf-8")
    arms = ", ".join(f'["{f}_flexor", "{f}_j2"]' for f in FINGER_NAMES)
    joints = ", ".join(f'"{f}_j2"' for f in FINGER_NAMES)
    space = {p.name: p for p in sdm_design_space().parameters}
    torque, stiffness = space["torque_ratio"], space["stiffness_ratio"]
    design.write_text(
        f'[[parameter]]\nname = "torque_ratio"\nkind = "moment_arm"\nentries = [{arms}]\n'
        f"min = {torque.low!r}\nmax = {torque.high!r}\nscale = {PROXIMAL_ARM!r}\n\n"
        f'[[parameter]]\nname = "stiffness_ratio"\nkind = "stiffness"\njoints = [{joints}]\n'
        f"min = {stiffness.low!r}\nmax = {stiffness.high!r}\n"
        f"scale = {PROXIMAL_STIFFNESS!r}\n", encoding="utf-8")
    text = design.read_text(encoding="utf-8")
    design.with_name("design-equality.toml").write_text(
        text + "\n[[equality]]\nterms = { torque_ratio = 1.0, stiffness_ratio = -1.0 }\n"
        "rhs = 0.0\n", encoding="utf-8")
    design.with_name("design-typo.toml").write_text(
        text.replace('"f1_flexor"', '"f1_flexr"', 1), encoding="utf-8")
    return hand, design


def test_a_hand_file_with_the_builtin_design_gives_the_builtin_rows(
        tmp_path: Path, small_reference: Path, hand_files: tuple[Path, Path]) -> None:
    hand, design = hand_files
    out = tmp_path / "hand"
    _ok(_invoke("sweep", hand, "--design", design, "--out", out, *SMALL))
    assert _rows(out) == _rows(small_reference)


def test_a_built_in_hand_by_name_sweeps_as_its_file(tmp_path: Path) -> None:
    """HAND may name a built-in hand (not 'sdm': that is the paper's study); the rows are those
    of its MJCF text written to a file, and the run replays from the recorded name."""
    from underact.design.sweep_replay import spec_from_run
    from underact.model.builtin_hands import builtin_hand_xml, load_hand

    hand = tmp_path / "two_finger.xml"
    hand.write_text(builtin_hand_xml("two-finger"), encoding="utf-8")
    design = tmp_path / "design.toml"
    design.write_text('[[parameter]]\nname = "distal_arm"\nkind = "moment_arm"\n'
                      'entries = [["left_flexor", "left_j2"], ["right_flexor", "right_j2"]]\n'
                      "min = 0.002\nmax = 0.012\n", encoding="utf-8")
    args = ("--design", design, "--objects", "can", "--approaches", "3",
            "--grid", "distal_arm=0.004;0.008")
    by_name, by_file = tmp_path / "by-name", tmp_path / "by-file"
    _sweep_target("two-finger", by_name, *args)
    _sweep_target(hand, by_file, *args)
    assert _rows(by_name) == _rows(by_file) and len(_rows(by_name)) > 0
    assert spec_from_run(by_name).hand.fingerprint == load_hand("two-finger").fingerprint


def _sweep_target(target: object, out: Path, *args: object) -> None:
    _ok(_invoke("sweep", target, "--out", out, *args))


def test_sweep_spec_builds_from_python_what_the_command_line_builds(
        hand_files: tuple[Path, Path]) -> None:
    """Files, or the same things loaded: the inputs the store hashes are the CLI's."""
    from underact.cli.sweep_run import build_spec
    from underact.design.design_file import load_design
    from underact.design.sweep_run import sweep_spec
    from underact.model.hand import Hand
    from underact.model.objects import get_object

    hand, design = hand_files
    cli = build_spec(str(hand), design=design, grid=SMALL_GRID, objects="glass,mug",
                     approaches="4", force=None)
    from_files = sweep_spec(hand, design, SMALL_GRID, ["glass", "mug"], approaches_per_object=4)
    space = load_design(design)
    loaded = sweep_spec(Hand.from_file(hand), space, from_files.grid,
                        [get_object("glass"), get_object("mug")], approaches_per_object=4)
    assert from_files.inputs() == cli.inputs()
    assert loaded.inputs() == cli.inputs()


@pytest.mark.parametrize(("objects", "options", "message"), [
    ("glass", {}, "must be a list"),
    ([3], {}, "got int"),
    (["no-such-object"], {}, "no-such-object"),
    (["glass"], {"approaches": 4}, "unknown option"),
], ids=["one-string", "not-an-object", "unknown-object", "unknown-option"])
def test_sweep_spec_names_what_is_wrong(hand_files: tuple[Path, Path], objects: Any,
                                        options: dict[str, Any], message: str) -> None:
    from underact.design.sweep_run import sweep_spec
    from underact.exceptions import InputError

    hand, design = hand_files
    with pytest.raises(InputError, match=message):
        sweep_spec(hand, design, SMALL_GRID, objects, **options)


# ---------------------------------------------------------------------------- bad input
BAD_INPUT: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "resume-other-approaches": (
        ("sdm", "--resume", "--approaches", "3", "--objects", "glass,mug", "--grid", SMALL_GRID),
        ("cannot be resumed", "approaches_per_object")),
    "resume-other-grid": (
        ("sdm", "--resume", "--approaches", "4", "--objects", "glass,mug",
         "--grid", "torque_ratio=0.2;0.8,stiffness_ratio=0.3;1.0"),
        ("cannot be resumed", "grid.torque_ratio")),
    "resume-other-objects": (
        ("sdm", "--resume", "--approaches", "4", "--objects", "glass,flask", "--grid", SMALL_GRID),
        ("cannot be resumed", "objects")),
    "existing-store-without-resume": (("sdm", *SMALL), ("already exists", "--resume")),
    "hand-without-design": (
        ("HAND", "--objects", "glass", "--grid", "torque_ratio=0.2"), ("--design",)),
    "hand-without-objects": (
        ("HAND", "--design", "DESIGN", "--grid", "torque_ratio=0.2"), ("--objects",)),
    "unknown-object": (
        ("sdm", "--approaches", "4", "--objects", "glass,teapot", "--grid", SMALL_GRID),
        ("'teapot'", "'glass'", "'mug'")),
    "malformed-grid": (
        ("sdm", "--approaches", "4", "--objects", "glass,mug", "--grid", "torque_ratio=0.2:1.0"),
        ("--grid", "START:STOP:STEP")),
    "unknown-grid-parameter": (
        ("sdm", "--approaches", "4", "--objects", "glass,mug", "--grid", "finger_length=0.1"),
        ("'finger_length'", "stiffness_ratio", "torque_ratio")),
    "resume-grid-in-another-order": (
        ("sdm", "--resume", "--approaches", "4", "--objects", "glass,mug",
         "--grid", "stiffness_ratio=0.3;1.0,torque_ratio=0.2;0.6"),
        ("another order", "torque_ratio, stiffness_ratio")),
    "negative-force": (("sdm", *SMALL, "--force", "-1"), ("force", "> 0 N", "-1.0")),
    "nan-force": (("sdm", *SMALL, "--force", "nan"), ("force", "finite", "nan")),
    "negative-approaches": (
        ("sdm", "--approaches", "-3", "--objects", "glass", "--grid", SMALL_GRID),
        ("--approaches", "whole number", "'-3'")),
    "fractional-approaches": (
        ("sdm", "--approaches", "1.5", "--objects", "glass", "--grid", SMALL_GRID),
        ("--approaches", "whole number", "'1.5'")),
    "equality-in-the-design-file": (
        ("HAND", "--design", "DESIGN_EQUALITY", "--objects", "glass", "--grid",
         "torque_ratio=0.2"), ("[[equality]]", "not supported", "design-equality.toml")),
    "design-file-names-a-missing-tendon": (
        ("HAND", "--design", "DESIGN_TYPO", "--objects", "glass", "--grid", "torque_ratio=0.2"),
        ("design-typo.toml", "'torque_ratio'", "f1_flexr")),
    "unit-with-an-approaches-file": (
        ("sdm", "--approaches", "APPROACHES", "--unit", "mm"), ("--unit", "approaches file")),
    "empty-objects": (("sdm", "--approaches", "4", "--objects", "", "--grid", SMALL_GRID),
                      ("--objects is empty",)),
    "empty-object-name": (("sdm", "--approaches", "4", "--objects", "glass,,mug",
                           "--grid", SMALL_GRID), ("empty name",)),
    "empty-grid": (("sdm", "--approaches", "4", "--objects", "glass,mug", "--grid", ""),
                   ("grid (--grid)",)),
    "workers-with-a-scheduler": (("sdm", "--approaches", "4", "--objects", "glass,mug",
                                  "--grid", SMALL_GRID, "--workers", "2", "--scheduler",
                                  "tcp://127.0.0.1:1"), ("--workers", "--scheduler")),
    "unit-on-built-ins": (("sdm", "--approaches", "4", "--objects", "glass,mug", "--unit", "mm",
                           "--grid", SMALL_GRID), ("--unit mm applies to mesh files",)),
}


def _snapshot(folder: Path) -> dict[str, str]:
    """sha256 of every file but the store (its rows are compared; -wal/-shm come and go)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.iterdir()) if not p.name.startswith("results.sqlite")}


@pytest.mark.parametrize("case", list(BAD_INPUT), ids=list(BAD_INPUT))
def test_bad_input_is_one_error_line_and_loses_nothing_in_out(
        tmp_path: Path, small_reference: Path, hand_files: tuple[Path, Path],
        case: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(small_reference, out)
    before = _snapshot(out)
    args, words = BAD_INPUT[case]
    hand, design = hand_files
    files = {"HAND": hand, "DESIGN": design, "DESIGN_EQUALITY": design.with_name(
        "design-equality.toml"), "DESIGN_TYPO": design.with_name("design-typo.toml"),
        "APPROACHES": small_reference / "approaches.json"}
    argv = [str(files[a]) if a in files else a for a in args]
    result = _invoke("sweep", *argv, "--out", out)
    assert result.exit_code == 1, (result.stdout, result.stderr, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1, result.stderr
    for word in words:
        assert word in result.stderr, f"{word!r} not in {result.stderr!r}"
    assert _snapshot(out) == before
    assert _rows(out) == _rows(small_reference)


# ---------------------------------------------------------------------------- search
def test_search_writes_a_history_within_budget_and_a_best_design_in_bounds(
        tmp_path: Path) -> None:
    _ok(_invoke("search", "sdm", "--method", "nelder-mead", "--evaluations", "6",
                "--approaches", "4", "--objects", "glass", "--out", tmp_path))
    result = json.loads((tmp_path / "search.json").read_text(encoding="utf-8"))["result"]
    bounds = {p.name: (p.low, p.high) for p in sdm_design_space().parameters}
    assert result["method"] == "nelder-mead"
    assert result["space"] == {"names": list(bounds), "lower": [b[0] for b in bounds.values()],
                               "upper": [b[1] for b in bounds.values()]}
    designs, values = result["history_designs"], result["history_values"]
    assert 1 <= len(designs) == len(values) == result["evaluations"] <= 6
    for design in [*designs, result["best_design"]]:
        assert all(low <= v <= high for v, (low, high) in zip(design, bounds.values(),
                                                                strict=True)), design
    assert result["best_design"] in designs
    assert result["best_value"] == max(values)
    for value in values:  # the stable fraction of 4 approaches on one object
        assert 0 <= value <= 1 and (4 * value) == round(4 * value)


SEARCH = ("--method", "anneal", "--evaluations", "6", "--approaches", "8",
          "--objects", "glass,mug")
SEARCH_TOTAL = 6 * 2 * 8


@pytest.fixture(scope="module")
def search_reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Result]:
    """An uninterrupted one-worker search, and what it printed."""
    out = tmp_path_factory.mktemp("search") / "run"
    return out, _ok(_invoke("search", "sdm", "--out", out, *SEARCH))


def _search_json(folder: Path) -> dict[str, Any]:
    document: dict[str, Any] = json.loads((folder / "search.json").read_text(encoding="utf-8"))
    return document


def test_search_reports_the_running_best_and_stores_every_evaluation(
        search_reference: tuple[Path, Result]) -> None:
    out, result = search_reference
    document = _search_json(out)
    values = document["result"]["history_values"]
    assert len(values) == 6 and len(_rows(out)) == SEARCH_TOTAL == document["rows"]
    running = [max(values[:i + 1]) for i in range(len(values))]
    printed = [line.split() for line in result.stderr.splitlines()
               if "designs evaluated, best so far" in line]
    assert [(int(w[0]), float(w[-1])) for w in printed] == [
        (i + 1, round(best, 3)) for i, best in enumerate(running)]
    with (out / "history.csv").open(encoding="utf-8") as handle:
        best_column = [float(r["best_so_far"]) for r in csv.DictReader(handle)]
    assert best_column == running
    for k, design in enumerate(document["designs"]):  # counts, from the stored rows
        rows = [r for r in _rows(out) if r[0] == k]
        assert [r[2:4] for r in rows] == [tuple(design["values"])] * 16
        assert design["stable"] == [sum(r[7] for r in rows if r[4] == o)
                                    for o in ("glass", "mug")]
        assert design["score"] == values[k] == sum(design["stable"]) / 16
    assert document["computed_now"] == SEARCH_TOTAL and document["errors"] == 0
    table = result.stdout.split("Best evaluated designs")[1].splitlines()
    best = max(range(len(values)), key=lambda k: (values[k], -k))
    first_row = [cell.strip() for cell in table[4].strip("│ ").split("│")]
    assert first_row == [str(best), *(f"{v:.4g}" for v in document["designs"][best]["values"]),
                         *map(str, document["designs"][best]["stable"]), f"{values[best]:.3f}"]


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_search_of_an_uninterrupted_run(
        tmp_path: Path, search_reference: tuple[Path, Result]) -> None:
    reference, _ = search_reference
    out, log = tmp_path / "killed", tmp_path / "killed.log"
    store = out / "results.sqlite"
    _signalled(["search", "sdm", "--out", out, *SEARCH], store, log, signal.SIGKILL)
    at_kill = _count(store)
    assert 0 < at_kill < SEARCH_TOTAL, at_kill
    assert not (out / "search.json").exists()
    result = _invoke("search", "sdm", "--out", out, *SEARCH)  # without --resume: refused
    assert result.exit_code == 1 and "--resume" in result.stderr
    _ok(_invoke("search", "sdm", "--out", out, *SEARCH, "--resume"))
    assert _rows(out) == _rows(reference)
    run, uninterrupted = _search_json(out), _search_json(reference)
    assert run["result"] == uninterrupted["result"] and run["designs"] == uninterrupted["designs"]
    assert run["computed_now"] == SEARCH_TOTAL - at_kill


def test_designs_per_task_changes_the_tasks_not_the_rows(tmp_path: Path,
                                                         small_reference: Path) -> None:
    import inspect

    from underact.cli.sweep_cmd import sweep
    from underact.design.sweep import DESIGNS_PER_TASK

    out = _sweep(tmp_path / "one", *SMALL, "--designs-per-task", "1")
    assert _rows(out) == _rows(small_reference)
    assert inspect.signature(sweep).parameters["designs_per_task"].default == DESIGNS_PER_TASK
    result = _invoke("sweep", "sdm", "--out", tmp_path / "bad", *SMALL, "--designs-per-task", "0")
    assert result.exit_code != 0 and "designs-per-task" in result.output


# ---------------------------------------------------------------------------- underact closing
def _stored(folder: Path, design: int, grasp: int) -> dict[str, Any]:
    with closing(_connect_read_only(folder / "results.sqlite")) as conn:
        cursor = conn.execute("SELECT * FROM results WHERE design = ? AND grasp = ?",
                              (design, grasp))
        names = [c[0] for c in cursor.description]
        return dict(zip(names, cursor.fetchone(), strict=True))


def test_closing_reruns_a_row_and_writes_its_trajectory(tmp_path: Path,
                                                         small_reference: Path) -> None:
    import numpy as np
    from PIL import Image

    with closing(_connect_read_only(small_reference / "results.sqlite")) as conn:
        design, grasp = conn.execute("SELECT design, grasp FROM results WHERE events > 0 "
                                     "ORDER BY events DESC, design, grasp").fetchone()
    row = _stored(small_reference, design, grasp)
    out, png = tmp_path / "closing.json", tmp_path / "closing.png"
    result = _ok(_invoke("closing", small_reference, "--design", design, "--grasp", grasp,
                         "--out", out, "--png", png))
    assert "reproduces the stored row" in result.stdout
    document = json.loads(out.read_text(encoding="utf-8"))
    assert document["stored_row"] == row and document["verdict"] == row["verdict"]
    assert (document["object"], document["approach"]) == (row["object"], row["approach"])
    assert sum(1 for e in document["events"] if e["contacts"]) == row["events"]
    s = np.array(document["trajectory"]["s"])
    postures = np.array(document["trajectory"]["joint_values"])
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0)
    assert postures.shape == (len(s), len(document["joint_names"]))
    steps = np.diff(postures, axis=0)  # touching links stop, free ones keep closing: monotone
    assert np.all((steps >= -1e-12).all(axis=0) | (steps <= 1e-12).all(axis=0))
    np.testing.assert_array_equal(postures[-1], document["final"]["joint_values"])
    for event in document["events"]:  # every event is a step of the trajectory
        assert np.any(np.all(postures == np.array(event["joint_values"]), axis=1))
    panels = len(document["events"]) + 1
    with Image.open(png) as image:
        assert image.size == (320 * min(panels, 5), 320 * -(-panels // 5))
    with closing(_connect_read_only(small_reference / "results.sqlite")) as conn:
        slip = conn.execute("SELECT design, grasp FROM results WHERE verdict = 'slip' AND "
                            "final_residual IS NULL").fetchone()
    assert slip is not None  # a slip has no residual: NaN, stored as NULL, must still match
    result = _ok(_invoke("closing", small_reference, "--design", slip[0], "--grasp", slip[1],
                         "--out", tmp_path / "slip.json"))
    assert "slip (reproduces the stored row)" in result.stdout
    assert json.loads((tmp_path / "slip.json").read_text())["final"]["residual_norm"] is None


def test_annealing_batches_are_the_batch_size_and_part_of_the_run(tmp_path: Path) -> None:
    small = ("--evaluations", "6", "--approaches", "4", "--objects", "glass", "--out", tmp_path)
    _ok(_invoke("search", "sdm", "--method", "anneal", "--batch-size", "3", *small))
    result = _search_json(tmp_path)["result"]
    assert result["settings"]["batch_size"] == 3
    assert result["evaluations"] == 6
    assert result["batches"] == 1 + math.ceil((6 - 1) / 3)  # the start alone, then rounds of 3
    refused = _invoke("search", "sdm", "--method", "anneal", "--batch-size", "2", *small,
                      "--resume")
    assert refused.exit_code == 1 and "search.options" in refused.stderr
    wrong = _invoke("search", "sdm", "--method", "gradient", "--batch-size", "2", *small)
    assert wrong.exit_code == 1 and "--batch-size is an option of --method anneal" in wrong.stderr


def test_a_search_of_a_hand_file_with_the_builtin_design_is_the_builtin_search(
        tmp_path: Path, search_reference: tuple[Path, Result],
        hand_files: tuple[Path, Path]) -> None:
    reference, _ = search_reference
    hand, design = hand_files
    _ok(_invoke("search", hand, "--design", design, "--out", tmp_path, *SEARCH))
    assert _rows(tmp_path) == _rows(reference)
    assert _search_json(tmp_path)["result"] == _search_json(reference)["result"]


def test_a_search_on_a_dask_cluster_is_the_local_search(
        tmp_path: Path, search_reference: tuple[Path, Result]) -> None:
    reference, _ = search_reference
    out = tmp_path / "dask"
    with dask_cluster(n_workers=2) as cluster:
        _ok(_invoke("search", "sdm", "--out", out, *SEARCH, "--scheduler", cluster.address))
    assert _rows(out) == _rows(reference)
    run, local = _search_json(out), _search_json(reference)
    assert run["result"] == local["result"] and run["designs"] == local["designs"]


def test_closing_reruns_a_row_of_a_search_at_its_evaluated_design(
        tmp_path: Path, search_reference: tuple[Path, Result]) -> None:
    run, _ = search_reference
    designs = _search_json(run)["designs"]
    best = max(range(len(designs)), key=lambda k: (designs[k]["score"], -k))
    corners = [[t, k] for t in (0.2, 1.0) for k in (0.1, 1.0)]  # the spec's grid: the box's
    assert designs[best]["values"] not in corners
    with closing(_connect_read_only(run / "results.sqlite")) as conn:
        grasp, = conn.execute("SELECT grasp FROM results WHERE design = ? AND events > 0 "
                              "ORDER BY events DESC, grasp", (best,)).fetchone()
    out = tmp_path / "closing.json"
    result = _ok(_invoke("closing", run, "--design", best, "--grasp", grasp, "--out", out))
    assert "reproduces the stored row" in result.stdout
    document = json.loads(out.read_text(encoding="utf-8"))
    row = _stored(run, best, grasp)
    assert document["stored_row"] == row and document["verdict"] == row["verdict"]
    assert list(document["design_values"].values()) == designs[best]["values"]
    assert sum(1 for e in document["events"] if e["contacts"]) == row["events"]
    result = _invoke("closing", run, "--design", len(designs), "--grasp", 0)
    assert result.exit_code == 1 and "no row for design" in result.stderr


def test_closing_refuses_a_row_it_does_not_reproduce(tmp_path: Path,
                                                     small_reference: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(small_reference, run)
    with closing(sqlite3.connect(run / "results.sqlite")) as conn, conn:
        conn.execute("UPDATE results SET max_unbalanced = max_unbalanced + 1 "
                     "WHERE design = 0 AND grasp = 0")
    result = _invoke("closing", run, "--design", 0, "--grasp", 0, "--out", tmp_path / "c.json")
    assert result.exit_code == 1
    assert "does not reproduce the stored row" in result.stderr
    assert "max_unbalanced" in result.stderr and not (tmp_path / "c.json").exists()
    result = _invoke("closing", run, "--design", 99, "--grasp", 0)
    assert result.exit_code == 1 and "not in this sweep" in result.stderr
    (run / "summary.json").unlink()  # as an interrupted run leaves it
    result = _invoke("closing", run, "--design", 0, "--grasp", 0)
    assert result.exit_code == 1 and "has not finished" in result.stderr
    assert "--resume" in result.stderr


def test_view_of_a_sweep_run_shows_one_designs_rows_as_they_were_computed(
        small_reference: Path) -> None:
    pytest.importorskip("viser")
    import numpy as np

    from underact.cli.view_cmd import _ShownDesign, _sweep_viewer, _switch_object
    from underact.design.sweep_replay import replay, spec_from_run

    optimum = _summary(small_reference)["scores"]["optimum"]

    def stored(obj: str) -> list[tuple[int, str]]:
        with closing(_connect_read_only(small_reference / "results.sqlite")) as conn:
            rows = conn.execute("SELECT grasp, verdict FROM results WHERE design = ? AND "
                                "object = ? ORDER BY grasp", (optimum["index"], obj)).fetchall()
        return [(g, v) for g, v in rows if v not in ("missed", "open")]

    touching = stored("mug")
    viewer = _sweep_viewer(small_reference, None, "mug", host="127.0.0.1", port=_free_port())
    try:
        assert [r.verdict.value for r in viewer.results if r is not None] == [
            v for _, v in touching]
        names = [a for a in optimum if a not in ("index", "average")]
        assert viewer.design_values == tuple(optimum[n] for n in names)
        trace = viewer.trace_closing()  # from the first shown row's touch, with its design
        again = replay(spec_from_run(small_reference), optimum["index"], touching[0][0])
        assert again.closing is not None
        np.testing.assert_array_equal(trace.final.joint_values,
                                      again.closing.trace.final.joint_values)

        class Status:
            content = ""

        status = Status()
        spec = spec_from_run(small_reference)
        shown = _ShownDesign(spec, optimum["index"], tuple(spec.designs[optimum["index"]]))
        _switch_object(viewer, shown, "glass", status)
        assert [r.verdict.value for r in viewer.results if r is not None] == [
            v for _, v in stored("glass")]
        assert viewer.trace is None and viewer.shown == tuple(range(len(viewer.grasps)))
        assert status.content.startswith("glass: ")
        _switch_object(viewer, shown, "teapot", status)
        assert "'teapot' is not in this sweep" in status.content  # and the glass stays
        assert len(viewer.grasps) == len(stored("glass"))
        glass = viewer.grasps
        _switch_object(viewer, shown, "mug", status)
        _switch_object(viewer, shown, "glass", status)  # shown again, not re-run
        assert viewer.grasps == glass and list(shown.cache) == ["glass", "mug"]
        assert all(a is b for a, b in zip(viewer.grasps, glass, strict=True))
    finally:
        viewer.close()
    result = _invoke("view", small_reference, "--tendon-force", "hand=1")
    assert result.exit_code == 1 and "leave out --tendon-force" in result.stderr
    result = _invoke("view", small_reference, "--object", "teapot", "--serve-seconds", "0")
    assert result.exit_code == 1 and "'teapot' is not in this sweep" in result.stderr


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_view_of_a_search_run_shows_its_best_design_as_evaluated(
        search_reference: tuple[Path, Result]) -> None:
    pytest.importorskip("viser")
    from underact.cli.view_cmd import _sweep_viewer

    run, _ = search_reference
    designs = _search_json(run)["designs"]
    best = max(range(len(designs)), key=lambda k: (designs[k]["score"], -k))
    with closing(_connect_read_only(run / "results.sqlite")) as conn:
        stored = [v for v, in conn.execute(
            "SELECT verdict FROM results WHERE design = ? AND object = 'mug' ORDER BY grasp",
            (best,)) if v not in ("missed", "open")]
    viewer = _sweep_viewer(run, None, "mug", host="127.0.0.1", port=_free_port())
    try:
        assert [r.verdict.value for r in viewer.results if r is not None] == stored
        assert list(viewer.design_values) == designs[best]["values"]
    finally:
        viewer.close()
    result = _invoke("view", run, "--sweep-design", len(designs), "--serve-seconds", "0")
    assert result.exit_code == 1
    assert f"design {len(designs)} is not in this run ({len(designs)} designs)" in result.stderr
