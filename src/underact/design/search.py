r"""Continuous design search over a box: simulated annealing, Nelder–Mead, projected gradient.

The objective (paper §4.1) is expensive — a closing simulation and an analysis per approach of a
pool, seconds per design — and piecewise constant in the design (it counts stable grasps). So:

* the objective takes a **batch** ``(n, d)`` of designs and returns ``(n,)`` scores to
  **maximise**, so that a caller can evaluate a batch in parallel;
* every design is evaluated at most once: values are cached on the exact float tuple of the
  design, and a cached design costs no evaluation;
* ``max_evaluations`` bounds the number of distinct designs evaluated, and is never exceeded (a
  batch that would exceed it is not started);
* every method works in the normalised box :math:`u ∈ [0, 1]^d`,
  :math:`x = x_{lo} + u (x_{hi} − x_{lo})`, and projects (clips) every design onto the box, so
  all evaluated designs lie inside it;
* everything is deterministic for a given seed.

Methods (their options are passed as keyword arguments to :func:`search`):

``anneal`` (:class:`AnnealSettings`)
    Simulated annealing from the start design. Proposal: the current design plus a normal step
    with per-coordinate standard deviation σ (normalised units), clipped to the box. Schedule:
    σ and the temperature T decay geometrically with the fraction φ of the budget spent,
    :math:`σ = σ_0 (σ_1/σ_0)^φ`, :math:`T = T_0 (T_1/T_0)^φ`. Acceptance (Metropolis, for a
    maximum): a proposal with value change Δ is accepted when Δ ≥ 0, else with probability
    :math:`e^{Δ/T}`. With ``batch_size`` b > 1, b proposals are evaluated in one batch and the
    best of them (first on ties) is the Metropolis candidate. Runs until the budget is spent.
``nelder-mead`` (:class:`NelderMeadSettings`)
    ``scipy.optimize.minimize(method="Nelder-Mead", bounds=[(0, 1)]*d)`` on −objective, from an
    axis-aligned initial simplex of edge ``initial_step`` (evaluated in one batch); converged
    when the simplex is within ``xatol`` and its values within ``fatol``. It is then restarted
    from the best design with a fresh simplex, up to ``restarts`` times, while that improves
    the best value (a collapsed simplex on a plateau is the usual failure on step objectives).
``gradient`` (:class:`GradientSettings`)
    Projected gradient ascent. Per iteration, central differences with step h = ``relative_step``
    of each range are evaluated in one batch of 2d designs (a stencil point beyond the box is
    clipped and the difference divided by the actual spacing). Components pushing out of the box
    at an active bound are zeroed; the direction is that gradient scaled to unit ∞-norm. A
    backtracking line search halves the step α (∞-norm, normalised units) from
    min(2 α_prev, ``max_step``) until the sufficient-increase condition
    :math:`f(u_{new}) ≥ f(u) + c\, g·(u_{new} − u)` holds. Converged when the projected
    gradient is zero (a plateau, or a corner with the gradient pointing out) or α falls below
    ``min_step``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from scipy.optimize import minimize

from underact.exceptions import InputError, ProblemDefinitionError, format_choices
from underact.typed import FloatArray

__all__ = [
    "AnnealSettings",
    "GradientSettings",
    "NelderMeadSettings",
    "Objective",
    "SearchMethod",
    "SearchResult",
    "SearchSpace",
    "StopReason",
    "check_search",
    "search",
]

SearchMethod = Literal["anneal", "nelder-mead", "gradient"]
Objective = Callable[[FloatArray], Any]
"""``objective(designs)``: (n, d) float designs → (n,) float scores to maximise."""


class StopReason(StrEnum):
    """Why a search stopped."""

    MAX_EVALUATIONS = "max_evaluations"  # the budget of distinct designs is spent
    CONVERGED = "converged"  # the method's own convergence test passed
    MAX_ITERATIONS = "max_iterations"  # safety cap: iterations that proposed only cached designs


@dataclass(frozen=True, slots=True)
class SearchSpace:
    """A box of continuous design parameters.

    Attributes
    ----------
    names
        (d,) unique parameter names, e.g. ``("torque_ratio", "stiffness_ratio")``.
    lower, upper
        (d,) float, finite, ``lower < upper``; in the parameters' own units. Stored read-only.
    """

    names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ProblemDefinitionError(f"names must be non-empty strings, got {names!r}")
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ProblemDefinitionError(f"parameter names must be unique: {duplicated} repeat")
        bounds = [_bound_array(getattr(self, side), side, names) for side in ("lower", "upper")]
        for name, low, high in zip(names, *bounds, strict=True):
            if not low < high:
                raise ProblemDefinitionError(
                    f"parameter {name!r}: lower ({low!r}) must be < upper ({high!r})")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "lower", bounds[0])
        object.__setattr__(self, "upper", bounds[1])

    @property
    def dimension(self) -> int:
        """Number of parameters d."""
        return len(self.names)

    @property
    def span(self) -> FloatArray:
        """(d,) float, ``upper − lower``."""
        return np.asarray(self.upper - self.lower, dtype=float)

    def to_unit(self, designs: FloatArray) -> FloatArray:
        """(…, d) designs → normalised coordinates in [0, 1] (clipped)."""
        return np.clip((np.asarray(designs, dtype=float) - self.lower) / self.span, 0.0, 1.0)

    def from_unit(self, unit: FloatArray) -> FloatArray:
        """(…, d) normalised coordinates → designs, clipped so that bounds hold exactly."""
        return np.clip(self.lower + np.asarray(unit, dtype=float) * self.span,
                       self.lower, self.upper)

    def check_design(self, design: Any, field: str) -> FloatArray:
        """Validate one (d,) design inside the box; errors name ``field`` and the parameter."""
        values = np.asarray(design, dtype=float)
        if values.shape != (self.dimension,):
            raise ProblemDefinitionError(
                f"{field} must have shape ({self.dimension},), got {values.shape}")
        for name, value, low, high in zip(self.names, values, self.lower, self.upper,
                                          strict=True):
            if not (np.isfinite(value) and low <= value <= high):
                raise ProblemDefinitionError(
                    f"{field}: parameter {name!r} = {value!r} is outside [{low!r}, {high!r}]")
        return values

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON description."""
        return {"names": list(self.names), "lower": self.lower.tolist(),
                "upper": self.upper.tolist()}


def _bound_array(values: Any, side: str, names: tuple[str, ...]) -> FloatArray:
    array = np.array(values, dtype=float)
    if array.shape != (len(names),):
        raise ProblemDefinitionError(
            f"{side} must have shape ({len(names)},) to match names, got {array.shape}")
    for name, value in zip(names, array, strict=True):
        if not np.isfinite(value):
            raise ProblemDefinitionError(
                f"parameter {name!r}: {side} bound {value!r} is not finite")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, slots=True, kw_only=True)
class AnnealSettings:
    """Options of ``method="anneal"`` (module docstring); scales in normalised units.

    Attributes
    ----------
    initial_temperature, final_temperature
        T_0 > T_1 > 0, in objective units (for a stable fraction: a drop of T_0 is accepted with
        probability 1/e at the start).
    initial_scale, final_scale
        σ_0 ≥ σ_1 > 0, proposal standard deviation as a fraction of each range.
    batch_size
        ≥ 1, proposals evaluated per batch.
    """

    initial_temperature: float = 0.05
    final_temperature: float = 1e-3
    initial_scale: float = 0.25
    final_scale: float = 0.02
    batch_size: int = 1

    def __post_init__(self) -> None:
        _check_positive(self, ("initial_temperature", "final_temperature", "initial_scale",
                               "final_scale"))
        if self.final_temperature > self.initial_temperature:
            raise InputError("final_temperature must be ≤ initial_temperature")
        if self.final_scale > self.initial_scale:
            raise InputError("final_scale must be ≤ initial_scale")
        _check_count(self, "batch_size")


@dataclass(frozen=True, slots=True, kw_only=True)
class NelderMeadSettings:
    """Options of ``method="nelder-mead"`` (module docstring); lengths in normalised units.

    Attributes
    ----------
    initial_step
        (0, 1], edge of the initial simplex as a fraction of each range.
    xatol
        > 0, convergence: simplex size (∞-norm, normalised).
    fatol
        ≥ 0, convergence: spread of the simplex values, objective units.
    restarts
        ≥ 0, restarts from the best design after convergence, while they improve it.
    """

    initial_step: float = 0.25
    xatol: float = 1e-3
    fatol: float = 1e-6
    restarts: int = 2

    def __post_init__(self) -> None:
        _check_positive(self, ("initial_step", "xatol"))
        if self.initial_step > 1:
            raise InputError(f"initial_step must be ≤ 1, got {self.initial_step!r}")
        if not (np.isfinite(self.fatol) and self.fatol >= 0):
            raise InputError(f"fatol must be ≥ 0, got {self.fatol!r}")
        _check_count(self, "restarts", minimum=0)


@dataclass(frozen=True, slots=True, kw_only=True)
class GradientSettings:
    """Options of ``method="gradient"`` (module docstring); lengths in normalised units.

    Attributes
    ----------
    relative_step
        (0, 0.5), finite-difference step h as a fraction of each range.
    initial_step, max_step, min_step
        Line-search steps α (∞-norm): first trial, cap, and convergence threshold;
        0 < min_step ≤ initial_step ≤ max_step ≤ 1.
    sufficient_increase
        c ∈ [0, 1), the Armijo constant.
    """

    relative_step: float = 0.05
    initial_step: float = 0.2
    max_step: float = 0.5
    min_step: float = 5e-3
    sufficient_increase: float = 1e-4

    def __post_init__(self) -> None:
        _check_positive(self, ("relative_step", "initial_step", "max_step", "min_step"))
        if self.relative_step >= 0.5:
            raise InputError(f"relative_step must be < 0.5, got {self.relative_step!r}")
        if not self.min_step <= self.initial_step <= self.max_step <= 1:
            raise InputError("steps must satisfy 0 < min_step ≤ initial_step ≤ max_step ≤ 1, got "
                             f"{self.min_step!r}, {self.initial_step!r}, {self.max_step!r}")
        if not 0 <= self.sufficient_increase < 1:
            raise InputError(
                f"sufficient_increase must be in [0, 1), got {self.sufficient_increase!r}")


_SETTINGS: dict[str, type[AnnealSettings | NelderMeadSettings | GradientSettings]] = {
    "anneal": AnnealSettings, "nelder-mead": NelderMeadSettings, "gradient": GradientSettings}


def _minimum_evaluations(method: str, dimension: int) -> int:
    """The start alone (anneal), the initial simplex, or the start and one stencil (gradient)."""
    return {"anneal": 1, "nelder-mead": dimension + 1}.get(method, 2 * dimension + 1)


def _check_positive(settings: object, fields: tuple[str, ...]) -> None:
    for name in fields:
        value = getattr(settings, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a finite number > 0, got {value!r}")


def _check_count(settings: object, name: str, *, minimum: int = 1) -> None:
    value = getattr(settings, name)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InputError(f"{name} must be an integer ≥ {minimum}, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class SearchResult:
    """Outcome of :func:`search`.

    Attributes
    ----------
    method, seed
        As given.
    space
        The searched box.
    settings
        The method's options, defaults included.
    best_design
        (d,) float, the best evaluated design (first in evaluation order on ties), parameter
        units. All arrays of the result are read-only.
    best_value
        Its objective value.
    history_designs
        (n_eval, d) float, every distinct design evaluated, in evaluation order.
    history_values
        (n_eval,) float, their objective values.
    evaluations
        n_eval, distinct designs evaluated (≤ ``max_evaluations``).
    batches
        Calls of the objective (parallel rounds).
    iterations
        Method iterations: annealing rounds, Nelder–Mead iterations (all restarts), gradient
        iterations (one finite-difference batch each).
    stop_reason
        Why it stopped (:class:`StopReason`).
    """

    method: SearchMethod
    seed: int
    space: SearchSpace
    settings: dict[str, float]
    best_design: FloatArray
    best_value: float
    history_designs: FloatArray
    history_values: FloatArray
    evaluations: int
    batches: int
    iterations: int
    stop_reason: StopReason

    def summary(self) -> str:
        """A short human-readable report."""
        lines = [f"{self.method} search (seed {self.seed}): {self.stop_reason.value} after "
                 f"{self.evaluations} evaluations in {self.batches} batches, "
                 f"{self.iterations} iterations",
                 f"best value {self.best_value:.6g} at"]
        width = max(len(n) for n in self.space.names)
        for name, value, low, high in zip(self.space.names, self.best_design, self.space.lower,
                                          self.space.upper, strict=True):
            lines.append(f"  {name:<{width}} = {value:.6g}  (box [{low:.6g}, {high:.6g}])")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {"method": self.method, "seed": self.seed, "space": self.space.to_dict(),
                "settings": dict(self.settings), "best_design": self.best_design.tolist(),
                "best_value": self.best_value, "history_designs": self.history_designs.tolist(),
                "history_values": self.history_values.tolist(), "evaluations": self.evaluations,
                "batches": self.batches, "iterations": self.iterations,
                "stop_reason": self.stop_reason.value}


class _BudgetExhausted(Exception):
    """Internal: a batch would exceed ``max_evaluations`` (nothing of it was evaluated)."""


class _Evaluator:
    """Caching, budget-keeping, validating front of the objective, in normalised coordinates."""

    def __init__(self, objective: Objective, space: SearchSpace, budget: int,
                 start: FloatArray) -> None:
        self.objective, self.space, self.budget = objective, space, budget
        self.start_unit = space.to_unit(start)
        self.start = start  # evaluated exactly as given, not as a rounded round trip
        self.cache: dict[tuple[float, ...], float] = {}
        self.designs: list[FloatArray] = []
        self.units: list[FloatArray] = []  # the normalised point that produced each design
        self.values: list[float] = []
        self.batches = 0

    @property
    def remaining(self) -> int:
        return self.budget - len(self.values)

    @property
    def best_value(self) -> float:
        return max(self.values)

    def best_unit(self) -> FloatArray:
        return self.units[int(np.argmax(self.values))]

    def __call__(self, unit: FloatArray) -> FloatArray:
        """(n, d) normalised designs → (n,) values; raises _BudgetExhausted before evaluating."""
        units = np.atleast_2d(np.asarray(unit, dtype=float))
        designs = self.space.from_unit(units)
        designs[np.all(units == self.start_unit, axis=1)] = self.start
        keys = [tuple(float(v) for v in row) for row in designs]
        first: dict[tuple[float, ...], int] = {}
        for i, key in enumerate(keys):
            if key not in self.cache:
                first.setdefault(key, i)
        if len(first) > self.remaining:
            raise _BudgetExhausted
        if first:
            rows = list(first.values())
            values = self._call_objective(designs[rows])
            self.batches += 1
            for key, i, value in zip(first, rows, values, strict=True):
                self.cache[key] = value
                self.designs.append(designs[i].copy())
                self.units.append(units[i].copy())
                self.values.append(value)
        return np.array([self.cache[k] for k in keys], dtype=float)

    def _call_objective(self, batch: FloatArray) -> list[float]:
        argument = batch.copy()
        argument.setflags(write=False)
        raw = self.objective(argument)
        try:
            values = np.asarray(raw, dtype=float)
        except (TypeError, ValueError) as err:
            raise ProblemDefinitionError(
                f"objective must return {len(batch)} floats, got {type(raw).__name__}") from err
        if values.shape != (len(batch),):
            raise ProblemDefinitionError(f"objective returned shape {values.shape} for a batch "
                                         f"of {len(batch)} designs; expected ({len(batch)},)")
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            design = dict(zip(self.space.names, batch[bad[0]].tolist(), strict=True))
            raise ProblemDefinitionError(
                f"objective returned {values[bad[0]]!r} (not finite) for design {design}")
        return [float(v) for v in values]


def search(objective: Objective, space: SearchSpace, *, method: SearchMethod, seed: int,
           max_evaluations: int, start: FloatArray | None = None,
           **options: float) -> SearchResult:
    """Maximise an expensive batched objective over ``space`` (module docstring).

    Parameters
    ----------
    objective
        ``objective(designs)``, (n, d) float read-only designs in parameter units → (n,) finite
        float scores to maximise (e.g. a stable fraction in [0, 1]).
    space
        The box searched.
    method
        ``"anneal"``, ``"nelder-mead"`` or ``"gradient"``.
    seed
        Seeds the method's ``numpy.random.Generator`` (used by ``anneal``; the others are
        deterministic). Same inputs and seed → identical history.
    max_evaluations
        Distinct designs evaluated at most (≥ 1 for anneal, d + 1 for Nelder–Mead, 2d + 1 for
        gradient). A batch that does not fit in what is left (a gradient stencil, a restart's
        simplex) is not started: the search stops with ``max_evaluations`` a little early.
    start
        (d,) float, start design inside the box; None: the box centre.
    **options
        The method's settings (:class:`AnnealSettings`, :class:`NelderMeadSettings`,
        :class:`GradientSettings`).

    Raises
    ------
    InputError
        Unknown method or option, bad option value, budget too small.
    ProblemDefinitionError
        ``start`` outside the box or of the wrong shape; the objective returned a wrong shape or
        a non-finite value.
    """
    settings = check_search(method, space.dimension, max_evaluations=max_evaluations,
                            seed=seed, options=options)
    start_design = (space.lower + 0.5 * space.span if start is None
                    else space.check_design(start, "start"))
    evaluate = _Evaluator(objective, space, int(max_evaluations), start_design)
    u0 = evaluate.start_unit
    if isinstance(settings, AnnealSettings):
        iterations, reason = _anneal(evaluate, u0, settings, np.random.default_rng(seed))
    elif isinstance(settings, NelderMeadSettings):
        iterations, reason = _nelder_mead(evaluate, u0, settings)
    else:
        iterations, reason = _gradient(evaluate, u0, settings)
    best = int(np.argmax(evaluate.values))
    history = np.array(evaluate.designs, dtype=float).reshape(-1, space.dimension)
    values = np.array(evaluate.values, dtype=float)
    best_design = history[best].copy()
    for array in (history, values, best_design):
        array.setflags(write=False)
    return SearchResult(method=method, seed=int(seed), space=space,
                        settings=dataclasses.asdict(settings),
                        best_design=best_design, best_value=evaluate.values[best],
                        history_designs=history, history_values=values,
                        evaluations=len(evaluate.values), batches=evaluate.batches,
                        iterations=iterations, stop_reason=reason)


def check_search(method: str, dimension: int, *, max_evaluations: int, seed: int,
                 options: Mapping[str, float] | None = None) -> Any:
    """Check what :func:`search` is asked for, before anything runs; returns the settings.

    Raises
    ------
    InputError
        Unknown method or option, bad option value, a seed < 0, a budget too small for the
        method in ``dimension`` dimensions (the messages name ``max_evaluations``, which is
        ``--evaluations`` on the command line).
    """
    settings = _settings(method, dict(options or {}))
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int | np.integer):
        raise InputError(f"max_evaluations must be an integer, got {max_evaluations!r}")
    minimum = _minimum_evaluations(method, dimension)
    if max_evaluations < minimum:
        raise InputError(f"max_evaluations (--evaluations) must be ≥ {minimum} for {method} in "
                         f"{dimension} dimensions, got {max_evaluations}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed must be an integer ≥ 0, got {seed!r}")
    return settings


def _settings(method: str, options: dict[str, float]) -> Any:
    if method not in _SETTINGS:
        raise InputError(f"method must be one of {format_choices(_SETTINGS)}, got {method!r}")
    cls = _SETTINGS[method]
    valid = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(options) - valid)
    if unknown:
        raise InputError(f"unknown option(s) {unknown} for method {method!r}; valid: "
                         f"{format_choices(valid)}")
    return cls(**options)  # type: ignore[arg-type]


def _anneal(evaluate: _Evaluator, u0: FloatArray, settings: AnnealSettings,
            rng: np.random.Generator) -> tuple[int, StopReason]:
    current, current_value = u0, float(evaluate(u0)[0])
    budget, iterations = evaluate.budget, 0
    cap = 50 * budget  # only reached if proposals keep hitting cached designs
    while evaluate.remaining > 0:
        if iterations >= cap:
            return iterations, StopReason.MAX_ITERATIONS
        spent = 1.0 - evaluate.remaining / budget
        scale = settings.initial_scale * (settings.final_scale / settings.initial_scale) ** spent
        temperature = settings.initial_temperature * (
            settings.final_temperature / settings.initial_temperature) ** spent
        size = min(settings.batch_size, evaluate.remaining)
        proposals = np.clip(current + scale * rng.standard_normal((size, current.size)), 0, 1)
        threshold = rng.random()  # drawn every round, so the stream never depends on the values
        values = evaluate(proposals)
        iterations += 1
        pick = int(np.argmax(values))
        change = float(values[pick]) - current_value
        if change >= 0 or threshold < math.exp(change / temperature):
            current, current_value = proposals[pick], float(values[pick])
    return iterations, StopReason.MAX_EVALUATIONS


def _nelder_mead(evaluate: _Evaluator, u0: FloatArray,
                 settings: NelderMeadSettings) -> tuple[int, StopReason]:
    d = u0.size
    calls: list[None] = []  # one entry per Nelder–Mead iteration, over all restarts
    best = -math.inf
    for _ in range(settings.restarts + 1):
        simplex = np.vstack([u0, u0 + settings.initial_step * np.eye(d)])
        beyond = simplex[1:] > 1
        simplex[1:][beyond] -= 2 * settings.initial_step  # step the other way at the upper side
        simplex = np.clip(simplex, 0.0, 1.0)
        try:
            evaluate(simplex)  # the initial simplex as one batch; scipy then reads the cache
            result = minimize(lambda u: -float(evaluate(u)[0]), u0, method="Nelder-Mead",
                              bounds=[(0.0, 1.0)] * d, callback=lambda *_: calls.append(None),
                              options={"initial_simplex": simplex, "xatol": settings.xatol,
                                       "fatol": settings.fatol, "maxiter": 100 * evaluate.budget,
                                       "maxfev": 100 * evaluate.budget})
        except _BudgetExhausted:
            return len(calls), StopReason.MAX_EVALUATIONS
        if result.status != 0:  # scipy's own caps, only reachable through cached designs
            return len(calls), StopReason.MAX_ITERATIONS
        if evaluate.best_value <= best:
            break
        best, u0 = evaluate.best_value, evaluate.best_unit()
    return len(calls), StopReason.CONVERGED


def _gradient(evaluate: _Evaluator, u0: FloatArray,
              settings: GradientSettings) -> tuple[int, StopReason]:
    current, iterations = u0, 0
    step = settings.initial_step / 2  # doubled before the first trial
    try:
        value = float(evaluate(current)[0])
        while True:
            iterations += 1
            gradient = _central_gradient(evaluate, current, settings.relative_step)
            gradient[((current <= 0) & (gradient < 0)) | ((current >= 1) & (gradient > 0))] = 0.0
            if not np.any(gradient):
                return iterations, StopReason.CONVERGED
            direction = gradient / np.max(np.abs(gradient))
            step = min(2 * step, settings.max_step)
            while True:  # backtracking line search
                trial = np.clip(current + step * direction, 0.0, 1.0)
                trial_value = float(evaluate(trial)[0])
                gain = settings.sufficient_increase * float(gradient @ (trial - current))
                if trial_value > value and trial_value >= value + gain:
                    current, value = trial, trial_value
                    break
                step /= 2
                if step < settings.min_step:
                    return iterations, StopReason.CONVERGED
    except _BudgetExhausted:
        return iterations, StopReason.MAX_EVALUATIONS


def _central_gradient(evaluate: _Evaluator, u: FloatArray, h: float) -> FloatArray:
    """(d,) central differences in one batch of 2d designs, clipped stencil (module docstring)."""
    d = u.size
    stencil = np.clip(np.vstack([u + h * np.eye(d), u - h * np.eye(d)]), 0.0, 1.0)
    values = evaluate(stencil)
    spacing = np.diag(stencil[:d]) - np.diag(stencil[d:])
    return np.asarray((values[:d] - values[d:]) / spacing, dtype=float)
