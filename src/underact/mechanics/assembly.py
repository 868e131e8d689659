"""Contact-side assembly of the equilibrium problem, vectorised over many contacts at once.

The contacts of a whole batch of grasps (same hand) are stacked and processed by one set of
array operations; per-contact data that differ between grasps (object centre, ρ) come as
per-contact arrays. Generators stay grouped by contact and contacts by grasp, so each grasp's
columns are a contiguous slice.
"""

from __future__ import annotations

from dataclasses import dataclass

from underact.mechanics.cones import build_contact_generators
from underact.mechanics.frames import compute_contact_frames
from underact.mechanics.wrench import build_grasp_map, build_hand_map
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
        (6, g) float: object wrench per unit amplitude, torque rows over ρ [N].
    hand_map
        (nv, g) float: joint torque ``J_cᵀ g`` per unit amplitude [N·m | N].
    """

    normals: FloatArray
    generators: FloatArray
    contact_index: IntArray
    grasp_map: FloatArray
    hand_map: FloatArray


def build_contact_maps(*, normals: FloatArray, points: FloatArray, mu: FloatArray,
                       torsional_mu: FloatArray, jacobians: FloatArray,
                       object_centers: FloatArray, rhos: FloatArray,
                       num_edges: int) -> ContactMaps:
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
    """
    frames = compute_contact_frames(normals)
    generators, index = build_contact_generators(frames, mu, torsional_mu, num_edges=num_edges)
    grasp_map = build_grasp_map(generators, points[index], object_centers[index], rhos[index])
    hand_map = build_hand_map(generators, index, jacobians)
    return ContactMaps(normals=frames[:, :, 0], generators=generators, contact_index=index,
                       grasp_map=grasp_map, hand_map=hand_map)
