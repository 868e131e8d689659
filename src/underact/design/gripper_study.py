"""The paper's gripper study (§4.3, Table 1, Fig 6): pool → two optimisations × two stages.

Protocol: stage 1 optimises the routes with springs off (the "limit" case, where tendon forces
dominate); stage 2 fixes those routes and optimises the stiffnesses within 1–2 N·mm/rad.
Optimisation 1 keeps r = 5 mm and d = 20 mm; optimisation 2 lets 3 ≤ r ≤ 10 mm and
15 ≤ d ≤ 22 mm with r + d = 25 mm. Route offsets stay within ±5 mm; both fingers share
parameters. The comparison (Fig 6) is each grasp's unbalanced joint torque in the limit case
(springs off) under the ad-hoc design (l = 5 mm, k = 1 N·mm/rad) and under each optimum.

When r and d move (optimisation 2) the pool's contacts and Jacobians stay those of the hand the
pool was made with (r = 5 mm, d = 20 mm): the QP is exact in the tendon model and first-order in
the kinematics. The exported optimum-2 hand has the consistent pitch d + 2r.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from underact.design.global_qp import (
    DesignBounds,
    GlobalDesignResult,
    GraspBlocks,
    solve_global_design,
)
from underact.design.gripper_design import MM, N_MM_PER_RAD, protocol_bounds
from underact.model.gripper import GripperDesign, route_validity_limit

__all__ = ["GripperStudy", "StudyRow", "run_gripper_study"]


@dataclass(frozen=True, slots=True, kw_only=True)
class StudyRow:
    """One line of Table 1.

    Attributes
    ----------
    name
        ``ad-hoc``, ``optimisation 1`` or ``optimisation 2``.
    design
        The design (SI units).
    limit_torque
        (N,) float, [N·m]: per grasp, the unbalanced joint torque with springs off.
    solves
        The QP solves behind the row (stage 1, stage 2), or the evaluation.
    """

    name: str
    design: GripperDesign
    limit_torque: np.ndarray
    solves: tuple[GlobalDesignResult, ...]

    def table_entry(self) -> dict[str, float]:
        """l_0…l_2 [mm], k_0…k_2 [N·mm/rad], r, d [mm] of one finger (the paper's columns)."""
        d = self.design
        entry = {f"l{i}": d.route_offsets[i] / MM for i in range(3)}
        entry |= {f"k{i}": d.stiffness[i] / N_MM_PER_RAD for i in range(3)}
        entry |= {"r": d.joint_radius / MM, "d": d.link_length / MM}
        return entry


@dataclass(frozen=True, slots=True, kw_only=True)
class GripperStudy:
    """The three rows of Table 1 and the grasps they were computed on."""

    rows: tuple[StudyRow, ...]
    grasp_ids: tuple[str, ...]


def _fixed(design: GripperDesign, *, springs: bool) -> DesignBounds:
    p = design.parameters
    k = np.asarray(design.stiffness, dtype=float) if springs else np.zeros(6)
    return DesignBounds(p_min=p, p_max=p, k_min=k, k_max=k)


def _design(p: np.ndarray, k: np.ndarray) -> GripperDesign:
    """The design, its joint range capped where a route would stop being valid."""
    high = min(math.pi / 2, *(route_validity_limit(float(v), float(p[6])) for v in p[:6]))
    return GripperDesign(route_offsets=tuple(p[:6]), joint_radius=float(p[6]),
                         link_length=float(p[7]), stiffness=tuple(k), joint_range=(0.0, high))


def run_gripper_study(blocks: Sequence[GraspBlocks], postures: np.ndarray, *,
                      log: Callable[[str, GlobalDesignResult], None] | None = None
                      ) -> GripperStudy:
    """Ad-hoc evaluation and both optimisations on the pool ``blocks``.

    ``postures`` (N, 6) [rad] are the grasps' joint values: the optimised routes stay valid at
    every one of them (the linear route model holds only while the routing sites have not
    crossed; :func:`~underact.design.gripper_design.route_validity_rows`).
    """
    def solve(label: str, bounds: DesignBounds) -> GlobalDesignResult:
        result = solve_global_design(blocks, bounds)
        if log is not None:
            log(label, result)
        return result

    ad_hoc = GripperDesign.ad_hoc()
    rows = [StudyRow(name="ad-hoc", design=ad_hoc,
                     limit_torque=(evaluation := solve("ad-hoc, limit case",
                                                       _fixed(ad_hoc, springs=False)))
                     .unbalanced_torque, solves=(evaluation,))]
    for optimisation in (1, 2):
        stage1 = solve(f"optimisation {optimisation}, stage 1 (routes, springs off)",
                       protocol_bounds(stage=1, optimisation=optimisation,
                                       postures=postures))
        routes_only = _design(stage1.p, np.zeros(6))
        stage2 = solve(f"optimisation {optimisation}, stage 2 (springs, routes fixed)",
                       protocol_bounds(stage=2, optimisation=optimisation,
                                       routes=stage1.p[:6].tolist(), design=routes_only))
        rows.append(StudyRow(name=f"optimisation {optimisation}",
                             design=_design(stage1.p, stage2.k),
                             limit_torque=stage1.unbalanced_torque, solves=(stage1, stage2)))
    return GripperStudy(rows=tuple(rows), grasp_ids=tuple(b.id for b in blocks))
