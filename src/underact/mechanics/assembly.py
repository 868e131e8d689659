"""Contact-side assembly of the equilibrium problem, vectorised over many contacts at once.

The contacts of a whole batch of grasps (same hand) are stacked and processed by one set of
array operations; per-contact data that differ between grasps (object centre, ρ) come as
per-contact arrays. Generators stay grouped by contact and contacts by grasp, so each grasp's
columns are a contiguous slice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from underact.mechanics.cones import build_generator_candidates
from underact.mechanics.frames import compute_contact_frames
from underact.mechanics.wrench import build_grasp_rows, build_hand_rows
from underact.typed import FloatArray, IntArray

__all__ = ["ContactMaps", "build_contact_maps"]


@dataclass(frozen=True, slots=True)
class ContactMaps:
    """Generators and their object/hand maps for k stacked contacts.

    Attributes
    ----------
    normals
        (k, 3) float, unit, world: contact normals (hand → object).
    generators
        (g, 6) float, world: cone generators [force; moment about the contact point].
    contact_index
        (g,) int, non-decreasing: contact of each generator.
    grasp_map
        (6, g) float: object wrench per unit amplitude, torque rows over ρ [N] (the
        transpose of a C-contiguous (g, 6) array).
    hand_map
        (nv, g) float: joint torque ``J_cᵀ g`` per unit amplitude [N·m | N] (likewise).
    """

    normals: FloatArray
    generators: FloatArray
    contact_index: IntArray
    grasp_map: FloatArray
    hand_map: FloatArray


def build_contact_maps(*, normals: FloatArray, points: FloatArray, mu: FloatArray,
                       torsional_mu: FloatArray, jacobians: FloatArray,
                       object_centers: FloatArray, rhos: FloatArray,
                       num_edges: int, tangent_axes: FloatArray | None = None) -> ContactMaps:
    """Frames, linearised cones (eq 1–2), grasp map G and hand map ``J_cᵀ D`` (eq 3–4).

    Parameters
    ----------
    normals, points
        (k, 3) float, world: unit normals (hand → object) and contact points [m].
    mu, torsional_mu
        (k,) float: Coulomb and soft-finger torsion coefficients ([-], [m]).
    jacobians
        (k, 6, nv) float: world-aligned [linear; angular] Jacobians at the contact points.
    object_centers
        (k, 3) float, [m], world: reference point of the wrench of each contact's object.
    rhos
        (k,) float, [m]: torque scaling length of each contact's object.
    num_edges
        Friction polygon edges.
    tangent_axes
        (k, 3, 3) or (3, 3) float, world: each contact's (or every contact's) reference frame
        for its tangents (the hand base frame of its grasp); None: the world axes
        (:func:`compute_contact_frames`).
    """
    frames = compute_contact_frames(normals, tangent_axes)
    candidates, keep = build_generator_candidates(frames, mu, torsional_mu,
                                                  num_edges=num_edges)
    k, width, _ = candidates.shape
    grasp_rows = build_grasp_rows(candidates, points[:, None, :], object_centers[:, None, :],
                                  rhos[:, None])
    hand_rows = build_hand_rows(candidates, jacobians)
    index = np.repeat(np.arange(k, dtype=np.intp), width)
    if keep is None:
        generators = candidates.reshape(k * width, 6)
        grasp_rows, hand_rows = grasp_rows.reshape(k * width, 6), hand_rows.reshape(k * width, -1)
    else:
        generators, index = candidates[keep], index[keep.ravel()]
        grasp_rows, hand_rows = grasp_rows[keep], hand_rows[keep]
    return ContactMaps(normals=frames[:, :, 0], generators=generators, contact_index=index,
                       grasp_map=grasp_rows.T, hand_map=hand_rows.T)
