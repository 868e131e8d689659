"""The box search: known maximisers, budgets, caching, determinism and bad inputs.

Test functions, in normalised coordinates u = (x − lower) / (upper − lower) of the paper's §4.1
box (torque ratio 0.2–1.0, stiffness ratio 0.1–1.0):

* smooth: f(x) = 0.95 − 4 ‖u(x) − u(p)‖², a concave isotropic quadratic with peak p. Its
  maximiser over the box is the projection clip(p, lower, upper) (separable, so the box
  constraint acts per coordinate): the peak itself when inside, an edge or corner point when
  outside;
* staircase: floor(10 f) / 10, piecewise constant like a count of stable grasps. Its maximum over
  the box is floor(10 f(proj)) / 10 (floor is monotone) and its maximisers are the whole top
  plateau, so the tolerance is on the value: the best value must equal that maximum exactly.
  For the interior peak the top plateau is the disc ‖u − u(p)‖ ≤ √(0.05)/2 ≈ 0.112.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pytest

from underact.design.search import SearchResult, SearchSpace, StopReason, search
from underact.exceptions import InputError, ProblemDefinitionError

SPACE = SearchSpace(("torque_ratio", "stiffness_ratio"), np.array([0.2, 0.1]),
                    np.array([1.0, 1.0]))
PEAKS = {"interior": (0.6, 0.3), "edge": (1.1, 0.5), "corner": (1.1, 0.0)}
METHODS = ("anneal", "nelder-mead", "gradient")
# budget, and tolerance on max |u_best − u_proj| for the smooth functions (normalised units)
BUDGET = {"anneal": 150, "nelder-mead": 120, "gradient": 60}
SMOOTH_TOLERANCE = {"anneal": 0.03, "nelder-mead": 0.005, "gradient": 0.01}
PLATEAU_RADIUS = np.sqrt(0.05) / 2

Function = Callable[[np.ndarray], np.ndarray]


def smooth(peak: tuple[float, float]) -> Function:
    centre = np.asarray(peak)

    def f(designs: np.ndarray) -> np.ndarray:
        return 0.95 - 4 * np.sum(((designs - centre) / SPACE.span) ** 2, axis=1)

    return f


def staircase(peak: tuple[float, float]) -> Function:
    f = smooth(peak)
    return lambda designs: np.floor(10 * f(designs)) / 10


class Counting:
    """Wraps an objective and records every batch it receives."""

    def __init__(self, f: Function) -> None:
        self.f, self.batches = f, []

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        self.batches.append(np.array(designs))
        return self.f(designs)

    @property
    def rows(self) -> np.ndarray:
        return np.vstack(self.batches)


def unit(x: np.ndarray) -> np.ndarray:
    return (np.asarray(x) - SPACE.lower) / SPACE.span


def projection(peak: tuple[float, float]) -> np.ndarray:
    return np.clip(np.asarray(peak), SPACE.lower, SPACE.upper)


def seeds(method: str) -> list[int]:
    return [0, 1, 2, 3, 4] if method == "anneal" else [0]  # only anneal draws random numbers


def run(method: str, f: Function, **kwargs: object) -> SearchResult:
    kwargs.setdefault("seed", 0)
    kwargs.setdefault("max_evaluations", BUDGET[method])
    return search(f, SPACE, method=method, **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("where", list(PEAKS))
@pytest.mark.parametrize("start", [None, (0.2, 1.0)], ids=["centre", "corner-start"])
def test_smooth_maximiser(method: str, where: str, start: tuple[float, float] | None) -> None:
    peak = PEAKS[where]
    for seed in seeds(method):
        result = run(method, smooth(peak), seed=seed,
                     start=None if start is None else np.array(start))
        error = np.max(np.abs(unit(result.best_design) - unit(projection(peak))))
        assert error <= SMOOTH_TOLERANCE[method], (seed, error, result.summary())
        assert result.evaluations <= BUDGET[method]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("where", list(PEAKS))
@pytest.mark.parametrize("start", [None, (0.2, 1.0)], ids=["centre", "corner-start"])
def test_staircase_maximiser(method: str, where: str, start: tuple[float, float] | None) -> None:
    peak = PEAKS[where]
    proj = projection(peak)
    top = float(np.floor(10 * smooth(peak)(proj[None]))[0] / 10)
    for seed in seeds(method):
        result = run(method, staircase(peak), seed=seed,
                     start=None if start is None else np.array(start))
        assert result.best_value == top, (seed, result.summary())
        if where == "interior":
            distance = np.linalg.norm(unit(result.best_design) - unit(proj))
            assert distance <= PLATEAU_RADIUS


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_history(method: str) -> None:
    f = staircase(PEAKS["interior"])
    first, second = run(method, f, seed=7), run(method, f, seed=7)
    np.testing.assert_array_equal(first.history_designs, second.history_designs)
    np.testing.assert_array_equal(first.history_values, second.history_values)
    assert (first.iterations, first.stop_reason) == (second.iterations, second.stop_reason)


def test_anneal_seed_changes_the_history() -> None:
    f = smooth(PEAKS["interior"])
    first, second = run("anneal", f, seed=1), run("anneal", f, seed=2)
    assert not np.array_equal(first.history_designs, second.history_designs)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("budget", [5, 9, 16])
def test_budget_never_exceeded(method: str, budget: int) -> None:
    objective = Counting(smooth(PEAKS["interior"]))
    result = run(method, objective, max_evaluations=budget)
    assert len(objective.rows) == result.evaluations <= budget
    assert result.batches == len(objective.batches)
    if result.stop_reason is StopReason.MAX_EVALUATIONS:  # the next batch did not fit
        assert budget - result.evaluations < 2 * SPACE.dimension


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("where", list(PEAKS))
def test_cache_and_bounds(method: str, where: str) -> None:
    objective = Counting(staircase(PEAKS[where]))
    result = run(method, objective, batch_size=3) if method == "anneal" else run(
        method, objective)
    rows = objective.rows
    assert len({tuple(row) for row in rows}) == len(rows)  # no design evaluated twice
    np.testing.assert_array_equal(rows, result.history_designs)
    np.testing.assert_array_equal(result.history_values, objective.f(rows))
    assert np.all(rows >= SPACE.lower) and np.all(rows <= SPACE.upper)
    assert result.best_value == np.max(result.history_values)
    np.testing.assert_array_equal(result.best_design,
                                  rows[int(np.argmax(result.history_values))])


@pytest.mark.parametrize("method", METHODS)
def test_start_is_evaluated_first_and_exactly(method: str) -> None:
    start = np.array([0.3, 0.7])
    result = run(method, smooth(PEAKS["interior"]), start=start)
    np.testing.assert_array_equal(result.history_designs[0], start)


def test_gradient_batches_central_differences_relative_to_the_box() -> None:
    objective = Counting(smooth(PEAKS["interior"]))
    start = np.array([0.4, 0.6])
    run("gradient", objective, start=start, relative_step=0.1)
    stencil = objective.batches[1]
    assert stencil.shape == (4, 2)  # 2d designs in one batch
    step = 0.1 * SPACE.span
    expected = np.array([start + [step[0], 0], start + [0, step[1]],
                         start - [step[0], 0], start - [0, step[1]]])
    np.testing.assert_allclose(stencil, expected, rtol=0, atol=1e-12)


def test_nelder_mead_batches_the_initial_simplex() -> None:
    objective = Counting(smooth(PEAKS["interior"]))
    run("nelder-mead", objective)
    assert len(objective.batches[0]) == 3


def test_anneal_batches() -> None:
    objective = Counting(smooth(PEAKS["interior"]))
    result = run("anneal", objective, batch_size=4, max_evaluations=41)
    assert [len(b) for b in objective.batches] == [1] + [4] * 10
    assert result.evaluations == 41 and result.stop_reason is StopReason.MAX_EVALUATIONS


@pytest.mark.parametrize("method", ["nelder-mead", "gradient"])
def test_flat_objective_converges(method: str) -> None:
    result = run(method, lambda d: np.full(len(d), 0.5))
    assert result.stop_reason is StopReason.CONVERGED
    if method == "gradient":
        assert result.evaluations == 5 and result.iterations == 1


def test_result_reporting() -> None:
    result = run("gradient", smooth(PEAKS["interior"]))
    assert "torque_ratio" in result.summary() and "stiffness_ratio" in result.summary()
    document = json.loads(json.dumps(result.to_dict()))
    assert document["evaluations"] == result.evaluations
    assert document["stop_reason"] == result.stop_reason.value


@pytest.mark.parametrize(("names", "lower", "upper", "match"), [
    (("a", "b"), [0.0, 0.0], [1.0, np.inf], "'b'"),
    (("a", "b"), [0.0, np.nan], [1.0, 1.0], "'b'"),
    (("a", "b"), [0.0, 1.0], [1.0, 1.0], "'b'"),
    (("a", "b"), [2.0, 0.0], [1.0, 1.0], "'a'"),
    (("a", "a"), [0.0, 0.0], [1.0, 1.0], "unique"),
    (("a", "b"), [0.0], [1.0, 1.0], "lower"),
    ((), [], [], "names"),
])
def test_bad_space(names: tuple[str, ...], lower: list[float], upper: list[float],
                   match: str) -> None:
    with pytest.raises(ProblemDefinitionError, match=match):
        SearchSpace(names, np.array(lower), np.array(upper))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"method": "simplex"}, "method"),
    ({"method": "anneal", "stepsize": 0.1}, "stepsize"),
    ({"method": "gradient", "relative_step": 0.7}, "relative_step"),
    ({"method": "anneal", "batch_size": 0}, "batch_size"),
    ({"method": "nelder-mead", "max_evaluations": 2}, "max_evaluations"),
    ({"method": "gradient", "max_evaluations": 4}, "max_evaluations"),
    ({"method": "anneal", "start": np.array([0.1, 0.5])}, "'torque_ratio'"),
    ({"method": "anneal", "start": np.array([0.5])}, "start"),
])
def test_bad_search_input(kwargs: dict[str, object], match: str) -> None:
    arguments: dict[str, object] = {"seed": 0, "max_evaluations": 20, **kwargs}
    with pytest.raises(InputError, match=match):
        search(smooth(PEAKS["interior"]), SPACE, **arguments)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("bad", "match"), [
    (lambda d: np.full(len(d), np.nan), "not finite"),
    (lambda d: np.zeros((len(d), 1)), "shape"),
    (lambda d: np.zeros(len(d) + 1), "shape"),
    (lambda d: None, "shape|floats"),
    (lambda d: ["x"] * len(d), "floats"),
], ids=["nan", "column", "long", "none", "strings"])
def test_bad_objective(method: str, bad: Function, match: str) -> None:
    with pytest.raises(ProblemDefinitionError, match=match):
        run(method, bad)


def test_nan_error_names_the_design() -> None:
    def objective(designs: np.ndarray) -> np.ndarray:
        values = smooth(PEAKS["interior"])(designs)
        values[designs[:, 0] > 0.65] = np.nan
        return values

    with pytest.raises(ProblemDefinitionError, match="torque_ratio"):
        run("nelder-mead", objective)


def test_objective_cannot_corrupt_the_history() -> None:
    def objective(designs: np.ndarray) -> np.ndarray:
        with pytest.raises(ValueError, match="read-only"):
            designs[0, 0] = 99.0
        return smooth(PEAKS["interior"])(designs)

    result = run("gradient", objective)
    assert np.all(result.history_designs <= SPACE.upper)
