"""Static figures, rendered headless with matplotlib's Agg backend."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_unbalanced_torques"]


def plot_unbalanced_torques(series: Mapping[str, Sequence[float] | np.ndarray], path: Path, *,
                            title: str = "Unbalanced joint torque per grasp (limit case)") -> None:
    """Fig-6-style plot: one line per design over the grasps, sorted by the first design.

    Parameters
    ----------
    series
        Design name → (N,) unbalanced torques [N·mm], the same grasps in the same order.
    path
        PNG to write (written to a temporary name, then moved into place).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(series)
    order = np.argsort(np.asarray(series[names[0]], dtype=float))
    figure, axes = plt.subplots(figsize=(8, 4.5), dpi=120)
    for name in names:
        axes.plot(np.asarray(series[name], dtype=float)[order], label=name, linewidth=1.2)
    axes.set_xlabel("grasp (sorted by the first design's torque)")
    axes.set_ylabel("unbalanced joint torque [N·mm] per N of tendon force")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend()
    figure.tight_layout()
    temporary = path.with_name(f".{path.name}.tmp.png")
    figure.savefig(temporary)
    plt.close(figure)
    temporary.replace(path)
