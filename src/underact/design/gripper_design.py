"""The paper's gripper as a global-QP case: per-grasp blocks and the Table 1 protocol bounds.

Parameters ``p = [l_0 … l_5, r, d]`` [m] (left finger joints 0–2, right 3–5) and ``k`` (6,)
[N·m/rad]. Tendon torques come from :func:`underact.model.gripper.route_matrix`; the contact
Jacobians from the hand the pool was made with, so the QP is exact for designs with that hand's
kinematics (joint pitch d + 2r): with r and d fixed (the paper's Optimisation 1) it is exact;
when r and d move, the contact geometry is held at the pool's (see ``docs`` of issue 4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from underact.design.global_qp import DesignBounds, GraspBlocks
from underact.design.grasp_maps import grasp_maps
from underact.exceptions import InputError
from underact.model.grasp import Grasp
from underact.model.gripper import GripperDesign, route_matrix
from underact.model.hand import Hand

__all__ = ["gripper_blocks", "protocol_bounds", "route_validity_rows"]

MM = 1e-3
N_MM_PER_RAD = 1e-3


def gripper_blocks(hand: Hand, grasps: Sequence[Grasp], *,
                   friction_edges: int = 8) -> list[GraspBlocks]:
    """The :class:`GraspBlocks` of each grasp of the paper gripper ``hand``."""
    blocks = []
    for grasp, maps in zip(grasps, grasp_maps(hand, grasps, friction_edges=friction_edges),
                           strict=True):
        matrix, offset = route_matrix(maps.joint_values)
        blocks.append(GraspBlocks(id=grasp.id, hand_map=maps.hand_map, grasp_map=maps.grasp_map,
                                  limit_map=maps.limit_map, route_matrix=matrix,
                                  route_offset=offset,
                                  spring_matrix=-np.diag(maps.joint_values)))
    return blocks


def route_validity_rows(joint_values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A p ≤ 0`` keeping every route valid at every posture (θ rows of (N, 6) postures).

    The tendon across joint i has length ``2 (r cos(θ/2) − l_i sin(θ/2))``, which must stay
    ≥ 0 (the sites must not cross, :func:`~underact.model.gripper.route_validity_limit`):
    linear in (l_i, r). One row per grasp and joint with θ > 0.
    """
    theta = np.asarray(joint_values, dtype=float)
    grasp, joint = np.nonzero(theta > 0)
    rows = np.zeros((grasp.size, 8))
    rows[np.arange(grasp.size), joint] = np.sin(0.5 * theta[grasp, joint])
    rows[:, 6] = -np.cos(0.5 * theta[grasp, joint])
    return rows, np.zeros(grasp.size)


def protocol_bounds(*, stage: int, optimisation: int, routes: Sequence[float] | None = None,
                    symmetric: bool = True, design: GripperDesign | None = None,
                    postures: np.ndarray | None = None) -> DesignBounds:
    """Bounds of the paper's protocol (§4.3).

    Parameters
    ----------
    stage
        1: routes with springs off (k = 0); 2: springs in [1, 2] N·mm/rad with ``routes`` fixed.
    optimisation
        1: r = 5 mm, d = 20 mm fixed; 2: 3 ≤ r ≤ 10 mm, 15 ≤ d ≤ 22 mm, r + d = 25 mm.
    routes
        (6,) [m], the stage-1 route offsets (stage 2 only).
    symmetric
        Both fingers share parameters (l_{3+i} = l_i, k_{3+i} = k_i).
    design
        Supplies r and d for stage 2 (default: the ad-hoc 5 mm / 20 mm).
    postures
        (N, 6) [rad], the pool's joint values: keep every route valid at each of them
        (:func:`route_validity_rows`); None adds no such rows.
    """
    if stage not in (1, 2) or optimisation not in (1, 2):
        raise InputError(f"stage and optimisation are 1 or 2, got {stage!r} and "
                         f"{optimisation!r}")
    base = design or GripperDesign.ad_hoc()
    p_min = np.array([-5 * MM] * 6 + [5 * MM, 20 * MM])
    p_max = np.array([5 * MM] * 6 + [5 * MM, 20 * MM])
    equality_rows: list[np.ndarray] = []
    rhs: list[float] = []
    if optimisation == 2:
        p_min[6:], p_max[6:] = [3 * MM, 15 * MM], [10 * MM, 22 * MM]
        equality_rows.append(np.array([0.0] * 6 + [1.0, 1.0]))
        rhs.append(25 * MM)
    if stage == 2:
        if routes is None:
            raise InputError("stage 2 needs the stage-1 routes (routes=)")
        p_min[:6] = p_max[:6] = np.asarray(routes, dtype=float)
        p_min[6:] = p_max[6:] = [base.joint_radius, base.link_length]
        k_min, k_max = np.full(6, 1.0 * N_MM_PER_RAD), np.full(6, 2.0 * N_MM_PER_RAD)
    else:
        k_min = k_max = np.zeros(6)
    if symmetric:
        for i in range(3):
            row = np.zeros(8)
            row[i], row[3 + i] = 1.0, -1.0
            equality_rows.append(row)
            rhs.append(0.0)
    k_equality = (np.array([np.eye(6)[i] - np.eye(6)[3 + i] for i in range(3)])
                  if symmetric and stage == 2 else None)
    validity = route_validity_rows(postures) if postures is not None else (None, None)
    return DesignBounds(p_min=p_min, p_max=p_max, k_min=k_min, k_max=k_max,
                        p_equality=np.array(equality_rows) if equality_rows else None,
                        p_rhs=np.array(rhs) if rhs else None, k_equality=k_equality,
                        k_rhs=np.zeros(3) if k_equality is not None else None,
                        p_inequality=validity[0], p_upper=validity[1])
