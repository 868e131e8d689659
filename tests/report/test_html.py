"""``underact report``: a self-contained HTML report of real run folders.

The run folders are made once per module by the real commands with tiny settings: a sweep of
the SDM hand (2 × 2 designs, 4 approaches on glass and mug), ``optimize gripper`` on a 12-grasp
pool (copied into the run folder, as the default run writes it) and ``optimize HAND.xml`` on the
two-finger hand. Expected table values are read from the run's own CSV and JSON files.

The Chromium tests load a copy of the report whose ``<head>`` starts with a probe script (placed
before the page's Content-Security-Policy, so the policy stays as written): it records every
error event and CSP violation and, on load, writes each image's ``naturalWidth`` into the DOM,
which ``--dump-dom`` prints. Console messages go to stderr (``--enable-logging=stderr``); the
report has no script, so any ``CONSOLE`` line there fails the test.
"""

from __future__ import annotations

import csv
import html
import json
import math
import re
import shutil
import statistics
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
import typer
from PIL import Image
from typer.testing import CliRunner, Result

import underact.report.html as report_html
from underact.cli.main import app
from underact.cli.report_cmd import report
from underact.exceptions import InputError
from underact.report.html import GALLERY_SIZE, MARKER, build_report, detect_run_kind

report_app = typer.Typer()
report_app.command()(report)

KINDS = ("sweep", "optimize-gripper", "optimize-hand", "search")
CHROMIUM = shutil.which("chromium") or next(
    (p for p in ("/usr/bin/chromium",) if Path(p).is_file()), None)


def _ok(result: Result) -> Result:
    assert result.exit_code == 0, (result.stdout, result.stderr, result.exception)
    return result


def _invoke(*args: object) -> Result:
    return _ok(CliRunner().invoke(app, [str(a) for a in args]))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from underact.model.builtin_hands import two_finger_xml

    root = tmp_path_factory.mktemp("runs")
    _invoke("sweep", "sdm", "--out", root / "sweep", "--approaches", 4, "--objects",
            "glass,mug", "--grid", "torque_ratio=0.2;1.0,stiffness_ratio=0.3;1.0")
    _invoke("pool", "generate", "--hand", "paper-gripper", "--objects", "can,box", "--spacing",
            0.04, "--no-linf", "--out", root / "gripper-pool.json")
    _invoke("optimize", "gripper", "--pool", root / "gripper-pool.json", "--out",
            root / "gripper")
    shutil.copyfile(root / "gripper-pool.json", root / "gripper" / "pool.json")
    hand = root / "two_finger.xml"
    hand.write_text(two_finger_xml())
    design = root / "design.toml"
    design.write_text('[[parameter]]\nname = "arm1"\nkind = "moment_arm"\n'
                      'entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]\n'
                      'min = 0.004\nmax = 0.012\n')
    _invoke("pool", "generate", "--hand", hand, "--objects", "can", "--no-linf", "--out",
            root / "hand-pool.json")
    _invoke("optimize", hand, "--pool", root / "hand-pool.json", "--design", design, "--out",
            root / "hand")
    _invoke("search", "sdm", "--method", "nelder-mead", "--evaluations", 5, "--approaches", 4,
            "--objects", "glass", "--out", root / "search")
    return {"sweep": root / "sweep", "optimize-gripper": root / "gripper",
            "optimize-hand": root / "hand", "search": root / "search"}


class _Page(HTMLParser):
    """Every src/href, every element id, each image's src by its alt text, and each table's body
    rows as cell texts."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.images: dict[str, str] = {}
        self.ids: set[str] = set()
        self.tags: set[str] = set()
        self.tables: dict[str, list[list[str]]] = {}
        self.headers: dict[str, list[str]] = {}
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._in_head = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        self.tags.add(tag)
        self.links += [v for k, v in attrs if k in ("src", "href") and v is not None]
        if values.get("id"):
            self.ids.add(str(values["id"]))
        if tag == "img" and values.get("alt") and values.get("src"):
            self.images[str(values["alt"])] = str(values["src"])
        if tag == "table":
            self._table = values.get("id") or f"table{len(self.tables)}"
            self.tables[self._table], self.headers[self._table] = [], []
        elif tag == "thead":
            self._in_head = True
        elif tag == "tbody":
            self._in_head = False
        elif tag == "tr" and self._table and not self._in_head:
            self.tables[self._table].append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._table:
            text = "".join(self._cell).strip()
            (self.headers[self._table] if tag == "th" else self.tables[self._table][-1]).append(
                text)
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _parse(index: Path) -> _Page:
    page = _Page()
    page.feed(index.read_text(encoding="utf-8"))
    return page


def _make(runs: dict[str, Path], kind: str, tmp_path: Path) -> tuple[Path, _Page]:
    out = tmp_path / f"report-{kind}"
    _ok(CliRunner().invoke(report_app, [str(runs[kind]), "--out", str(out)]))
    return out, _parse(out / "index.html")


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _pairs(table: list[list[str]]) -> dict[str, str]:
    assert all(len(row) == 2 for row in table)
    return {key: value for key, value in table}


def _close(cell: str, value: float) -> bool:
    return float(cell) == pytest.approx(value, rel=1e-5, abs=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_the_run_kind_is_detected_from_the_files(runs: dict[str, Path], kind: str) -> None:
    assert detect_run_kind(runs[kind]) == kind


@pytest.mark.parametrize("kind", KINDS)
def test_the_index_references_only_files_inside_the_report(runs: dict[str, Path], kind: str,
                                                           tmp_path: Path) -> None:
    out, page = _make(runs, kind, tmp_path)
    assert not page.tags & {"script", "link", "iframe", "object", "embed"}
    assert "url(" not in (out / "index.html").read_text()
    files = [link for link in page.links if not link.startswith("#")]
    assert any(link.endswith(".png") for link in files)
    for link in page.links:
        assert not re.match(r"^[a-z][a-z0-9+.-]*:", link, re.I), link  # no scheme at all
        assert not link.startswith(("/", "\\")) and ".." not in Path(link).parts, link
        if link.startswith("#"):
            assert link[1:] in page.ids, link
        else:
            target = (out / link).resolve()
            assert target.is_file() and out.resolve() in target.parents, link
    marker = json.loads((out / MARKER).read_text())
    assert marker["format"] == "underact.report" and marker["kind"] == kind


def test_the_sweep_tables_hold_the_numbers_of_the_run(runs: dict[str, Path],
                                                      tmp_path: Path) -> None:
    run = runs["sweep"]
    _, page = _make(runs, "sweep", tmp_path)
    summary = json.loads((run / "summary.json").read_text())["scores"]
    scores = _csv(run / "scores.csv")
    assert page.headers["scores"] == list(scores[0])
    assert page.tables["scores"] == [list(row.values()) for row in scores]
    optimum = _pairs(page.tables["optimum"])
    for name in (*summary["parameters"], "average"):
        assert _close(optimum[name], summary["optimum"][name])
    designs = sorted(summary["designs"], key=lambda d: -d["average"])[:GALLERY_SIZE]
    expected = [[*(d[n] for n in summary["parameters"]),
                 *(d["stable"][o] for o in summary["objects"]), d["average"]] for d in designs]
    table = page.tables["best-designs"]
    assert len(table) == len(expected)
    assert all(_close(c, v) for row, want in zip(table, expected, strict=True)
               for c, v in zip(row, want, strict=True))
    results = [r for r in _csv(run / "results.csv")
               if int(r["design"]) == summary["optimum"]["index"]]
    by_approach = {(r["object"], r["approach"]): r for r in results}
    stable = sum(r["stable_throughout"] == "1" for r in results)
    best, worst = page.tables["best-grasps"], page.tables["worst-grasps"]
    assert len(best) == min(GALLERY_SIZE, len(results))
    assert len(worst) == min(GALLERY_SIZE, len(results) - len(best))
    for row in best + worst:
        source = by_approach[(row[0], row[1])]
        assert row[2] == source["verdict"] and _close(row[7], float(source["max_unbalanced"]))
    assert [r[3] for r in best] == ["1"] * min(stable, len(best)) + ["0"] * (len(best) - stable)
    if len(results) - stable >= len(worst):
        assert all(r[3] == "0" for r in worst)


def test_the_gripper_tables_hold_the_numbers_of_the_run(runs: dict[str, Path],
                                                        tmp_path: Path) -> None:
    run = runs["optimize-gripper"]
    _, page = _make(runs, "optimize-gripper", tmp_path)
    table1 = _csv(run / "table1.csv")
    summary = json.loads((run / "summary.json").read_text())
    assert [r[:-1] for r in page.tables["table1"]] == [list(r.values()) for r in table1]
    for row in page.tables["table1"]:
        assert _close(row[-1], summary[row[0]]["median_unbalanced_N_mm"])
    pool = json.loads((run / "pool.json").read_text())
    torques = {r["grasp"]: r for r in _csv(run / "unbalanced.csv")}
    designs = [c for c in next(iter(torques.values())) if c != "grasp"]
    for row in page.tables["objects"]:
        grasps = [g["id"] for g in pool["grasps"] if g["object"]["name"] == row[0]]
        assert int(row[4]) + int(row[5]) == len(grasps)
        for cell, design in zip(row[6:], designs, strict=True):
            if not grasps:
                assert cell == "—"
                continue
            assert _close(cell, statistics.median(float(torques[g][design]) for g in grasps))
    assert {r[0] for r in page.tables["objects"]} == set(pool["objects"])
    last = sorted(float(r[designs[-1]]) for r in torques.values())
    assert [float(r[-2]) for r in page.tables["best-grasps"]] == last[:GALLERY_SIZE]
    assert [float(r[-2]) for r in page.tables["worst-grasps"]] == last[::-1][:GALLERY_SIZE]
    solves = page.tables["solves"]
    solved = 1 + 2 * 2  # the ad-hoc evaluation, then two stages of each optimisation
    assert len(solves) == len((run / "solver.log").read_text().splitlines()) == solved


def test_the_hand_tables_hold_the_numbers_of_the_run(runs: dict[str, Path],
                                                     tmp_path: Path) -> None:
    run = runs["optimize-hand"]
    _, page = _make(runs, "optimize-hand", tmp_path)
    design = json.loads((run / "design.json").read_text())
    assert {k: float(v) for k, v in _pairs(page.tables["design"]).items()} == pytest.approx(
        design["parameters_SI"], rel=1e-5)
    solve = _pairs(page.tables["solve"])
    assert solve["status"] == design["status"]
    assert _close(solve["median_unbalanced_N_mm"], design["median_unbalanced_N_mm"])
    assert "two_finger_optimised.xml" in _pairs(page.tables["inputs"])["optimised hands"]


def test_run_file_text_is_escaped(runs: dict[str, Path], tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(runs["optimize-gripper"], run)
    evil = '<script>alert("x")</script>&'
    table1 = run / "table1.csv"
    quoted = '"' + evil.replace('"', '""') + '"'  # CSV quoting
    table1.write_text(table1.read_text().replace("ad-hoc", quoted))
    summary = json.loads((run / "summary.json").read_text())
    summary[evil] = summary.pop("ad-hoc")
    (run / "summary.json").write_text(json.dumps(summary))
    result = build_report(run, tmp_path / "out")
    text = result.index.read_text()
    assert "<script" not in text and html.escape(evil) in text
    assert _parse(result.index).tables["table1"][0][0] == evil


def test_an_unknown_folder_exits_1_with_one_error_line(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    result = CliRunner().invoke(report_app, [str(tmp_path), "--out", str(tmp_path / "r")])
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: InputError: ")
    assert str(tmp_path) in lines[0] and "scores.csv" in lines[0] and "notes.txt" in lines[0]
    assert not (tmp_path / "r").exists()
    missing = CliRunner().invoke(report_app, [str(tmp_path / "nope")])
    assert missing.exit_code == 1 and "no such run folder" in missing.stderr


def test_a_malformed_run_file_is_an_input_error(runs: dict[str, Path], tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(runs["sweep"], run)
    (run / "summary.json").write_text("{not json")
    with pytest.raises(InputError, match="summary.json: cannot read it as JSON"):
        build_report(run, tmp_path / "out")
    (run / "summary.json").write_text(json.dumps({"inputs": {}, "scores": {}}))
    with pytest.raises(InputError, match="not in the expected format"):
        build_report(run, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_only_an_earlier_report_is_overwritten(runs: dict[str, Path], tmp_path: Path) -> None:
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    result = CliRunner().invoke(report_app, [str(runs["sweep"]), "--out", str(other)])
    assert result.exit_code == 1 and "not an underact report" in result.stderr
    assert [p.name for p in other.iterdir()] == ["thesis.tex"]
    with pytest.raises(InputError, match="holds the run folder"):
        build_report(runs["sweep"], runs["sweep"].parent)
    out = tmp_path / "report"
    build_report(runs["sweep"], out)
    (out / "stale.txt").write_text("from the first report")
    again = build_report(runs["optimize-hand"], out)
    assert again.kind == "optimize-hand" and not (out / "stale.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "report"]  # no temporaries


def test_a_failed_build_leaves_the_earlier_report(runs: dict[str, Path], tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "report"
    build_report(runs["sweep"], out)
    before = (out / "index.html").read_text()

    def full_disk(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(shutil, "copyfile", full_disk)
    with pytest.raises(InputError, match="No space left"):
        build_report(runs["optimize-gripper"], out)
    assert (out / "index.html").read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["report"]


def test_the_gallery_hook_pictures_are_copied_into_the_report(
        runs: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    picture = tmp_path / "grasp.PNG"
    shutil.copyfile(runs["sweep"] / "fig3.png", picture)
    calls: list[list[str]] = []

    def pictures(run: Path, grasps: Any, *, scratch: Path) -> dict[str, Path]:
        calls.append([g.key for g in grasps])
        drawn = scratch / "drawn.png"  # a picture the hook makes now
        shutil.copyfile(picture, drawn)
        return {grasps[0].key: picture, grasps[-1].key: drawn}

    monkeypatch.setattr(report_html, "grasp_image_paths", pictures)
    result = build_report(runs["sweep"], tmp_path / "out")
    page = _parse(result.index)
    gallery = [key for key in calls[0] if not key.startswith("closing of ")]
    assert len(calls) == 1 and len(gallery) == sum(
        len(page.tables[t]) for t in ("best-grasps", "worst-grasps"))
    assert 1 <= len(calls[0]) - len(gallery) <= 2  # the closings of a best and a worst grasp
    assert result.images[-2:] == ("images/grasps/000.png", "images/grasps/001.png")
    for name in result.images[-2:]:
        assert (result.out / name).read_bytes() == picture.read_bytes() and name in page.links
    assert "<!--" not in result.index.read_text()


def test_the_search_tables_hold_the_numbers_of_the_run(runs: dict[str, Path],
                                                       tmp_path: Path) -> None:
    run = runs["search"]
    result = json.loads((run / "search.json").read_text())["result"]
    _, page = _make(runs, "search", tmp_path)
    best = _pairs(page.tables["best"])
    for name, value in zip(result["space"]["names"], result["best_design"], strict=True):
        assert _close(best[name], value)
    assert _close(best["objective (mean stable fraction)"], result["best_value"])
    assert int(best["evaluations"]) == len(result["history_values"]) == len(
        page.tables["history"])
    history = _csv(run / "history.csv")
    running = -math.inf
    for row, value in zip(history, result["history_values"], strict=True):
        running = max(running, value)  # best so far, derived here
        assert float(row["objective"]) == value and float(row["best_so_far"]) == running
    assert "images/history.png" in page.links


def test_a_search_report_shows_its_best_design_per_object_and_its_grasps(
        runs: dict[str, Path], tmp_path: Path) -> None:
    from underact.design.sweep_replay import replay, row_differences, run_design, spec_from_run

    run = runs["search"]
    values = json.loads((run / "search.json").read_text())["result"]["history_values"]
    best = values.index(max(values))  # the first best, derived here
    rows = [r for r in _csv(run / "results.csv") if int(r["design"]) == best]
    result = build_report(run, tmp_path / "out")
    page = _parse(result.index)
    per_object = {obj: str(sum(int(r["stable_throughout"]) for r in rows if r["object"] == obj))
                  for obj in dict.fromkeys(r["object"] for r in rows)}
    assert dict(map(tuple, page.tables["best-per-object"])) == per_object  # type: ignore[arg-type]
    shown = [row for t in ("best-grasps", "worst-grasps") for row in page.tables[t]]
    columns = ("object", "approach", "verdict", "stable_throughout", "slipped", "events")
    assert shown and {tuple(row[:6]) for row in shown} <= {
        tuple(r[c] for c in columns) for r in rows}  # the best design's rows
    spec = spec_from_run(run)
    index, design = run_design(run, spec, None)
    assert index == best
    for row in rows:  # the pictures' re-runs are the rows the search stored
        again = replay(spec, best, int(row["grasp"]), values=design)
        stored = {**row, "events": int(row["events"]), "contacts": int(row["contacts"]),
                  "stable_throughout": int(row["stable_throughout"]),
                  "slipped": int(row["slipped"])}
        for name in ("max_unbalanced", "final_residual", "force"):
            stored[name] = float(row[name]) if row[name] else None
        assert row_differences(spec, again, stored) == []


def test_a_replayed_sweep_row_is_the_stored_row(runs: dict[str, Path]) -> None:
    """Gallery pictures re-run rows from the recorded inputs: they must be the rows computed."""
    from underact.design.sweep_replay import replay, spec_from_run

    spec = spec_from_run(runs["sweep"])
    rows = _csv(runs["sweep"] / "results.csv")
    checked = 0
    for row in rows[::3]:
        again = replay(spec, int(row["design"]), int(row["grasp"]))
        if row["verdict"] == "missed":
            assert again.closing is None
            continue
        assert again.closing is not None
        final = again.closing.final
        assert (final.verdict.value if final is not None else "open") == row["verdict"]
        assert int(again.closing.stable_throughout) == int(row["stable_throughout"])
        assert len(again.closing.event_results) == int(row["events"])
        assert float(row["max_unbalanced"]) == pytest.approx(again.closing.max_unbalanced,
                                                             rel=1e-12, abs=1e-15)
        checked += 1
    assert checked >= 5
    with pytest.raises(InputError, match="not in this sweep"):
        replay(spec, len(spec.designs), 0)


def test_gallery_pictures_of_a_sweep_and_of_a_pool(runs: dict[str, Path],
                                                   tmp_path: Path) -> None:
    from underact.report.gallery import PICTURE_SIZE

    for kind in ("sweep", "optimize-gripper"):
        result = build_report(runs[kind], tmp_path / kind)
        page = _parse(result.index)
        closings = {page.images[k] for k in page.images if k.startswith("closing of ")}
        pictures = [name for name in result.images
                    if name.startswith("images/grasps/") and name not in closings]
        rows = sum(len(page.tables[t]) for t in ("best-grasps", "worst-grasps"))
        assert 0 < len(pictures) <= rows
        for name in pictures:
            assert name in page.links
            with Image.open(result.out / name) as image:
                assert image.size == PICTURE_SIZE


def test_a_sweep_report_shows_the_closing_of_a_best_and_a_worst_grasp(
        runs: dict[str, Path], tmp_path: Path) -> None:
    from underact.design.sweep_replay import replay, spec_from_run

    run = runs["sweep"]
    result = build_report(run, tmp_path / "out")
    page = _parse(result.index)
    optimum = json.loads((run / "summary.json").read_text())["scores"]["optimum"]["index"]
    rows = {int(r["grasp"]): r for r in _csv(run / "results.csv") if int(r["design"]) == optimum}
    shown = [(int(d), int(g), page.images[k]) for k in page.images
             for d, g in re.findall(r"^closing of design (\d+), grasp (\d+)$", k)]
    assert "Closing sequences" in result.sections and len(shown) == 2
    assert {d for d, _, _ in shown} == {optimum}
    best, worst = rows[shown[0][1]], rows[shown[1][1]]
    stable_events = [int(r["events"]) for r in rows.values() if r["stable_throughout"] == "1"]
    assert best["stable_throughout"] == "1" and int(best["events"]) == max(stable_events)
    assert int(worst["events"]) > 0 and worst["verdict"] != "error"
    if any(r["stable_throughout"] == "0" and int(r["events"]) > 0 for r in rows.values()):
        assert worst["stable_throughout"] == "0"
    spec = spec_from_run(run)
    for design, grasp, image_path in shown:
        closing = replay(spec, design, grasp).closing
        assert closing is not None
        panels = len(closing.trace.events) + 1  # one per contact event, then the final posture
        columns = min(panels, 5)
        with Image.open(result.out / image_path) as image:
            assert image.size == (320 * columns, 320 * math.ceil(panels / columns))
            assert len(image.convert("L").getcolors(256) or ()) > 10  # drawn, not blank


def test_pictures_that_cannot_be_drawn_are_explained(runs: dict[str, Path], tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import underact.design.sweep_replay as replay_module

    def missing(run: Path) -> Any:
        raise InputError("hand 'gone.xml' of the sweep not found")

    monkeypatch.setattr(replay_module, "spec_from_run", missing)
    result = build_report(runs["sweep"], tmp_path / "out")
    text = result.index.read_text()
    assert "Pictures not drawn: hand &#x27;gone.xml&#x27; of the sweep not found" in text
    assert not any(name.startswith("images/grasps/") for name in result.images)


@pytest.mark.slow
def test_the_report_of_the_default_gripper_study(tmp_path: Path) -> None:
    run = tmp_path / "gripper"
    _invoke("optimize", "gripper", "--out", run, "--workers", 2)
    out, page = _make({"optimize-gripper": run}, "optimize-gripper", tmp_path)
    assert len(page.tables["table1"]) == 3
    pool = json.loads((run / "pool.json").read_text())
    assert sum(int(r[4]) + int(r[5]) for r in page.tables["objects"]) == len(pool["grasps"])
    assert (out / "images" / "fig6.png").is_file()


# -- headless Chromium ---------------------------------------------------------------------------

PROBE = """<script>
window.__errors = [];
window.addEventListener("error", (e) => __errors.push(
  e.target && e.target.src ? "failed to load " + e.target.src : String(e.message)), true);
document.addEventListener("securitypolicyviolation", (e) => __errors.push("CSP " + e.blockedURI));
window.addEventListener("load", () => {
  const probe = document.createElement("pre");
  probe.id = "underact-probe";
  probe.textContent = JSON.stringify({errors: __errors, images: [...document.images].map(
    (i) => [i.getAttribute("src"), i.complete, i.naturalWidth])});
  document.body.appendChild(probe);
});
</script>"""


def _load_in_chromium(out: Path, tmp_path: Path, *, extra: str = "") -> tuple[dict[str, Any],
                                                                              list[str]]:
    """(probe record, console lines) of a probed copy of the report ``out``."""
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    copy = tmp_path / "probed"
    shutil.copytree(out, copy)
    index = copy / "index.html"
    text = index.read_text().replace("<head>", "<head>" + PROBE, 1)
    index.write_text(text.replace("</body>", extra + "</body>", 1))
    command = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run",
               f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr", "--v=0",
               "--virtual-time-budget=5000", "--dump-dom", index.as_uri()]
    done = subprocess.run(command, capture_output=True, text=True, timeout=90, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="underact-probe">(.*?)</pre>', done.stdout, re.S)
    assert found, done.stdout[-2000:]
    console = [line for line in done.stderr.splitlines() if ":CONSOLE" in line]
    return json.loads(html.unescape(found.group(1))), console


@pytest.mark.chromium
@pytest.mark.parametrize("kind", KINDS)
def test_every_image_loads_in_headless_chromium(runs: dict[str, Path], kind: str,
                                                tmp_path: Path) -> None:
    result = build_report(runs[kind], tmp_path / "report")
    probe, console = _load_in_chromium(result.out, tmp_path)
    assert probe["errors"] == [] and console == []
    assert [src for src, _, _ in probe["images"]] == list(result.images)
    assert all(complete and width > 0 for _, complete, width in probe["images"])


@pytest.mark.chromium
def test_the_chromium_probe_sees_missing_images_and_blocked_loads(runs: dict[str, Path],
                                                                  tmp_path: Path) -> None:
    result = build_report(runs["sweep"], tmp_path / "report")
    (result.out / "images" / "fig3.png").unlink()
    probe, console = _load_in_chromium(
        result.out, tmp_path, extra='<img src="https://example.invalid/x.png" alt="remote">')
    widths = {src: width for src, _, width in probe["images"]}
    broken = {src for src, width in widths.items() if width == 0}
    assert broken == {"images/fig3.png", "https://example.invalid/x.png"}
    assert len(widths) > 2  # the gallery's pictures loaded
    assert any("fig3.png" in e for e in probe["errors"])
    assert any("example.invalid" in line for line in console)  # the CSP blocks it, and says so
