"""The paper's numerical study as a built-in sweep: the SDM hand's two ratios (§4.1, Fig 3).

* hand: :mod:`underact.model.sdm_hand` (its MJCF at torque ratio 0.6, stiffness ratio 0.5; the
  grid overrides both);
* design space: ``torque_ratio`` = distal / proximal moment arm (the distal fixed-tendon
  coefficients, scale 10 mm, bounds 0.2–1.0) and ``stiffness_ratio`` = distal / proximal
  stiffness (the distal joints, scale 0.05 N·m/rad, bounds 0.1–1.0), shared by the four fingers;
* grid: torque ratio 0.2–1.0 step 0.2 × stiffness ratio 0.1–1.0 step 0.1 (50 designs);
* pool: glass, flask, toy plane, mug, telephone receiver, 400 approaches each (2 000).
"""

from __future__ import annotations

from underact.analysis.closing import TendonClosingSettings
from underact.design.design_file import DesignParameter, DesignSpace
from underact.design.sweep import GridAxis, ObjectSpec, SweepSpec, parse_grid
from underact.exceptions import InputError
from underact.model.builtin_hands import load_hand
from underact.model.household import PAPER_OBJECTS
from underact.model.objects import get_object
from underact.model.sdm_hand import FINGER_NAMES, PROXIMAL_ARM, PROXIMAL_STIFFNESS

__all__ = ["BUILTIN_SWEEPS", "SDM_GRID", "builtin_sweep", "sdm_design_space"]

SDM_GRID = "torque_ratio=0.2:1.0:0.2,stiffness_ratio=0.1:1.0:0.1"
BUILTIN_SWEEPS = ("sdm",)


def sdm_design_space() -> DesignSpace:
    """The SDM hand's torque ratio and stiffness ratio as a design space (module docstring)."""
    torque = DesignParameter(name="torque_ratio", kind="moment_arm",
                             entries=tuple((f"{f}_flexor", f"{f}_j2") for f in FINGER_NAMES),
                             low=0.2, high=1.0, scale=PROXIMAL_ARM)
    stiffness = DesignParameter(name="stiffness_ratio", kind="stiffness",
                                entries=tuple((f"{f}_j2",) for f in FINGER_NAMES),
                                low=0.1, high=1.0, scale=PROXIMAL_STIFFNESS)
    return DesignSpace(parameters=(torque, stiffness), equalities=(), tendon_force=1.0,
                       source="built-in sdm design space")


def builtin_sweep(name: str, *, grid: str | None = None, approaches_per_object: int = 400,
                  objects: tuple[str, ...] = PAPER_OBJECTS,
                  closing: TendonClosingSettings | None = None,
                  force: float | None = None) -> SweepSpec:
    """The spec of a built-in study (``"sdm"``), optionally with a coarser grid or pool.

    Raises
    ------
    InputError
        Unknown study name, or a bad grid.
    """
    if name not in BUILTIN_SWEEPS:
        raise InputError(f"unknown built-in sweep {name!r}; built-ins: {list(BUILTIN_SWEEPS)}")
    space = sdm_design_space()
    axes: tuple[GridAxis, ...] = parse_grid(SDM_GRID if grid is None else grid, space)
    return SweepSpec(hand=load_hand("sdm"), space=space, grid=axes,
                     objects=tuple(ObjectSpec.of(get_object(o), o) for o in objects),
                     approaches_per_object=approaches_per_object,
                     closing=closing or TendonClosingSettings(), force=force)
