"""What ``underact sweep`` and ``underact search`` write, where, and what they refuse up front.

A refused input creates no store (the corrected command then runs without --resume); a folder of
other files is never written into; mesh paths are recorded absolute, so a run resumes and
replays from any folder, and ``OUT/approaches.json`` holds them relative to itself (as the
format reads them); outputs get the mode the umask gives a new file; the closing line lists the
files that are on disk; a search numbers its evaluations alike in every output.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sqlite3
import stat
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner, Result

from underact.cli.main import app
from underact.cli.sweep_run import build_spec

GRID = "torque_ratio=0.2;0.6,stiffness_ratio=0.3"
ONE_DESIGN = "torque_ratio=0.6,stiffness_ratio=0.3"


def _invoke(*args: object) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def _ok(result: Result) -> Result:
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    return result


def _refused(result: Result, *words: str) -> None:
    assert result.exit_code != 0, (result.stdout, result.stderr)
    assert "Traceback" not in result.output
    for word in words:
        assert word in result.stderr, f"{word!r} not in {result.stderr!r}"


def _rows(folder: Path) -> list[tuple[Any, ...]]:
    with closing(sqlite3.connect(f"{(folder / 'results.sqlite').as_uri()}?mode=ro",
                                 uri=True)) as conn:
        return conn.execute("SELECT * FROM results ORDER BY design, grasp").fetchall()


@pytest.fixture(scope="module")
def capsule(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A capsule mesh in metres (40 mm long, 15 mm radius) in a folder of its own."""
    path = tmp_path_factory.mktemp("meshes") / "capsule.stl"
    trimesh.creation.capsule(height=0.04, radius=0.015).export(path)
    return path


def test_a_refused_design_creates_no_store(tmp_path: Path) -> None:
    design = tmp_path / "design.toml"
    design.write_text('[[parameter]]\nname = "arm"\nkind = "moment_arm"\n'
                      'entries = [["f1_flexr", "f1_j2"]]\nmin = 0.002\nmax = 0.01\n',
                      encoding="utf-8")
    hand = tmp_path / "hand.xml"
    from underact.model.sdm_hand import sdm_hand_xml

    hand.write_text(sdm_hand_xml(), encoding="utf-8")
    out = tmp_path / "run"
    args = ("sweep", hand, "--design", design, "--objects", "glass", "--approaches", "2",
            "--grid", "arm=0.004", "--out", out)
    _refused(_invoke(*args), "design.toml", "'arm'", "f1_flexr")
    assert not (out / "results.sqlite").exists()
    design.write_text(design.read_text(encoding="utf-8").replace("f1_flexr", "f1_flexor"),
                      encoding="utf-8")
    _ok(_invoke(*args))  # the corrected command, without --resume
    assert len(_rows(out)) == 2


@pytest.mark.parametrize(("args", "words"), [
    (("--method", "simplex"), ("method", "'simplex'", "nelder-mead")),
    (("--method", "gradient", "--evaluations", "3"), ("--evaluations", "≥ 5", "gradient")),
    (("--method", "nelder-mead", "--batch-size", "2"), ("--batch-size", "anneal")),
    (("--seed", "-1"), ("--seed",)),
], ids=["unknown-method", "budget-below-a-stencil", "batch-size-not-anneal", "negative-seed"])
def test_a_refused_search_creates_nothing(tmp_path: Path, args: tuple[str, ...],
                                          words: tuple[str, ...]) -> None:
    out = tmp_path / "run"
    _refused(_invoke("search", "sdm", "--objects", "glass", "--approaches", "2", "--out", out,
                     *args), *words)
    assert not (out / "results.sqlite").exists()


def test_a_folder_of_other_files_or_a_file_is_never_written_into(tmp_path: Path) -> None:
    folder = tmp_path / "mydata"
    folder.mkdir()
    (folder / "results.csv").write_text("my,precious,data\n", encoding="utf-8")
    for command in ("sweep", "search"):
        _refused(_invoke(command, "sdm", "--objects", "glass", "--approaches", "2",
                         "--out", folder, *(("--grid", ONE_DESIGN) if command == "sweep"
                                            else ())),
                 str(folder), "no results.sqlite", "new or empty --out")
    assert sorted(p.name for p in folder.iterdir()) == ["results.csv"]
    assert (folder / "results.csv").read_text(encoding="utf-8") == "my,precious,data\n"
    _refused(_invoke("sweep", "sdm", "--objects", "glass", "--approaches", "2",
                     "--grid", ONE_DESIGN, "--out", folder / "results.csv"),
             "must be a folder")


def test_two_objects_of_one_name_are_refused(tmp_path: Path, capsule: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    shutil.copyfile(capsule, other / capsule.name)
    _refused(_invoke("sweep", "sdm", "--objects", f"{capsule},{other / capsule.name}",
                     "--approaches", "2", "--grid", ONE_DESIGN, "--out", tmp_path / "run"),
             "'capsule'", "rename one")
    assert not (tmp_path / "run").exists()


def test_paths_are_absolute_so_a_run_resumes_and_replays_from_another_folder(
        tmp_path: Path, capsule: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    shutil.copyfile(capsule, work / "part.stl")
    monkeypatch.chdir(work)
    _ok(_invoke("sweep", "sdm", "--objects", "part.stl,glass", "--approaches", "3",
                "--grid", GRID, "--out", "runs/x"))
    out = work / "runs" / "x"
    recorded = json.loads((out / "summary.json").read_text(encoding="utf-8"))["inputs"]
    assert recorded["objects"][0]["source"] == str(work / "part.stl")
    written = json.loads((out / "approaches.json").read_text(encoding="utf-8"))
    assert [o["source"] for o in written["objects"]] == [os.path.join("..", "..", "part.stl"),
                                                         "glass"]
    rows = _rows(out)
    monkeypatch.chdir(tmp_path)  # elsewhere: the run's own approach file, paths spelt anew
    result = _ok(_invoke("sweep", "sdm", "--approaches", out / "approaches.json", "--grid", GRID,
                         "--out", os.path.relpath(out, tmp_path), "--resume"))
    assert _rows(out) == rows
    assert json.loads((out / "summary.json").read_text(encoding="utf-8"))["run"][
        "computed_now"] == 0, result.stdout
    stored = next(r for r in rows if r[4] == "part")
    _ok(_invoke("closing", out, "--design", stored[0], "--grasp", stored[1]))


def test_outputs_get_the_mode_the_umask_gives_a_new_file(tmp_path: Path) -> None:
    previous = os.umask(0o027)
    try:
        _ok(_invoke("sweep", "sdm", "--objects", "glass", "--approaches", "2", "--grid", GRID,
                    "--out", tmp_path / "run"))
    finally:
        os.umask(previous)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "run").iterdir()
             if p.suffix in (".sqlite", ".csv", ".json")}
    assert set(modes) == {"results.sqlite", "results.csv", "scores.csv", "summary.json",
                          "approaches.json"}
    assert modes == dict.fromkeys(modes, 0o666 & ~0o027), modes


def test_the_closing_line_lists_the_files_on_disk(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    out = tmp_path / "run"
    result = _ok(_invoke("sweep", "sdm", "--objects", "glass", "--approaches", "2",
                         "--grid", "torque_ratio=0.2;0.6", "--parquet", "--out", out))
    line = next(x for x in result.stderr.splitlines() if x.startswith("wrote "))
    listed = line.removeprefix(f"wrote {out}/").split(", ")
    assert sorted(listed) == sorted(p.name for p in out.iterdir() if p.is_file()
                                    and not p.name.startswith("results.sqlite-"))
    assert "results.parquet" in listed and "fig3.png" not in listed  # one axis: no map


def test_a_search_numbers_its_evaluations_alike_in_every_output(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _ok(_invoke("search", "sdm", "--method", "nelder-mead", "--evaluations", "4",
                "--objects", "glass", "--approaches", "2", "--out", out))
    document = json.loads((out / "search.json").read_text(encoding="utf-8"))
    with (out / "history.csv").open(encoding="utf-8") as handle:
        history = list(csv.DictReader(handle))
    with (out / "results.csv").open(encoding="utf-8") as handle:
        stored = {int(r["design"]) for r in csv.DictReader(handle)}
    numbers = [int(h["evaluation"]) for h in history]
    assert numbers == [d["index"] for d in document["designs"]] == sorted(stored)
    assert numbers[0] == 0
    for row, design in zip(history, document["designs"], strict=True):
        assert float(row["objective"]) == design["score"]


def test_unit_mm_reads_a_millimetre_mesh_in_metres(tmp_path: Path, capsule: Path) -> None:
    millimetres = tmp_path / "capsule_mm.stl"
    mesh = trimesh.load(capsule)
    mesh.apply_scale(1000.0)
    mesh.export(millimetres)
    spec = build_spec("sdm", design=None, grid=ONE_DESIGN, objects=f"{millimetres},glass",
                      approaches="2", force=None, unit="mm", mu=0.7)
    part, glass = (o.load() for o in spec.objects)
    np.testing.assert_allclose(part.mesh.bounds, trimesh.load(capsule).bounds, atol=1e-9)
    assert (spec.objects[0].unit, spec.objects[1].unit) == ("mm", "m")
    assert part.mu == glass.mu == 0.7


@pytest.mark.filterwarnings("default::underact.warnings.MeshWarning")  # as a user sees it
def test_a_mesh_warning_is_one_line_on_stderr(tmp_path: Path, capsule: Path) -> None:
    millimetres = tmp_path / "capsule_mm.stl"
    mesh = trimesh.load(capsule)
    mesh.apply_scale(1000.0)
    mesh.export(millimetres)
    result = _ok(_invoke("sweep", "sdm", "--objects", millimetres, "--approaches", "1",
                         "--grid", ONE_DESIGN, "--out", tmp_path / "run"))
    lines = [x for x in result.stderr.splitlines() if "MeshWarning" in x]
    assert len(lines) == 1 and lines[0].startswith("warning: MeshWarning: "), result.stderr
    assert "unit" in lines[0] and ".py:" not in result.stderr


def test_report_and_closing_say_what_they_could_not_do(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from underact.model.sdm_hand import sdm_hand_xml

    hand, design = tmp_path / "hand.xml", tmp_path / "design.toml"
    hand.write_text(sdm_hand_xml(), encoding="utf-8")
    design.write_text('[[parameter]]\nname = "arm"\nkind = "moment_arm"\n'
                      'entries = [["f1_flexor", "f1_j2"]]\nmin = 0.002\nmax = 0.01\n',
                      encoding="utf-8")
    out = tmp_path / "run"
    _ok(_invoke("sweep", hand, "--design", design, "--objects", "glass", "--approaches", "2",
                "--grid", "arm=0.004;0.008", "--out", out))
    _refused(_invoke("closing", out, "--design", 0, "--grasp", 0, "--png", tmp_path / "c.jpg"),
             "--png", ".png")
    assert not (tmp_path / "c.jpg").exists()
    from underact.design import sweep_replay

    def no_rerun(*args: object, **kwargs: object) -> None:
        raise AssertionError("the output path is checked before the re-run")

    with monkeypatch.context() as patch:
        patch.setattr(sweep_replay, "replay", no_rerun)
        _refused(_invoke("closing", out, "--design", 0, "--grasp", 0, "--out", tmp_path),
                 "--out", "is a folder")
        _refused(_invoke("closing", out, "--design", 0, "--grasp", 0, "--png",
                         tmp_path / "missing" / "c.png"), "--png", "does not exist")
    hand.write_text(sdm_hand_xml().replace("<mujoco", "<mujoco ", 1), encoding="utf-8")
    _refused(_invoke("closing", out, "--design", 0, "--grasp", 0), "has changed since the run",
             str(hand))
    hand.unlink()
    _refused(_invoke("closing", out, "--design", 0, "--grasp", 0), "not found", str(hand))
    empty = tmp_path / "report"
    empty.mkdir()  # an empty folder is a fine place for a report
    result = _ok(_invoke("report", out, "--out", empty))
    assert "warning: pictures not drawn" in result.stderr and "not found" in result.stderr
    assert (empty / "index.html").is_file()


def test_resuming_a_search_as_a_sweep_says_which_run_it_is(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _ok(_invoke("search", "sdm", "--method", "nelder-mead", "--evaluations", "3",
                "--objects", "glass", "--approaches", "1", "--out", out))
    rows = _rows(out)
    _refused(_invoke("sweep", "sdm", "--objects", "glass", "--approaches", "1", "--grid", GRID,
                     "--out", out, "--resume"), "holds a search run, not a sweep",
             "underact search ... --resume")
    assert _rows(out) == rows


def test_a_resumed_sweep_keeps_the_record_of_every_call(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ("sweep", "sdm", "--objects", "glass", "--approaches", "2", "--grid", GRID,
            "--out", out)
    _ok(_invoke(*args))
    first = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    _ok(_invoke(*args, "--resume"))
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["runs"] == [first["run"], summary["run"]]
    assert summary["run"]["computed_now"] == 0 and first["run"]["computed_now"] == 4
    assert summary["computed_seconds"] == pytest.approx(
        first["run"]["seconds_now"] + summary["run"]["seconds_now"], abs=2e-3)
    _ok(_invoke("report", out, "--out", tmp_path / "report"))
    page = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert "seconds computing, all calls" in page
