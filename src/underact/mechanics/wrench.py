r"""Grasp map and hand map of the stacked generators (paper eq 3–4).

For generators ``g`` (force f, moment m about the contact point p) and β ≥ 0:

* object wrench ``w = G c`` about the object reference point o, torque rows divided by ρ:
  ``G_g = [f ; ((p − o) × f + m)/ρ]`` [N per unit β];
* joint torques balanced by the contacts ``J_cᵀ c``: ``H_g = J_p(p)ᵀ f + J_r(p)ᵀ m``
  [N·m | N per unit β], with J_p, J_r MuJoCo's world-aligned point Jacobians.
"""

from __future__ import annotations

import numpy as np

from underact.mechanics.vec import cross
from underact.typed import FloatArray, IntArray

__all__ = ["build_grasp_map", "build_grasp_rows", "build_hand_map", "build_hand_rows"]


def build_grasp_map(generators: FloatArray, generator_points: FloatArray,
                    object_center: FloatArray, rho: float | FloatArray) -> FloatArray:
    """Object-wrench rows of the generators.

    Parameters
    ----------
    generators
        (g, 6) float, world: [force; moment about the contact point].
    generator_points
        (g, 3) float, [m], world: contact point of each generator.
    object_center
        (3,) or (g, 3) float, [m], world: object reference point (centre of mass).
    rho
        [m], scalar or (g,): characteristic length dividing the torque rows.

    Returns
    -------
    grasp_map
        (6, g) float: rows 0–2 force [N], rows 3–5 torque about o divided by ρ [N].
    """
    return build_grasp_rows(generators, generator_points, object_center, rho).T


def build_grasp_rows(generators: FloatArray, generator_points: FloatArray,
                     object_center: FloatArray, rho: float | FloatArray) -> FloatArray:
    """:func:`build_grasp_map` transposed, for generators stacked along any leading axes.

    Parameters
    ----------
    generators
        (..., 6) float, world: [force; moment about the contact point].
    generator_points, object_center
        (..., 3) float, [m], world (broadcast against ``generators``).
    rho
        [m], broadcast against ``generators[..., 0]``.

    Returns
    -------
    rows
        (..., 6) float: force [N], then torque about o divided by ρ [N], per generator.
    """
    force = generators[..., :3]
    torque = cross(generator_points - object_center, force) + generators[..., 3:]
    return np.concatenate((force, torque / np.asarray(rho)[..., None]), axis=-1)


def build_hand_map(generators: FloatArray, contact_index: IntArray,
                   contact_jacobians: FloatArray) -> FloatArray:
    """Joint-torque columns ``J_cᵀ g`` of the generators.

    Parameters
    ----------
    generators
        (g, 6) float, world.
    contact_index
        (g,) int: contact of each generator.
    contact_jacobians
        (k, 6, nv) float: world-aligned [linear; angular] Jacobians at the contact points.

    Returns
    -------
    hand_map
        (nv, g) float, [N·m | N per unit β].
    """
    return np.asarray(np.einsum("grv,gr->vg", contact_jacobians[contact_index], generators))


def build_hand_rows(generators: FloatArray, contact_jacobians: FloatArray) -> FloatArray:
    """:func:`build_hand_map` transposed, for generators grouped per contact.

    Parameters
    ----------
    generators
        (k, c, 6) float, world: c generators of each of k contacts.
    contact_jacobians
        (k, 6, nv) float: world-aligned [linear; angular] Jacobians at the contact points.

    Returns
    -------
    rows
        (k, c, nv) float, [N·m | N per unit β]: ``J_cᵀ g`` of each generator.
    """
    rows: FloatArray = np.matmul(generators, contact_jacobians)
    return rows
