"""Static figures: each returns its matplotlib ``Figure`` and, given a path, writes it as PNG.

The figures are made without pyplot (``matplotlib.figure.Figure``), so drawing them neither
switches a notebook's backend nor needs a display; a notebook shows a returned figure inline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from underact.atomic import discard_temporary
from underact.exceptions import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["SEARCH_HISTORY_SIZE", "plot_design_contours", "plot_search_history",
           "plot_unbalanced_torques"]

SEARCH_HISTORY_SIZE = (960, 480)  # [px] of plot_search_history


def plot_unbalanced_torques(series: Mapping[str, Sequence[float] | np.ndarray],
                            path: Path | str | None = None, *,
                            title: str = "Unbalanced joint torque per grasp (limit case)"
                            ) -> Figure:
    """Fig-6-style plot: one line per design over the grasps, sorted by the first design.

    Parameters
    ----------
    series
        Design name → (N,) unbalanced torques [N·mm], the same grasps in the same order.
    path
        PNG to write (written to a temporary name, then moved into place); None: none.

    Raises
    ------
    InputError
        No series, series of different lengths, or a ``path`` that is not a ``.png`` in an
        existing folder.
    """
    names = list(series)
    if not names:
        raise InputError("plot_unbalanced_torques needs at least one series")
    lengths = {name: np.asarray(series[name], dtype=float).shape for name in names}
    if len(set(lengths.values())) != 1 or len(next(iter(lengths.values()))) != 1:
        raise InputError(f"every series must be 1-D over the same grasps, got shapes {lengths}")
    target = _png_path(path)
    figure = _figure((8, 4.5), 120)
    axes = figure.subplots()
    order = np.argsort(np.asarray(series[names[0]], dtype=float))
    for name in names:
        axes.plot(np.asarray(series[name], dtype=float)[order], label=name, linewidth=1.2)
    axes.set_xlabel("grasp (sorted by the first design's torque)")
    axes.set_ylabel("unbalanced joint torque [N·mm] per N of tendon force")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend()
    figure.tight_layout()
    _save(figure, target, 120)
    return figure


def _figure(size_in: tuple[float, float], dpi: int) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=size_in, dpi=dpi)


def _png_path(path: Path | str | None) -> Path | None:
    if path is None:
        return None
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError(f"{target}: figures are written as PNG; give a name ending in .png")
    if not target.parent.is_dir():
        raise InputError(f"{target}: the folder {target.parent} does not exist")
    return target


def _save(figure: Figure, path: Path | None, dpi: int) -> None:
    """Write ``figure`` to ``path`` atomically (a temporary name beside it, then a rename)."""
    if path is None:
        return
    temporary = path.with_name(f".{path.name}.tmp.png")
    try:
        figure.savefig(temporary, dpi=dpi, format="png")
        temporary.replace(path)
    except OSError as err:
        raise InputError(f"{path}: cannot write the figure: {err.strerror or err}") from err
    finally:
        discard_temporary(temporary)


def plot_search_history(values: Sequence[float] | np.ndarray, path: Path | str | None = None,
                        *, title: str = "Design search: objective per evaluation") -> Figure:
    """The objective of every evaluated design, in order, and the best so far.

    Parameters
    ----------
    values
        (n,) objective values (larger is better; non-finite ones are not drawn).
    path
        PNG of :data:`SEARCH_HISTORY_SIZE` px (written to a temporary name, then moved);
        None: none.
    """
    objective = np.asarray(values, dtype=float)
    if objective.ndim != 1 or not objective.size:
        raise InputError("a search history needs at least one objective value")
    target = _png_path(path)
    best = np.fmax.accumulate(np.where(np.isfinite(objective), objective, -np.inf))
    evaluation = np.arange(objective.size)  # numbered from 0, as in the store and search.json
    figure = _figure((SEARCH_HISTORY_SIZE[0] / 120, SEARCH_HISTORY_SIZE[1] / 120), 120)
    axes = figure.subplots()
    axes.plot(evaluation, objective, "o", markersize=4, alpha=0.6, label="evaluated design")
    axes.step(evaluation, np.where(np.isfinite(best), best, np.nan), where="post",
              linewidth=1.5, label="best so far")
    axes.set_xlabel("evaluation")
    axes.set_ylabel("objective (mean stable fraction)")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    _save(figure, target, 120)
    return figure


_CONTOUR_SIZE_IN = (12.0, 8.0)  # [in] at _CONTOUR_DPI: 1440 × 960 px
_CONTOUR_DPI = 120
_MAX_PANELS = 12


def plot_design_contours(x_name: str, x_values: Sequence[float] | np.ndarray, y_name: str,
                         y_values: Sequence[float] | np.ndarray,
                         maps: Mapping[str, Sequence[Sequence[float]] | np.ndarray],
                         path: Path | str | None = None, *,
                         optimum: tuple[float, float] | None = None,
                         title: str = "Stable grasps over the design grid "
                                      "(normalised per object)") -> Figure:
    """Fig-3-style plot: one filled contour panel per map; darker means more stable grasps.

    The panels (in the order of ``maps``: the objects, then the caller's ``"average"``) share one
    grey scale from 0 (white) to 1 (black) and one colour bar, are laid out on a grid of up to 4
    columns, and all mark ``optimum``. The PNG is 1440 × 960 px (12 × 8 in at 120 dpi) whatever
    the number of panels.

    Parameters
    ----------
    x_name, y_name
        Parameter names, used as axis labels.
    x_values, y_values
        (nx,) and (ny,) float, strictly increasing grid values, at least 2 each.
    maps
        Panel title → (ny, nx) float in [0, 1] (row i is ``y_values[i]``, column j is
        ``x_values[j]``), e.g. stable-grasp counts divided by the object's maximum over the grid.
        1 to 12 panels.
    path
        PNG to write (written to a temporary name in the same folder, then moved into place);
        None: none.
    optimum
        (x, y) marked on every panel (a red star, also given in the title), e.g. the maximum
        of the average; None: no mark.
    title
        Figure title.

    Raises
    ------
    InputError
        Empty or too many maps, a map of the wrong shape or with values outside [0, 1] (the
        message names the map), a grid that is not strictly increasing, a non-finite optimum, or
        a missing output folder.
    """
    x = _grid_axis(x_values, x_name)
    y = _grid_axis(y_values, y_name)
    panels = _contour_maps(maps, (y.size, x.size))
    if optimum is not None and (len(optimum) != 2 or not np.all(np.isfinite(optimum))):
        raise InputError(f"optimum must be two finite numbers (x, y), got {optimum!r}")
    target = _png_path(path)
    columns = min(len(panels), 4, math.ceil(math.sqrt(1.5 * len(panels))))
    rows = math.ceil(len(panels) / columns)
    figure = _figure(_CONTOUR_SIZE_IN, _CONTOUR_DPI)
    figure.set_layout_engine("constrained")
    grid = figure.subplots(rows, columns, squeeze=False, sharex=True, sharey=True)
    levels = np.linspace(0.0, 1.0, 11)
    filled = [axes.contourf(x, y, values, levels=levels, cmap="Greys", vmin=0.0, vmax=1.0)
              for axes, values in zip(grid.flat, panels.values(), strict=False)]
    for axes, name in zip(grid.flat, panels, strict=False):
        if optimum is not None:
            axes.plot([optimum[0]], [optimum[1]], marker="*", markersize=14, color="tab:red",
                      markeredgecolor="white", linestyle="none", label="optimum")
        axes.set_title(name, fontweight="bold" if name == "average" else "normal")
        axes.set_xlabel(x_name)
        axes.set_ylabel(y_name)
        axes.tick_params(labelbottom=True, labelleft=True)
    for axes in list(grid.flat)[len(panels):]:
        axes.set_visible(False)
    figure.colorbar(filled[0], ax=grid.ravel().tolist(), ticks=levels[::2],
                    label="stable grasps / object's maximum over the grid")
    if optimum is not None:
        title += f"\n★ optimum: {x_name} = {optimum[0]:.4g}, {y_name} = {optimum[1]:.4g}"
    figure.suptitle(title)
    _save(figure, target, _CONTOUR_DPI)
    return figure


def _grid_axis(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or array.size < 2:
        raise InputError(f"{name} values must be a 1-D grid of at least 2, got shape "
                         f"{array.shape}")
    if not (np.all(np.isfinite(array)) and np.all(np.diff(array) > 0)):
        raise InputError(f"{name} values must be finite and strictly increasing, got "
                         f"{array.tolist()}")
    return array


def _contour_maps(maps: Mapping[str, Sequence[Sequence[float]] | np.ndarray],
                  shape: tuple[int, int]) -> dict[str, np.ndarray]:
    if not 1 <= len(maps) <= _MAX_PANELS:
        raise InputError(f"maps must hold 1 to {_MAX_PANELS} panels, got {len(maps)}")
    panels: dict[str, np.ndarray] = {}
    for name, values in maps.items():
        array = np.asarray(values, dtype=float)
        if array.shape != shape:
            raise InputError(f"map {name!r} has shape {array.shape}; expected {shape} "
                             "(len(y_values), len(x_values))")
        if not np.all((array >= 0) & (array <= 1)):
            raise InputError(f"map {name!r} has values outside [0, 1] (or NaN)")
        panels[name] = array
    return panels
