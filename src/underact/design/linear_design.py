"""The global QP for any MJCF hand whose design file names moment arms and stiffnesses.

Per grasp, with one actuator pulling tendon t with ratio ``R_t`` and tension δ·R_t:

* a moment-arm parameter m shared by entries (t, j) adds ``R_t`` to ``B[j, m]``; the MJCF's
  own coefficient on those entries is taken out of ``a`` (it is what the parameter replaces);
* ``a_j`` is the rest of the tendon torque per unit actuator force, from MuJoCo's ``ten_J``
  (``−(∂L/∂q)ᵀ R``), so spatial tendons and unnamed entries keep their MJCF values;
* a stiffness parameter adds ``−(θ_j − θ_rest,j)`` to ``S[j, k]``; springs the file does not
  name give a fixed torque ``−K_j (θ_j − θ_rest,j)``.

Export rewrites the MJCF: each fixed tendon entry's ``coef`` becomes ``−moment_arm`` and each
joint's ``stiffness`` the optimum (via ElementTree; the rest of the file is kept as written).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from underact.design.design_file import DesignParameter, DesignSpace
from underact.design.global_qp import (
    DesignBounds,
    GlobalDesignResult,
    GraspBlocks,
    solve_global_design,
)
from underact.design.grasp_maps import grasp_maps
from underact.exceptions import InputError, ModelError, format_choices
from underact.model.grasp import Grasp
from underact.model.hand import Hand
from underact.typed import FloatArray

__all__ = ["design_blocks", "design_bounds", "design_values", "design_variant",
           "export_design", "optimize_design"]


def _fixed_tendon_coefficients(hand: Hand) -> dict[tuple[str, str], float]:
    """(tendon, joint) → coefficient of every fixed tendon (others absent)."""
    model = hand.mj_model
    coefficients = {}
    for t in range(model.ntendon):
        start, count = int(model.tendon_adr[t]), int(model.tendon_num[t])
        for w in range(start, start + count):
            if int(model.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                break
            joint = hand.joint_names[int(model.wrap_objid[w])]
            coefficients[(hand.tendon_names[t], joint)] = float(model.wrap_prm[w])
    return coefficients


def _check_space(hand: Hand, space: DesignSpace,
                 fixed: dict[tuple[str, str], float]) -> None:
    if len(hand.actuator_names) != 1:
        raise ModelError(f"{hand.source}: the global design QP needs exactly one actuator, "
                         f"found {list(hand.actuator_names)}")
    fixed_tendons = {t for t, _ in fixed}
    for parameter in space.parameters:
        for entry in parameter.entries:
            joint = entry[-1]
            if joint not in hand.joint_names:
                raise InputError(f"{space.source}: parameter {parameter.name!r}: unknown joint "
                                 f"{joint!r}; joints are {format_choices(hand.joint_names)}")
            if parameter.kind == "moment_arm" and entry[0] not in fixed_tendons:
                raise InputError(f"{space.source}: parameter {parameter.name!r}: {entry[0]!r} "
                                 f"is not a fixed tendon of {hand.source} (fixed tendons: "
                                 f"{format_choices(fixed_tendons)})")
    for terms, _ in space.equalities:
        kinds = {p.kind for p in space.parameters if p.name in terms}
        if len(kinds) > 1:
            raise InputError(f"{space.source}: an equality mixes moment arms and stiffnesses "
                             f"({sorted(terms)}); keep each equality within one kind")


def design_blocks(hand: Hand, grasps: Sequence[Grasp], space: DesignSpace, *,
                  friction_edges: int = 8) -> list[GraspBlocks]:
    """The :class:`GraspBlocks` of each grasp under the design space (module docstring)."""
    coefficients = _fixed_tendon_coefficients(hand)
    _check_space(hand, space, coefficients)
    arms, springs = space.of_kind("moment_arm"), space.of_kind("stiffness")
    ratio = hand.actuation.tendon_ratio[:, 0]
    per_grasp = grasp_maps(hand, grasps, friction_edges=friction_edges)
    route, replaced = _route_matrix(hand, arms, ratio, coefficients)
    joint_index = {name: j for j, name in enumerate(hand.joint_names)}
    stiffness = np.array(hand.mj_model.jnt_stiffness, dtype=float)
    rest = np.array(hand.mj_model.qpos_spring, dtype=float)
    named = np.zeros(len(hand.joint_names), dtype=bool)
    for parameter in springs:
        named[[joint_index[e[0]] for e in parameter.entries]] = True
    blocks = []
    for grasp, maps in zip(grasps, per_grasp, strict=True):
        offset = -maps.tendon_jacobian.T @ ratio - replaced
        deflection = maps.joint_values - rest
        spring_matrix = np.zeros((len(hand.joint_names), len(springs)))
        for k, parameter in enumerate(springs):
            for (joint,) in parameter.entries:
                spring_matrix[joint_index[joint], k] = (-deflection[joint_index[joint]]
                                                        * parameter.scale)
        blocks.append(GraspBlocks(
            id=grasp.id, hand_map=maps.hand_map, grasp_map=maps.grasp_map,
            limit_map=maps.limit_map, route_matrix=route, route_offset=offset,
            spring_matrix=spring_matrix,
            fixed_torque=np.where(named, 0.0, -stiffness * deflection)))
    return blocks


def _route_matrix(hand: Hand, arms: Sequence[DesignParameter], ratio: FloatArray,
                  coefficients: dict[tuple[str, str], float]) -> tuple[FloatArray, FloatArray]:
    """B (nv, P) and the MJCF torque the parameters replace, per unit actuator force."""
    tendon_index = {name: i for i, name in enumerate(hand.tendon_names)}
    joint_index = {name: j for j, name in enumerate(hand.joint_names)}
    matrix = np.zeros((len(hand.joint_names), len(arms)))
    replaced = np.zeros(len(hand.joint_names))
    for column, parameter in enumerate(arms):
        for tendon, joint in parameter.entries:
            r = ratio[tendon_index[tendon]]
            matrix[joint_index[joint], column] += r * parameter.scale
            replaced[joint_index[joint]] += r * -coefficients.get((tendon, joint), 0.0)
    return matrix, replaced


def optimize_design(hand: Hand, grasps: Sequence[Grasp], space: DesignSpace, *,
                    bounds: DesignBounds | None = None,
                    backend: str = "auto") -> GlobalDesignResult:
    """The design of ``space`` that best balances ``grasps`` (the global QP, paper eq 13–16).

    :func:`design_blocks`, :func:`design_bounds` (or ``bounds``) and
    :func:`~underact.design.global_qp.solve_global_design` at the design file's
    ``tendon_force``, as ``underact optimize HAND.xml`` runs them. The result's ``p`` are the
    space's moment arms [m] and ``k`` its stiffnesses [N·m/rad], each in file order
    (``space.of_kind``).
    """
    return solve_global_design(design_blocks(hand, grasps, space),
                               design_bounds(space) if bounds is None else bounds,
                               tendon_force=space.tendon_force, backend=backend)


def design_bounds(space: DesignSpace) -> DesignBounds:
    """Bounds and equalities of a design space, p = moment arms, k = stiffnesses.

    Solve with ``tendon_force=space.tendon_force`` (:func:`optimize_design` does).
    """
    arms, springs = space.of_kind("moment_arm"), space.of_kind("stiffness")
    rows: dict[str, list[tuple[np.ndarray, float]]] = {"moment_arm": [], "stiffness": []}
    for terms, rhs in space.equalities:
        kind = next(p.kind for p in space.parameters if p.name in terms)
        group = arms if kind == "moment_arm" else springs
        row = np.array([terms.get(p.name, 0.0) for p in group])
        rows[kind].append((row, rhs))

    def stack(kind: str) -> tuple[np.ndarray | None, np.ndarray | None]:
        if not rows[kind]:
            return None, None
        return np.array([r for r, _ in rows[kind]]), np.array([b for _, b in rows[kind]])

    p_eq, p_rhs = stack("moment_arm")
    k_eq, k_rhs = stack("stiffness")
    return DesignBounds(p_min=np.array([p.low for p in arms]),
                        p_max=np.array([p.high for p in arms]),
                        k_min=np.array([p.low for p in springs]),
                        k_max=np.array([p.high for p in springs]),
                        p_equality=p_eq, p_rhs=p_rhs, k_equality=k_eq, k_rhs=k_rhs)


def export_design(hand_file: Path, space: DesignSpace, p: FloatArray, k: FloatArray, *,
                  text: str | None = None) -> str:
    """The MJCF text of ``hand_file`` with the optimised coefficients and stiffnesses.

    ``text``: the MJCF to start from instead of the file's (a built-in hand's); ``hand_file``
    then only names it in errors.
    """
    root = ET.parse(hand_file).getroot() if text is None else ET.fromstring(text)
    arms, springs = space.of_kind("moment_arm"), space.of_kind("stiffness")
    for parameter, value in zip(arms, p, strict=True):
        for tendon, joint in parameter.entries:
            fixed = root.find(f".//tendon/fixed[@name='{tendon}']")
            if fixed is None:
                raise ModelError(f"{hand_file}: no <fixed name={tendon!r}> to update")
            entry = fixed.find(f"joint[@joint='{joint}']")
            if entry is None:
                entry = ET.SubElement(fixed, "joint", {"joint": joint})
            entry.set("coef", f"{-parameter.mjcf_value(value):.12g}")
    for parameter, value in zip(springs, k, strict=True):
        for (joint,) in parameter.entries:
            element = root.find(f".//joint[@name='{joint}']")
            if element is None:
                raise ModelError(f"{hand_file}: no <joint name={joint!r}> to update")
            element.set("stiffness", f"{parameter.mjcf_value(value):.12g}")
    return ET.tostring(root, encoding="unicode") + "\n"


def design_values(hand: Hand, space: DesignSpace) -> tuple[float, ...]:
    """The design-space parameters as ``hand`` has them (file order).

    The inverse of :func:`design_variant`. A parameter's value is read from its first entry (a
    moment arm from the fixed tendon's coefficient, ``−coef / scale``; a stiffness from the
    joint's, ``K / scale``), then clipped to its bounds, so the result is always a valid
    :func:`design_variant` argument.

    Raises
    ------
    InputError
        A parameter names a joint or fixed-tendon entry the hand does not have.
    """
    fixed = _fixed_tendon_coefficients(hand)
    values = []
    for parameter in space.parameters:
        entry = parameter.entries[0]
        if parameter.kind == "moment_arm":
            if (entry[0], entry[1]) not in fixed:
                raise InputError(f"{space.source}: parameter {parameter.name!r}: the hand has "
                                 f"no fixed tendon {entry[0]!r} on joint {entry[1]!r}")
            value = -fixed[(entry[0], entry[1])] / parameter.scale
        else:
            if entry[0] not in hand.joint_names:
                raise InputError(f"{space.source}: parameter {parameter.name!r}: unknown joint "
                                 f"{entry[0]!r}; {format_choices(hand.joint_names)}")
            value = float(hand.joint_stiffness[hand.joint_names.index(entry[0])]) / parameter.scale
        values.append(min(max(value, parameter.low), parameter.high))
    return tuple(values)


def design_variant(hand: Hand, space: DesignSpace, values: Sequence[float]) -> Hand:
    """``hand`` with the design-space parameters set to ``values`` (file order).

    Raises
    ------
    InputError
        Wrong number of values, or a value outside its parameter's bounds.
    ModelError
        A parameter names an element the hand does not have.
    """
    if len(values) != len(space.parameters):
        raise InputError(f"{space.source}: {len(space.parameters)} parameters "
                         f"{[p.name for p in space.parameters]} but {len(values)} values")
    coefficients: dict[tuple[str, str], float] = {}
    stiffness: dict[str, float] = {}
    for parameter, value in zip(space.parameters, values, strict=True):
        span = 1e-9 * max(1.0, abs(parameter.low), abs(parameter.high))
        if not (parameter.low - span <= value <= parameter.high + span):
            raise InputError(f"{space.source}: parameter {parameter.name!r} = {value!r} is "
                             f"outside [{parameter.low}, {parameter.high}]")
        mjcf = parameter.mjcf_value(value)
        for entry in parameter.entries:
            if parameter.kind == "moment_arm":
                coefficients[(entry[0], entry[1])] = -mjcf
            else:
                stiffness[entry[0]] = mjcf
    return hand.with_parameters(tendon_coefficients=coefficients, stiffness=stiffness)
