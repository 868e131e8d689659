"""Self-contained HTML report of a run folder (``underact report RUN_DIR --out OUT``).

OUT holds ``index.html`` (inline CSS, no script; a Content-Security-Policy lets the page load
nothing but its own images, so it opens from disk with no server and no network), ``images/``
(the run's figures, copied) and the marker file :data:`MARKER`, which lets a later report replace
the folder. The run kind is detected from its files:

* ``optimize-gripper`` (``underact optimize gripper``): ``table1.csv`` and ``summary.json``;
* ``optimize-hand`` (``underact optimize HAND.xml``): ``design.json`` and ``unbalanced.csv``;
* ``sweep`` (``underact sweep``): ``summary.json`` (inputs, scores) and ``scores.csv``.

Every text from the run's files is escaped. The report is built in a temporary folder next to
OUT and moved into place, so OUT is never half-written.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import statistics
import tempfile
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from html import escape
from pathlib import Path
from typing import Any, Literal

from underact.exceptions import InputError

__all__ = ["GALLERY_SIZE", "MARKER", "GalleryGrasp", "ReportResult", "RunKind", "build_report",
           "detect_run_kind", "grasp_image_paths"]

MARKER = "underact-report.json"
GALLERY_SIZE = 5  # grasps in each of the best and worst tables
RunKind = Literal["optimize-gripper", "optimize-hand", "sweep", "search"]
_SIGNATURES: dict[RunKind, tuple[str, ...]] = {
    "optimize-gripper": ("table1.csv", "summary.json"),
    "optimize-hand": ("design.json", "unbalanced.csv"),
    "sweep": ("summary.json", "scores.csv"),
    "search": ("search.json",),
}
_TITLES: dict[RunKind, str] = {
    "optimize-gripper": "Global design QP of the paper gripper (underact optimize gripper)",
    "optimize-hand": "Global design QP of a hand (underact optimize HAND.xml)",
    "sweep": "Design sweep (underact sweep)",
    "search": "Continuous design search (underact search)",
}
# Sweep outcomes from best to worst (underact.design.sweep.result_columns).
_VERDICT_RANK = {"stable": 0, "unbalanced": 1, "slip": 2, "indeterminate": 3, "open": 4,
                 "missed": 4, "error": 5}
_CSP = ("default-src 'none'; img-src 'self' file:; style-src 'unsafe-inline'; "
        "base-uri 'none'; form-action 'none'")
_CSS = """
body{font-family:system-ui,sans-serif;margin:2rem auto;max-width:72rem;padding:0 1rem;
color:#222;line-height:1.4}
h1{font-size:1.5rem}h2{font-size:1.2rem;border-bottom:1px solid #ccc;margin-top:2rem}
h3{font-size:1rem}table{border-collapse:collapse;margin:.5rem 0 1rem}
th,td{border:1px solid #ccc;padding:.2rem .5rem;text-align:left;vertical-align:top}
th{background:#f3f3f3}tr.optimum td{background:#e8f4e8;font-weight:600}
code{font-size:.85em;word-break:break-all}figure{margin:1rem 0}
figure img{max-width:100%;height:auto;border:1px solid #ddd}
td img{max-width:12rem;height:auto}nav a{margin-right:1rem}.note{color:#666}
"""


@dataclass(frozen=True, slots=True, kw_only=True)
class GalleryGrasp:
    """One grasp of a report's gallery of best and worst grasps.

    Attributes
    ----------
    key
        Unique within the report: ``design D, grasp G`` (sweep rows of results.csv: the final
        grasp), ``closing of design D, grasp G`` (that row's closing snapshots) or the pool's
        grasp id (optimise runs).
    object
        Object name.
    approach
        Approach or grasp id, as the run's files name it.
    group
        ``"best"`` or ``"worst"``.
    """

    key: str
    object: str
    approach: str
    group: Literal["best", "worst"]


@dataclass(frozen=True, slots=True, kw_only=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    kind
        Detected run kind.
    run
        The run folder.
    out
        The report folder.
    index
        ``out / "index.html"``.
    images
        Image files of the report, relative to ``out``.
    sections
        Section headings, in page order.
    problems
        What the report could not show and why (e.g. the grasp pictures, when the run's hand
        file is no longer found); the page says so too.
    """

    kind: RunKind
    run: Path
    out: Path
    index: Path
    images: tuple[str, ...]
    sections: tuple[str, ...]
    problems: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {"kind": self.kind, "run": str(self.run), "out": str(self.out),
                "index": str(self.index), "images": list(self.images),
                "sections": list(self.sections)}


@dataclass(frozen=True, slots=True)
class _Markup:
    """HTML that is already safe (built here, every run-file text in it escaped)."""

    text: str


@dataclass(frozen=True, slots=True)
class _Section:
    heading: str
    body: str
    images: tuple[tuple[str, Path], ...] = ()  # (path relative to OUT, source file)
    grasps: tuple[GalleryGrasp, ...] = ()  # body has a _picture_slot(i) for grasps[i]


def grasp_image_paths(run: Path, grasps: Sequence[GalleryGrasp], *,
                      scratch: Path) -> dict[str, Path]:
    """Pictures of the gallery's grasps, by :attr:`GalleryGrasp.key`, drawn into ``scratch``.

    Sweep and search runs: each row is re-run from the run's recorded inputs
    (:mod:`underact.design.sweep_replay`) and its final grasp drawn with its contact forces and
    verdict colour; rows that touched nothing get no picture. Optimise runs with a
    ``pool.json``: the pool grasp, geometry only (hand, object, contacts, cones). ``scratch`` is
    an empty temporary folder, deleted after the report is written; :func:`build_report` copies
    each picture into ``images/grasps/`` of the report.

    Raises
    ------
    InputError
        The run's hand or objects cannot be found (the report then says so instead).
    """
    from underact.report.gallery import pool_pictures, sweep_pictures

    if not grasps:
        return {}
    if detect_run_kind(run) in ("sweep", "search"):
        return sweep_pictures(run, grasps, scratch)
    return pool_pictures(run, grasps, scratch)


def detect_run_kind(run: Path) -> RunKind:
    """The kind of run folder ``run`` is, from the files it holds.

    Raises
    ------
    InputError
        ``run`` is not a folder, or holds none of the file sets of a known run (the message
        lists what was expected and what was found).
    """
    run = Path(run)
    if not run.is_dir():
        raise InputError(f"{run}: no such run folder")
    for kind, names in _SIGNATURES.items():
        if all((run / name).is_file() for name in names):
            return kind
    expected = "; ".join(f"{' and '.join(n)} ({k})" for k, n in _SIGNATURES.items())
    present = sorted(p.name for p in run.iterdir())
    more = f", … ({len(present) - 20} more)" if len(present) > 20 else ""
    found = ", ".join(present[:20]) + more or "nothing"
    raise InputError(f"{run}: not an underact run folder: expected {expected}; found {found}")


def build_report(run: Path, out: Path) -> ReportResult:
    """Write the HTML report of run folder ``run`` to folder ``out`` (atomically).

    Raises
    ------
    InputError
        Unknown run folder, unreadable or malformed run files, or ``out`` exists and is not an
        earlier underact report (no :data:`MARKER`), or contains the run.
    """
    run, out = Path(run), Path(out)
    kind = detect_run_kind(run)
    _check_out(run, out)
    sections = _build_sections(run, kind)
    marker = {"format": "underact.report", "version": 1, "kind": kind,
              "run": str(run.resolve()), "underact_version": _version(),
              "generated_utc": _now()}
    with tempfile.TemporaryDirectory(prefix="underact-report-") as scratch:
        sections, problem = _with_pictures(run, sections, Path(scratch))
        images = tuple(item for section in sections for item in section.images)
        _write_folder(out.resolve(), _render_page(run, kind, sections), images, marker)
    return ReportResult(kind=kind, run=run, out=out, index=out / "index.html",
                        images=tuple(name for name, _ in images),
                        sections=tuple(s.heading for s in sections),
                        problems=(f"pictures not drawn: {problem}",) if problem else ())


def _build_sections(run: Path, kind: RunKind) -> list[_Section]:
    try:
        sections = _SECTION_BUILDERS[kind](run)
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError(f"{run}: the files of this {kind} run are not in the expected format "
                         f"({type(err).__name__}: {err})") from err
    return [_run_section(run, kind, sections[0]), *sections[1:]]


def _picture_slot(index: int) -> _Markup:
    return _Markup(f"<!--grasp picture {index}-->")


def _with_pictures(run: Path, sections: Sequence[_Section], scratch: Path,
                   ) -> tuple[list[_Section], str | None]:
    """Fill the gallery's picture slots from :func:`grasp_image_paths` (or with "—").

    Returns the sections and, where no picture could be drawn, why.
    """
    note, problem = "", None
    try:
        pictures = grasp_image_paths(run, [g for s in sections for g in s.grasps],
                                     scratch=scratch)
    except InputError as err:
        pictures, problem = {}, str(err)
        note = _para(f"Pictures not drawn: {err}")
    done, count = [], 0
    for section in sections:
        body, images = section.body, list(section.images)
        if section.grasps and note:
            body += note
        for index, grasp in enumerate(section.grasps):
            cell = "—"
            if grasp.key in pictures:
                source = Path(pictures[grasp.key])
                if not source.is_file():
                    raise InputError(f"{source}: the picture of grasp {grasp.key!r} does not "
                                     "exist")
                target = f"images/grasps/{count:03d}{source.suffix.lower()}"
                images.append((target, source))
                count += 1
                cell = f'<img src="{escape(target)}" alt="{escape(grasp.key)}">'
            body = body.replace(_picture_slot(index).text, cell)
        done.append(_Section(section.heading, body, tuple(images), section.grasps))
    return done, problem


def _check_out(run: Path, out: Path) -> None:
    resolved_out, resolved_run = out.resolve(), run.resolve()
    if resolved_out == resolved_run or resolved_out in resolved_run.parents:
        raise InputError(f"{out}: holds the run folder {run}; choose another --out")
    if not out.exists():
        return
    if not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    if not _is_report(out) and any(out.iterdir()):
        raise InputError(f"{out}: exists and is not an underact report (no {MARKER}); refusing "
                         "to overwrite it: remove it or choose another --out")


def _is_report(folder: Path) -> bool:
    try:
        document = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(document, dict) and document.get("format") == "underact.report"


def _write_folder(out: Path, page: str, images: Sequence[tuple[str, Path]],
                  marker: Mapping[str, Any]) -> None:
    """Build the report in a temporary sibling of ``out``, then move it into place."""
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as err:
        raise InputError(f"{out}: cannot create the report here: {err.strerror or err}") from err
    try:
        tmp.chmod(0o755)
        for name, source in images:
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, tmp / name)
        (tmp / "index.html").write_text(page, encoding="utf-8")
        (tmp / MARKER).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
        _move_into_place(tmp, out)
    except OSError as err:
        raise InputError(f"{out}: cannot write the report: {err.strerror or err}") from err
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _move_into_place(tmp: Path, out: Path) -> None:
    """Rename ``tmp`` to ``out``; an earlier report there is renamed away first, then deleted."""
    if not out.exists():
        os.replace(tmp, out)
        return
    old = out.parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except OSError:
        os.replace(old, out)  # put the earlier report back
        raise
    shutil.rmtree(old, ignore_errors=True)


# -- reading run files -------------------------------------------------------------------------

def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot read it as JSON: {err}") from err


def _read_csv(path: Path) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            return list(csv.DictReader(handle))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise InputError(f"{path}: cannot read it as CSV: {err}") from err


def _read_lines_json(path: Path) -> list[Any]:
    try:
        return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()
                if line.strip()]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot read it as JSON lines: {err}") from err


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# -- HTML pieces -------------------------------------------------------------------------------

def _cell(value: object) -> str:
    if isinstance(value, _Markup):
        return value.text
    if isinstance(value, float):
        return escape(f"{value:.6g}")
    return escape("—" if value is None or value == "" else str(value))


def _table(headers: Sequence[str], rows: Iterable[Sequence[object]], *,
           table_id: str | None = None, marked: Iterable[int] = ()) -> str:
    marks = set(marked)
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = "".join(
        ('<tr class="optimum">' if i in marks else "<tr>")
        + "".join(f"<td>{_cell(v)}</td>" for v in row) + "</tr>\n"
        for i, row in enumerate(rows))
    ident = f' id="{escape(table_id)}"' if table_id else ""
    return f"<table{ident}><thead><tr>{head}</tr></thead><tbody>\n{body}</tbody></table>\n"


def _pairs(rows: Iterable[tuple[str, object]], *, table_id: str | None = None) -> str:
    return _table(("item", "value"), rows, table_id=table_id)


def _para(text: str) -> str:
    return f'<p class="note">{escape(text)}</p>\n'


def _code(text: str) -> _Markup:
    return _Markup(f"<code>{escape(text)}</code>")


def _digest(text: object) -> _Markup:
    """A sha256 shortened to 12 hex digits; the whole digest is the cell's tooltip."""
    full = escape(str(text or ""))
    return _Markup(f'<code title="{full}">{full[:12]}…</code>' if full else "—")


def _flatten(document: Mapping[str, Any], prefix: str = "") -> list[tuple[str, object]]:
    rows: list[tuple[str, object]] = []
    for key, value in document.items():
        if isinstance(value, Mapping):
            rows += _flatten(value, f"{prefix}{key}.")
        else:
            rows.append((f"{prefix}{key}", json.dumps(value) if isinstance(value, list)
                         else value))
    return rows


def _figure(run: Path, name: str, heading: str, caption: str) -> _Section:
    source = run / name
    if not source.is_file():
        return _Section(heading, _para(f"{name} is not in the run folder."))
    target = f"images/{name}"
    body = (f'<figure><img src="{escape(target)}" alt="{escape(caption)}">'
            f"<figcaption>{escape(caption)}</figcaption></figure>\n")
    return _Section(heading, body, ((target, source),))


def _render_page(run: Path, kind: RunKind, sections: Sequence[_Section]) -> str:
    nav = "".join(f'<a href="#s{i}">{escape(s.heading)}</a>' for i, s in enumerate(sections))
    parts = "".join(f'<section id="s{i}"><h2>{escape(s.heading)}</h2>\n{s.body}</section>\n'
                    for i, s in enumerate(sections))
    title = f"{_TITLES[kind]}: {run.name}"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
            f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">\n'
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{escape(title)}</title>\n<style>{_CSS}</style></head>\n<body>\n"
            f"<h1>{escape(title)}</h1>\n<nav>{nav}</nav>\n{parts}"
            f"<footer class=\"note\">underact {escape(_version())}, {escape(_now())}</footer>\n"
            "</body></html>\n")


def _version() -> str:
    from underact import __version__

    return str(__version__)


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def _run_section(run: Path, kind: RunKind, inputs: _Section) -> _Section:
    """'What was run': the kind, the folder, the kind's inputs and every file's sha256."""
    overview = _pairs([("run kind", kind), ("run folder", str(run.resolve())),
                       ("report made by underact", _version())], table_id="overview")
    files = [(p.name, p.stat().st_size, _code(_sha256(p)))
             for p in sorted(run.iterdir()) if p.is_file()]
    body = (overview + inputs.body + "<h3>Files of the run folder</h3>\n"
            + _table(("file", "bytes", "sha256"), files, table_id="files"))
    return _Section("What was run", body, inputs.images)


# -- sweep ---------------------------------------------------------------------------------------

def _sweep_sections(run: Path) -> list[_Section]:
    summary = _read_json(run / "summary.json")
    scores = summary["scores"]
    optimum = scores["optimum"]
    names, objects = list(scores["parameters"]), list(scores["objects"])
    best = sorted(range(len(scores["designs"])), key=lambda i: -scores["designs"][i]["average"])
    rows = [[*(scores["designs"][i][n] for n in names),
             *(scores["designs"][i]["stable"][o] for o in objects), scores["designs"][i]["average"]]
            for i in best[:GALLERY_SIZE]]
    headline = (_pairs([*((n, optimum[n]) for n in names), ("average", optimum["average"]),
                        ("design index", optimum["index"])], table_id="optimum")
                + "<h3>Best designs (average of per-object normalised stable counts)</h3>\n"
                + _table((*names, *(f"stable {o}" for o in objects), "average"), rows,
                         table_id="best-designs"))
    table = _read_csv(run / "scores.csv")
    marked = [i for i, row in enumerate(table)
              if all(float(row[n]) == float(optimum[n]) for n in names)]
    per_object = (_para("Stable grasps (stable throughout the closing) per object and design; "
                        "the optimum is highlighted.")
                  + _table(list(table[0]) if table else [], [list(r.values()) for r in table],
                           table_id="scores", marked=marked))
    return [_sweep_inputs(summary), _Section("Optimum (Fig. 3) and best designs", headline),
            _figure(run, "fig3.png", "Fig. 3", "Fig. 3 (fig3.png): stable grasps per design, "
                    "normalised per object, and their average; the optimum is marked."),
            _Section("Per object", per_object), *_sweep_gallery(run, int(optimum["index"]))]


def _search_sections(run: Path) -> list[_Section]:
    document = _read_json(run / "search.json")
    result = document["result"]
    names = list(result["space"]["names"])
    best = dict(zip(names, result["best_design"], strict=True))
    headline = _pairs([*best.items(), ("objective (mean stable fraction)", result["best_value"]),
                       ("method", result["method"]), ("seed", result["seed"]),
                       ("evaluations", result["evaluations"]), ("batches", result["batches"]),
                       ("iterations", result["iterations"]),
                       ("stop reason", result["stop_reason"]),
                       ("evaluations computed by the last run", document.get("computed_now")),
                       ("seconds of the last run", document.get("seconds_now")),
                       ("evaluations not analysed (errors)", document.get("errors"))],
                      table_id="best")
    space = _table(("parameter", "lower", "upper"),
                   list(zip(names, result["space"]["lower"], result["space"]["upper"],
                            strict=True)), table_id="search-space")
    values = result["history_values"]
    best_at = max(range(len(values)), key=lambda i: values[i]) if values else -1
    history = (_para("Every evaluated design in order (search.json); the best is highlighted.")
               + _table(("evaluation", *names, "objective"),
                        [[i, *design, value] for i, (design, value) in enumerate(
                            zip(result["history_designs"], values, strict=True))],
                        table_id="history", marked=[best_at]))
    inputs = _sweep_inputs({"inputs": document["inputs"], "run": {}})
    return [_Section(inputs.heading, inputs.body.replace(
                "not recorded by the sweep", "not recorded by the search")),
            _Section("Best design", headline + _search_best_counts(document, best_at)
                     + "<h3>Search space</h3>\n" + space),
            _figure(run, "history.png", "Search history",
                    "history.png: the objective of every evaluated design and the best so far."),
            _Section("Evaluations", history), *_sweep_gallery(run, best_at, "best")]


def _search_best_counts(document: Mapping[str, Any], best: int) -> str:
    """The best design's stable approaches per object (search.json ``designs``), if recorded."""
    designs, objects = document.get("designs"), document.get("objects")
    if not designs or not objects or best < 0:
        return ""
    stable = designs[best]["stable"]
    return ("<h3>Stable approaches per object</h3>\n"
            + _table(("object", "stable throughout"), list(zip(objects, stable, strict=True)),
                     table_id="best-per-object"))


def _sweep_inputs(summary: Mapping[str, Any]) -> _Section:
    inputs, timing = dict(summary["inputs"]), dict(summary.get("run", {}))
    if isinstance(summary.get("runs"), list):  # a resumed sweep: every call that computed it
        timing["calls"] = len(summary["runs"])
        timing["seconds computing, all calls"] = summary.get("computed_seconds")
    hand = inputs.pop("hand", {})
    space = inputs.pop("design_space", {})
    grid = inputs.pop("grid", {})
    objects = inputs.pop("objects", [])
    body = (_pairs([("command", "not recorded by the sweep"),
                    ("hand", hand.get("source")),
                    ("hand fingerprint", _digest(hand.get("fingerprint")))],
                   table_id="inputs")
            + "<h3>Design space</h3>\n" + _para(str(space.get("source", "")))
            + _table(("parameter", "kind", "entries", "min", "max", "scale", "grid"),
                     [(p["name"], p["kind"], json.dumps(p.get("entries")), p.get("min"),
                       p.get("max"), p.get("scale"), json.dumps(grid.get(p["name"])))
                      for p in space.get("parameters", [])], table_id="design-space")
            + "<h3>Objects</h3>\n"
            + _table(("object", "sha256", "unit", "μ"),
                     [(o.get("source"), _digest(o.get("sha256")), o.get("unit"),
                       o.get("mu")) for o in objects], table_id="objects")
            + "<h3>Settings</h3>\n" + _pairs(_flatten(inputs), table_id="settings")
            + "<h3>Run</h3>\n" + _pairs(_flatten(timing), table_id="timing"))
    return _Section("What was run", body)


def _outcome_key(row: Mapping[str, str]) -> tuple[int, int, float]:
    """Sort key, best first: stable throughout, then the final verdict, then max unbalanced."""
    unbalanced = float(row["max_unbalanced"]) if row.get("max_unbalanced") else float("inf")
    return (0 if row["stable_throughout"] == "1" else 1,
            _VERDICT_RANK.get(row["verdict"], len(_VERDICT_RANK)), unbalanced)


def _split_best_worst(items: Sequence[Any], key: Callable[[Any], Any]) -> tuple[list[Any],
                                                                                 list[Any]]:
    ordered = sorted(items, key=key)
    best = ordered[:GALLERY_SIZE]
    worst = ordered[len(best):][::-1][:GALLERY_SIZE]
    return best, worst


def _sweep_gallery(run: Path, optimum: int, which: str = "optimum") -> list[_Section]:
    """Best and worst grasps of design ``optimum`` (``which``: what it is to the run)."""
    if not (run / "results.csv").is_file():
        return [_Section("Best and worst grasps",
                         _para("results.csv is not in the run folder."))]
    rows = [r for r in _read_csv(run / "results.csv") if int(r["design"]) == optimum]
    best, worst = _split_best_worst(rows, _outcome_key)
    columns = ("object", "approach", "verdict", "stable_throughout", "slipped", "events",
               "contacts", "max_unbalanced", "final_residual", "error")
    def entry(row: Mapping[str, str]) -> tuple[str, Mapping[str, str]]:
        shown = {k: f"{float(row[k]):.6g}" if row.get(k) else "" for k in columns[7:9]}
        return f"design {row['design']}, grasp {row['grasp']}", {**row, **shown}

    groups = [("best", [entry(r) for r in best]), ("worst", [entry(r) for r in worst])]
    intro = _para(f"Approaches of the {which} design (design {optimum}) from results.csv, "
                  "best first: stable throughout the closing, then by final verdict "
                  "(stable, unbalanced, slip, indeterminate, open/missed, error), then by the "
                  "largest residual wrench during the closing; worst first in the second "
                  "table. max_unbalanced and final_residual are residual wrench norms [N].")
    return [_gallery(groups, columns, intro), _sweep_closings(rows, which)]


def _events(row: Mapping[str, str]) -> int:
    return int(row["events"] or 0)


def _sweep_closings(rows: Sequence[Mapping[str, str]], which: str) -> _Section:
    """Closing snapshots of two of a design's grasps (``rows``: its results.csv rows).

    The best: the stable-throughout grasp with the most contact events (the closing that shows
    the most adaptation; ties go to the gallery's order), else the gallery's best. The worst:
    the gallery's worst grasp whose closing had a contact event and no error.
    """
    ordered = sorted(rows, key=_outcome_key)
    stable = [r for r in ordered if r["stable_throughout"] == "1"]
    shown = [max(stable, key=_events)] if stable else ordered[:1]
    touched = [r for r in ordered[::-1] if _events(r) > 0 and r["verdict"] != "error"
               and r not in shown]
    chosen = [("best", r) for r in shown] + [("worst", r) for r in touched[:1]]
    grasps = tuple(GalleryGrasp(key=f"closing of design {r['design']}, grasp {r['grasp']}",
                                object=r["object"], approach=r["approach"],
                                group="best" if group == "best" else "worst")
                   for group, r in chosen)
    body = _para(f"The underactuated closing of one of the {which} design's best grasps (stable "
                 "throughout, with the most contact events) and of its worst grasp that touched "
                 "the object, re-run from the recorded inputs: one panel per "
                 "contact event (a link stops where it touches; the links distal to it keep "
                 "closing), then the posture at full force, with the contacts and their "
                 "normals.")
    for index, (group, row) in enumerate(chosen):
        body += (f"<h3>{escape(group.capitalize())} grasp: {escape(row['object'])}, approach "
                 f"{escape(row['approach'])} ({escape(row['verdict'])})</h3>\n"
                 f"<p>{_picture_slot(index).text}</p>\n")
    if not chosen:
        body += _para(f"No approach of the {which} design touched the object.")
    return _Section("Closing sequences", body, grasps=grasps)


def _gallery(groups: Sequence[tuple[str, Sequence[tuple[str, Mapping[str, str]]]]],
             columns: Sequence[str], intro: str) -> _Section:
    grasps = tuple(GalleryGrasp(key=key, object=row.get("object", ""),
                                approach=row.get("approach", row.get("grasp", "")),
                                group="best" if group == "best" else "worst")
                   for group, items in groups for key, row in items)
    body, index = intro, 0
    for group, items in groups:
        rows = []
        for _, row in items:
            rows.append([*(row.get(c, "") for c in columns), _picture_slot(index)])
            index += 1
        body += (f"<h3>{escape(group.capitalize())} grasps</h3>\n"
                 + _table((*columns, "picture"), rows, table_id=f"{group}-grasps"))
    return _Section("Best and worst grasps", body, grasps=grasps)


# -- optimise runs ---------------------------------------------------------------------------------

def _pool_provenance(run: Path) -> tuple[Mapping[str, Any] | None, str]:
    if not (run / "pool.json").is_file():
        return None, _para("The pool is not in the run folder (it was given with --pool).")
    pool = _read_json(run / "pool.json")
    rows = _flatten(pool.get("provenance", {}), "provenance.")
    grasps = pool.get("grasps", [])
    rows += [("grasps", len(grasps)),
             ("of which transposes", sum(1 for g in grasps if "transpose_of" in g))]
    return pool, "<h3>Pool (pool.json)</h3>\n" + _pairs(rows, table_id="pool")


def _gripper_sections(run: Path) -> list[_Section]:
    pool, pool_html = _pool_provenance(run)
    command = (pool or {}).get("provenance", {}).get("command", "not recorded")
    log = _read_lines_json(run / "solver.log") if (run / "solver.log").is_file() else []
    inputs = (_pairs([("command", command)], table_id="inputs") + pool_html
              + "<h3>Solves (solver.log)</h3>\n"
              + _table(("solve", "status", "objective [N²·m²]", "seconds", "grasps"),
                       [(e.get("solve"), e.get("status"), e.get("objective_N2m2"),
                         e.get("seconds"), e.get("grasps")) for e in log], table_id="solves"))
    summary = _read_json(run / "summary.json")
    table = _read_csv(run / "table1.csv")
    rows = [[*row.values(), summary.get(row["design"], {}).get("median_unbalanced_N_mm")]
            for row in table]
    headers = [*(table[0] if table else ["design"]), "median unbalanced [N·mm]"]
    headline = (_para("One finger; l in mm, k in N·mm/rad, r and d in mm (table1.csv, "
                      "median from summary.json).") + _table(headers, rows, table_id="table1"))
    return [_Section("What was run", inputs), _Section("Table 1", headline),
            *_unbalanced_sections(run, pool)]


def _hand_sections(run: Path) -> list[_Section]:
    design = _read_json(run / "design.json")
    pool, pool_html = _pool_provenance(run)
    models = sorted(p.name for p in run.glob("*_optimised.xml"))
    inputs = (_pairs([("command", "not recorded (underact optimize HAND.xml --pool POOL "
                                  "--design DESIGN.toml)"),
                      ("optimised hands", ", ".join(models) or None)], table_id="inputs")
              + pool_html)
    headline = (_pairs([(k, v) for k, v in design.items() if k != "parameters_SI"],
                       table_id="solve")
                + "<h3>Optimised parameters (SI: m for moment arms, N·m/rad for stiffness)</h3>\n"
                + _table(("parameter", "value"), list(design["parameters_SI"].items()),
                         table_id="design"))
    return [_Section("What was run", inputs), _Section("Optimised design", headline),
            *_unbalanced_sections(run, pool)]


def _unbalanced_sections(run: Path, pool: Mapping[str, Any] | None) -> list[_Section]:
    """fig6, per-object medians (with a pool) and the gallery, from unbalanced.csv."""
    torques = _read_csv(run / "unbalanced.csv")
    designs = [c for c in (torques[0] if torques else {}) if c != "grasp"]
    owner = {g["id"]: g["object"]["name"] for g in (pool or {}).get("grasps", [])}
    figure = _figure(run, "fig6.png", "Fig. 6", "Fig. 6 (fig6.png): unbalanced joint torque "
                     "per grasp, sorted by the first design's (the values of unbalanced.csv).")
    if pool is None:
        per_object = _para("Per-object counts need the pool (pool.json) in the run folder.")
    else:
        per_object = _pool_objects(pool, torques, designs, owner)
    last = designs[-1] if designs else ""
    best, worst = _split_best_worst(torques, lambda r: float(r[last]))
    groups = [(name, [(r["grasp"], {**r, "object": owner.get(r["grasp"], "")}) for r in rows])
              for name, rows in (("best", best), ("worst", worst))]
    intro = _para(f"Grasps with the smallest and largest unbalanced torque of {last} "
                  "(unbalanced.csv).")
    return [figure, _Section("Per object", per_object),
            _gallery(groups, ("grasp", "object", *designs), intro)]


def _pool_objects(pool: Mapping[str, Any], torques: Sequence[Mapping[str, str]],
                  designs: Sequence[str], owner: Mapping[str, str]) -> str:
    rows = []
    for name, ref in pool.get("objects", {}).items():
        grasps = [g for g in pool["grasps"] if g["object"]["name"] == name]
        values = {d: [float(r[d]) for r in torques if owner.get(r["grasp"]) == name]
                  for d in designs}
        rows.append([name, ref.get("source"), _digest(ref.get("sha256")), ref.get("mu"),
                     sum(1 for g in grasps if "transpose_of" not in g),
                     sum(1 for g in grasps if "transpose_of" in g),
                     *(statistics.median(values[d]) if values[d] else None for d in designs)])
    headers = ("object", "source", "sha256", "μ", "grasps", "transposes",
               *(f"median {d}" for d in designs))
    return (_para("Grasps per object in the pool and their median unbalanced torque per "
                  "design.") + _table(headers, rows, table_id="objects"))


_SECTION_BUILDERS: dict[RunKind, Callable[[Path], list[_Section]]] = {
    "optimize-gripper": _gripper_sections,
    "optimize-hand": _hand_sections,
    "sweep": _sweep_sections,
    "search": _search_sections,
}
