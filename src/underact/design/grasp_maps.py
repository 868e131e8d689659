"""The design-independent part of every grasp's block: postures, H = J_cᵀ D, G and L."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from underact.mechanics.assembly import build_contact_maps
from underact.model.grasp import Grasp
from underact.model.hand import Hand
from underact.tolerances import DEFAULT_TOLERANCES
from underact.typed import FloatArray

__all__ = ["GraspMaps", "grasp_maps"]


@dataclass(frozen=True, slots=True)
class GraspMaps:
    """One grasp's posture and contact maps.

    Attributes
    ----------
    joint_values
        (nv,) float, [rad | m].
    tendon_jacobian
        (n_tendon, nv) float, ∂L/∂q at the posture.
    hand_map
        (nv, g) float, J_cᵀ D [N·m per unit amplitude].
    grasp_map
        (6, g) float, G [N; torque rows over ρ].
    limit_map
        (nv, n_limit) float: +e_j for a joint on its lower limit, −e_j on its upper one.
    """

    joint_values: FloatArray
    tendon_jacobian: FloatArray
    hand_map: FloatArray
    grasp_map: FloatArray
    limit_map: FloatArray


def grasp_maps(hand: Hand, grasps: Sequence[Grasp], *, friction_edges: int = 8
               ) -> list[GraspMaps]:
    """:class:`GraspMaps` of every grasp, the algebra on stacked arrays."""
    kinematics = hand.grasp_kinematics(grasps, limit_tolerance=DEFAULT_TOLERANCES.limit_contact)
    q = kinematics.joint_values
    counts = [len(g.contacts) for g in grasps]
    maps = build_contact_maps(
        normals=np.concatenate([g.contact_normals for g in grasps]),
        points=np.concatenate([g.contact_points for g in grasps]),
        mu=np.concatenate([g.contact_mu for g in grasps]),
        torsional_mu=np.concatenate([g.contact_torsional_mu for g in grasps]),
        jacobians=kinematics.contact_jacobians,
        object_centers=np.repeat([g.object.center_of_mass for g in grasps], counts, axis=0),
        rhos=np.repeat([g.object.rho for g in grasps], counts), num_edges=friction_edges,
        tangent_axes=np.repeat([g.base_pose.rotation for g in grasps], counts, axis=0))
    starts = np.searchsorted(maps.contact_index, np.cumsum([0, *counts])).tolist()
    return [GraspMaps(q[j], kinematics.tendon_jacobian[j],
                      maps.hand_map[:, starts[j]:starts[j + 1]],
                      maps.grasp_map[:, starts[j]:starts[j + 1]],
                      _limit_map(kinematics.at_lower_limit[j], kinematics.at_upper_limit[j]))
            for j in range(len(grasps))]


def _limit_map(lower: np.ndarray, upper: np.ndarray) -> FloatArray:
    nv = lower.size
    columns = [np.eye(nv)[:, j] for j in np.flatnonzero(lower)]
    columns += [-np.eye(nv)[:, j] for j in np.flatnonzero(upper)]
    return np.column_stack(columns) if columns else np.zeros((nv, 0))
