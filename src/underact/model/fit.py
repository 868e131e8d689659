"""Does a grasp fit its hand: joint values inside their ranges, contact points on their links.

The analysis takes a grasp as given; these checks catch the usual mistakes before it certifies a
verdict for a posture the hand cannot take (degrees for radians, millimetres for metres, the
contacts of another finger). :func:`~underact.analysis.equilibrium.analyze_grasp` and
:func:`~underact.analysis.equilibrium.analyze_grasps` warn with them by default.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from underact.model.grasp import Grasp
from underact.model.hand import Hand
from underact.warnings import GraspFitWarning

__all__ = ["OFF_LINK_DISTANCE", "RANGE_SLACK", "describe_problems", "grasp_fit_problems",
           "warn_grasp_fit"]

RANGE_SLACK = 1e-6  # [rad | m]: a joint value this far past a limit is on it
OFF_LINK_DISTANCE = 0.01  # [m]: a contact point this far outside its link's bounding spheres
_SHOWN = 3  # problems named in one warning


def grasp_fit_problems(hand: Hand, grasps: Sequence[Grasp], *,
                       contacts: bool = True) -> list[tuple[int, str]]:
    """The problems, as ``(index into grasps, description)`` in grasp order.

    A description reads ``JOINT = v outside [lo, hi]`` or ``contacts[n] D mm off 'BODY'``.
    ``contacts``: also check that each contact point lies on its link (within
    :data:`OFF_LINK_DISTANCE` of its geoms' bounding spheres, :meth:`Hand.contact_clearances`),
    which poses the hand once per grasp. The grasps' joints and bodies must be the hand's.
    """
    low, high = hand.joint_ranges[:, 0], hand.joint_ranges[:, 1]
    found: list[tuple[int, str]] = []
    for index, grasp in enumerate(grasps):
        q = hand.joint_vector(grasp.joint_values, what=f"grasp {grasp.id!r}")
        for j in np.flatnonzero((q < low - RANGE_SLACK) | (q > high + RANGE_SLACK)):
            found.append((index, f"{hand.joint_names[j]} = {q[j]:.4g} outside "
                                 f"[{low[j]:.4g}, {high[j]:.4g}]"))
        if contacts and grasp.contacts:
            with np.errstate(over="ignore", invalid="ignore"):  # far-off points: inf mm off
                clearance = hand.contact_clearances(q, base_pose=grasp.base_pose,
                                                    contact_bodies=grasp.contact_bodies,
                                                    contact_points=grasp.contact_points)
            for number in np.flatnonzero(clearance > OFF_LINK_DISTANCE):
                found.append((index, f"contacts[{number}] {1e3 * clearance[number]:.0f} mm off "
                                     f"{grasp.contacts[number].body!r}"))
    return found


def describe_problems(grasps: Sequence[Grasp], found: Sequence[tuple[int, str]],
                      indices: Sequence[int] | None = None) -> str:
    """``N problem(s) …: grasps[i] ('id') description; …`` naming the first three.

    ``indices``: each grasp's index where the grasps are a selection from a longer list.
    """
    named = [f"grasps[{index if indices is None else indices[index]}] "
             f"({grasps[index].id!r}) {text}" for index, text in found[:_SHOWN]]
    return (f"{len(found)} problem(s) with a posture the hand cannot take (joint values "
            "outside their ranges in rad or m, contact points off their links), analysed as "
            f"given: {'; '.join(named)}{'; …' if len(found) > _SHOWN else ''}")


def warn_grasp_fit(hand: Hand, grasps: Sequence[Grasp], *, source: str = "",
                   contacts: bool = True, stacklevel: int = 2) -> None:
    """One :class:`~underact.warnings.GraspFitWarning` naming the first problems, if any.

    ``source``: prefix of the message (e.g. the grasp file).
    """
    found = grasp_fit_problems(hand, grasps, contacts=contacts)
    if found:
        prefix = f"{source}: " if source else ""
        warnings.warn(prefix + describe_problems(grasps, found), GraspFitWarning,
                      stacklevel=stacklevel + 1)
