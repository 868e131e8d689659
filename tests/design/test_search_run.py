"""The sweep's evaluation as a search objective: rows as a sweep's, stored, resumed.

Independent references: a one-point sweep (``run_sweep``) at each design the search evaluated,
scored by hand here; an uninterrupted search for the interrupted ones.
"""

from __future__ import annotations

import sqlite3
from contextlib import closing
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from underact.design.executors import open_executor
from underact.design.search_run import open_search_store, run_search, search_space
from underact.design.sweep import GridAxis, SweepSpec
from underact.design.sweep_builtin import builtin_sweep, sdm_design_space
from underact.design.sweep_run import open_sweep_store, run_sweep, spec_pool
from underact.exceptions import InputError

METHOD, SEED, BUDGET = "nelder-mead", 0, 5
APPROACHES = 4


@pytest.fixture(scope="module")
def spec() -> SweepSpec:
    """Two objects × 4 approaches, in blocks of 3 (so a design is 4 tasks, two of them short)."""
    spec = builtin_sweep("sdm", grid="torque_ratio=0.2;1.0,stiffness_ratio=0.1;1.0",
                         approaches_per_object=APPROACHES, objects=("glass", "mug"))
    return replace(spec, block=3)


def _search(spec: SweepSpec, path: Path, *, resume: bool = False, **hooks: Any) -> Any:
    pool = spec_pool(spec)
    with open_search_store(spec, path, method=METHOD, seed=SEED, max_evaluations=BUDGET,
                           resume=resume) as store, open_executor(workers=1) as executor:
        run = run_search(spec, store, pool, executor=executor, method=METHOD, seed=SEED,
                         max_evaluations=BUDGET, **hooks)
        return run, list(store.iter_rows())


@pytest.fixture(scope="module")
def reference(spec: SweepSpec, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """An uninterrupted search: (SearchRun, its rows)."""
    return _search(spec, tmp_path_factory.mktemp("search") / "results.sqlite")


def test_the_space_is_the_grid_parameters_box(spec: SweepSpec) -> None:
    space = search_space(spec)
    bounds = {p.name: (p.low, p.high) for p in sdm_design_space().parameters}
    assert space.names == tuple(bounds)
    assert space.lower.tolist() == [b[0] for b in bounds.values()]
    assert space.upper.tolist() == [b[1] for b in bounds.values()]


def test_each_design_has_the_rows_and_score_of_a_sweep_at_its_values(
        spec: SweepSpec, reference: Any, tmp_path: Path) -> None:
    run, rows = reference
    history = run.result.history_designs
    assert len(history) == run.result.evaluations == len(run.scores) >= 3
    assert len(rows) == len(history) * 2 * APPROACHES
    pool = spec_pool(spec)
    for k, design in enumerate(history):
        one = replace(spec, grid=tuple(GridAxis(a.name, (float(v),))
                                       for a, v in zip(spec.grid, design, strict=True)))
        with open_sweep_store(one, tmp_path / f"sweep{k}.sqlite", resume=False) as store, \
                open_executor(workers=1) as executor:
            run_sweep(one, store, executor=executor, pool=pool)
            swept = list(store.iter_rows())
        mine = [r for r in rows if r[0] == k]
        assert [r[1:] for r in mine] == [r[1:] for r in swept]  # all but the design key
        stable_column = 2 + len(spec.grid) + 3  # design, grasp, values, object, approach, verdict
        per_object = [sum(r[stable_column] for r in swept if r[1] // APPROACHES == o)
                      for o in range(2)]
        assert run.scores[k].stable == tuple(per_object)
        assert run.result.history_values[k] == pytest.approx(
            (per_object[0] / APPROACHES + per_object[1] / APPROACHES) / 2, abs=0)
        assert run.scores[k].values == tuple(float(v) for v in design)
        assert run.scores[k].errors == 0
    assert run.computed == len(rows)


def test_a_search_resumed_after_an_interruption_replays_and_computes_only_the_rest(
        spec: SweepSpec, reference: Any, tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"

    def stop_after_two(scores: list[Any]) -> None:
        if len(scores) >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _search(spec, path, on_batch=stop_after_two)
    with closing(sqlite3.connect(path)) as conn, conn:  # and a design stored only in part
        stored = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
        last = conn.execute("SELECT MAX(design) FROM results").fetchone()[0]
        conn.execute("DELETE FROM results WHERE design = ? AND grasp >= ?", (last, APPROACHES))
        kept = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    assert 0 < kept < stored < len(reference[1])
    with pytest.raises(InputError, match="already exists"):
        _search(spec, path)
    read_back: list[int] = []
    run, rows = _search(spec, path, resume=True, progress=read_back.append)
    assert rows == reference[1]
    assert run.computed == len(rows) - kept
    assert sum(read_back) == len(rows)  # every evaluation counted once, computed or read
    assert run.result.to_dict() == reference[0].result.to_dict()
    assert run.scores == reference[0].scores


def _edited_search(spec: SweepSpec, path: Path, *statements: str) -> None:
    """A finished search at ``path``, then its store edited with ``statements`` (SQL)."""
    _search(spec, path)
    with closing(sqlite3.connect(path)) as conn, conn:
        for statement in statements:
            conn.execute(statement)


def test_a_store_of_other_designs_is_refused_not_reused(spec: SweepSpec, tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    _edited_search(spec, path, "UPDATE results SET torque_ratio = 0.25 WHERE design = 1")
    with pytest.raises(InputError, match=r"evaluation 1 is stored for design .*0\.25"):
        _search(spec, path, resume=True)
    for changed in ({"max_evaluations": BUDGET + 1}, {"method": "gradient"}):
        settings = {"method": METHOD, "seed": SEED, "max_evaluations": BUDGET, **changed}
        with pytest.raises(InputError, match=f"search.{next(iter(changed))}"):
            open_search_store(spec, path, resume=True, **settings)  # type: ignore[arg-type]


def test_the_seed_is_part_of_an_annealing_run_only(spec: SweepSpec, tmp_path: Path) -> None:
    """Nelder–Mead draws no random numbers: another seed resumes the same run; anneal's not."""
    for method, budget in (("nelder-mead", BUDGET), ("anneal", 3)):
        path = tmp_path / f"{method}.sqlite"
        with open_search_store(spec, path, method=method, seed=SEED, max_evaluations=budget,
                               resume=False):
            pass
        if method == "anneal":
            with pytest.raises(InputError, match="search.seed"):
                open_search_store(spec, path, method=method, seed=SEED + 1,
                                  max_evaluations=budget, resume=True)
        else:
            with open_search_store(spec, path, method=method, seed=SEED + 1,
                                   max_evaluations=budget, resume=True) as store:
                assert store.inputs["search"]["seed"] is None


def test_errors_are_counted_and_not_stable(spec: SweepSpec, reference: Any,
                                           tmp_path: Path) -> None:
    """Stored rows of the first design, two of them turned into analysis errors, read back."""
    _, rows = reference
    path = tmp_path / "results.sqlite"
    _edited_search(spec, path, "UPDATE results SET verdict = 'error', stable_throughout = 0, "
                   "error = 'x' WHERE design = 0 AND grasp IN (0, 5)",
                   "DELETE FROM results WHERE design > 0")
    again, _ = _search(spec, path, resume=True)
    first = again.scores[0]
    assert first.errors == 2 and again.errors == 2
    stable_column = 2 + len(spec.grid) + 3
    expected = [sum(r[stable_column] for r in rows
                    if r[0] == 0 and r[1] // APPROACHES == o and r[1] not in (0, 5))
                for o in range(2)]
    assert first.stable == tuple(expected)
    assert again.to_dict()["errors"] == 2
    assert np.isclose(first.score, np.mean(np.array(expected) / APPROACHES))


def test_each_blocks_first_touches_are_computed_once_per_search(
        spec: SweepSpec, reference: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import underact.design.search_run as search_run

    blocks: list[tuple[int, tuple[int, ...]]] = []
    original = search_run.block_touches

    def counted(task: Any) -> Any:
        blocks.append((task.obj, task.approaches))
        return original(task)

    monkeypatch.setattr(search_run, "block_touches", counted)
    run, rows = _search(spec, tmp_path / "results.sqlite")
    assert sorted(blocks) == [(o, b) for o in range(2) for b in ((0, 1, 2), (3,))]
    assert run.result.evaluations == reference[0].result.evaluations >= 3
    assert rows == reference[1]


@pytest.mark.parametrize("change", [{"max_evaluations": BUDGET + 3}, {"method": "anneal"},
                                    {"options": {"initial_step": 0.1}}])
def test_a_search_run_on_a_store_of_another_search_is_refused(
        spec: SweepSpec, tmp_path: Path, change: dict[str, Any]) -> None:
    """Before, the store recorded one search and then held another's designs."""
    settings: dict[str, Any] = {"method": METHOD, "seed": SEED, "max_evaluations": BUDGET}
    with open_search_store(spec, tmp_path / "s.sqlite", resume=False, **settings) as store, \
            open_executor(workers=1) as executor:
        with pytest.raises(InputError, match="records another search"):
            run_search(spec, store, spec_pool(spec), executor=executor, **(settings | change))
        assert list(store.iter_rows()) == []
