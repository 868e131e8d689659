"""Fig-3-style contour figure: renders headless, has the documented size, rejects bad shapes."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from underact.exceptions import InputError
from underact.report.figures import SEARCH_HISTORY_SIZE, plot_design_contours, plot_search_history

X = np.round(np.arange(0.2, 1.01, 0.2), 10)  # torque ratio, the paper's §4.1 grid
Y = np.round(np.arange(0.1, 1.01, 0.1), 10)  # stiffness ratio
OBJECTS = ("glass", "flask", "toy plane", "mug", "phone receiver")


def maps() -> dict[str, np.ndarray]:
    xx, yy = np.meshgrid(X, Y)
    panels = {}
    for i, name in enumerate(OBJECTS):
        z = np.exp(-((xx - 0.5 - 0.05 * i) ** 2 / 0.08 + (yy - 0.3) ** 2 / 0.1))
        panels[name] = z / z.max()
    panels["average"] = np.mean(list(panels.values()), axis=0)
    return panels


def png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n" and header[12:16] == b"IHDR"
    width, height = struct.unpack(">II", header[16:24])
    return width, height


@pytest.mark.parametrize("count", [1, 6, 8], ids=["one", "paper", "eight"])
def test_contours_render(tmp_path: Path, count: int) -> None:
    panels = dict(list(maps().items())[-count:])
    path = tmp_path / "fig3.png"
    plot_design_contours("torque ratio", X, "stiffness ratio", Y,
                         panels if count <= 6 else {**panels, "extra 1": panels["average"],
                                                    "extra 2": panels["average"]},
                         path, optimum=(0.6, 0.3), title="test")
    assert path.stat().st_size > 0
    assert png_size(path) == (1440, 960)
    assert [p.name for p in tmp_path.iterdir()] == ["fig3.png"]  # no temporary left behind


def test_contours_reject_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "fig3.png"
    good = maps()
    with pytest.raises(InputError, match="'mug'"):
        plot_design_contours("t", X, "s", Y, {**good, "mug": good["mug"].T}, path)
    with pytest.raises(InputError, match="'flask'"):
        plot_design_contours("t", X, "s", Y, {**good, "flask": good["flask"] * 2}, path)
    with pytest.raises(InputError, match="s values"):
        plot_design_contours("t", X, "s", Y[::-1], good, path)
    with pytest.raises(InputError, match="maps"):
        plot_design_contours("t", X, "s", Y, {}, path)
    with pytest.raises(InputError, match="optimum"):
        plot_design_contours("t", X, "s", Y, good, path, optimum=(np.nan, 0.3))
    with pytest.raises(InputError, match="folder"):
        plot_design_contours("t", X, "s", Y, good, tmp_path / "missing" / "fig3.png")
    assert not path.exists()


def test_search_history_renders(tmp_path: Path) -> None:
    path = tmp_path / "history.png"
    plot_search_history([0.2, 0.5, float("nan"), 0.4, 0.7], path)
    assert path.stat().st_size > 0 and png_size(path) == SEARCH_HISTORY_SIZE
    assert [p.name for p in tmp_path.iterdir()] == ["history.png"]
    with pytest.raises(InputError, match="at least one"):
        plot_search_history([], tmp_path / "empty.png")


def test_figures_leave_the_backend_alone_and_return_their_figure(tmp_path: Path) -> None:
    """A notebook's inline backend survives (they used to call matplotlib.use("Agg"))."""
    import matplotlib
    from matplotlib.figure import Figure

    from underact.report.figures import plot_unbalanced_torques

    backend = matplotlib.get_backend()
    figures = [plot_unbalanced_torques({"a": [3.0, 1.0, 2.0], "b": [1.0, 1.0, 1.0]}),
               plot_search_history([0.1, 0.3, 0.2]),
               plot_design_contours("torque ratio", X, "stiffness ratio", Y, maps())]
    assert matplotlib.get_backend() == backend
    assert all(isinstance(f, Figure) for f in figures)
    assert list(tmp_path.iterdir()) == []  # no path: nothing written
    written = plot_unbalanced_torques({"a": [3.0, 1.0, 2.0]}, str(tmp_path / "fig6.png"))
    assert png_size(tmp_path / "fig6.png") == tuple(
        int(round(v * written.dpi)) for v in written.get_size_inches())


@pytest.mark.parametrize(("series", "match"), [({}, "at least one series"),
                                               ({"a": [1.0, 2.0], "b": [1.0]}, "same grasps")])
def test_unbalanced_torque_series_are_checked(series: dict[str, list[float]], match: str) -> None:
    from underact.report.figures import plot_unbalanced_torques

    with pytest.raises(InputError, match=match):
        plot_unbalanced_torques(series)


def test_figures_are_written_as_png_only(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="ending in .png"):
        plot_search_history([0.1, 0.2], tmp_path / "history.jpg")
    assert list(tmp_path.iterdir()) == []


def _read_only_file_system(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every write and every removal fails as on a read-only mount (EROFS)."""
    import errno
    import os

    def refuse(*args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(Path, "unlink", refuse)
    monkeypatch.setattr("matplotlib.figure.Figure.savefig", refuse)
    monkeypatch.setattr(os, "replace", refuse)


def test_a_read_only_folder_is_one_error_naming_the_file(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The temporary file's clean-up used to fail too, and replace the error with a traceback."""
    from underact.atomic import write_text_atomic

    _read_only_file_system(monkeypatch)
    target = tmp_path / "history.png"
    with pytest.raises(InputError, match="history.png: cannot write the figure: Read-only"):
        plot_search_history([1.0, 2.0], target)
    with pytest.raises(InputError, match="notes.txt: cannot write: Read-only"):
        write_text_atomic(tmp_path / "notes.txt", "text")
