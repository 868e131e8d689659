"""What pool generation needs to know about a hand beyond its MJCF physics.

Declared in the hand's MJCF ``<custom>`` section (all optional except where a command needs it):

``<numeric name="underact:approach" data="AX AY AZ"/>``
    Approach axis [unit], palm (base-body) frame: the direction the hand moves towards the object.
    Default: ``0 0 −1`` for hands whose fingers point along the palm's −z axis (the built-ins).
``<numeric name="underact:spread" data="SX SY SZ"/>``
    Spread axis, palm frame, perpendicular to the approach axis: pool sampling aligns it with a
    box axis of the object (then rolls it). Default: the palm x axis made perpendicular to the
    approach axis.
``<text name="underact:closing" data="JOINT:+1 JOINT:-1 ..."/>``
    Direction in which each joint *closes* (flexes). Joints not listed close towards their upper
    limit (+1). The open posture has every joint at its opening limit.
``<text name="underact:symmetry:joints" data="A:B C:D ..."/>`` with
``<numeric name="underact:symmetry:rotation" data="W X Y Z"/>``
    The hand's symmetry (for transposes): joint A takes the place of joint B and vice versa after
    the base rotates by the quaternion (palm frame). Joints not listed map to themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from underact.exceptions import ModelError, format_choices
from underact.model.hand import Hand
from underact.typed import FloatArray

__all__ = ["HandAnnotations", "Symmetry", "make_symmetry", "parse_joint_map"]

PREFIX = "underact:"
_UNIT_TOL = 1e-6


@dataclass(frozen=True, slots=True, kw_only=True)
class Symmetry:
    """A symmetry of the hand: a base rotation and a joint permutation that map it onto itself.

    Attributes
    ----------
    joint_map
        Joint name → the joint that takes its value in the transposed grasp (an involution).
    rotation
        (4,) float, unit quaternion (w, x, y, z), palm frame: ``R_palm_palm'``, the transposed
        base orientation is ``R_world_palm · rotation``.
    """

    joint_map: Mapping[str, str]
    rotation: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class HandAnnotations:
    """Approach, closing and symmetry of a hand (module docstring).

    Attributes
    ----------
    approach_axis
        (3,) float, unit, palm frame.
    spread_axis
        (3,) float, unit, palm frame, ⟂ approach_axis.
    closing_sign
        (nv,) float, ±1: the direction each joint closes in.
    open_posture
        (nv,) float, [rad | m]: every joint at its opening limit.
    symmetry
        The declared symmetry, or None.
    """

    approach_axis: FloatArray
    spread_axis: FloatArray
    closing_sign: FloatArray
    open_posture: FloatArray
    symmetry: Symmetry | None

    @classmethod
    def of(cls, hand: Hand) -> HandAnnotations:
        """Read the annotations of ``hand`` (defaults where a field is absent).

        Raises
        ------
        ModelError
            A malformed annotation (wrong count, not unit, unknown joint names).
        """
        model = hand.mj_model
        numeric, text = _custom_numeric(model), _custom_text(model)
        approach = _unit(numeric.get(PREFIX + "approach", np.array([0.0, 0.0, -1.0])),
                         "underact:approach", hand.source)
        spread = _spread_axis(numeric.get(PREFIX + "spread"), approach, hand.source)
        sign = np.ones(len(hand.joint_names))
        for name, value in parse_joint_map(text.get(PREFIX + "closing", ""), hand,
                                           "underact:closing").items():
            if value not in {"+1", "1", "-1"}:
                raise ModelError(f"{hand.source}: underact:closing: joint {name!r} needs +1 or "
                                 f"-1, got {value!r}")
            sign[hand.joint_names.index(name)] = -1.0 if value == "-1" else 1.0
        ranges = np.array(model.jnt_range, dtype=float)
        open_posture = np.where(sign > 0, ranges[:, 0], ranges[:, 1])
        return cls(approach_axis=approach, spread_axis=spread, closing_sign=sign,
                   open_posture=open_posture,
                   symmetry=_symmetry(text, numeric, hand))


def parse_joint_map(data: str, hand: Hand, what: str) -> dict[str, str]:
    """Parse ``"NAME:VALUE NAME:VALUE"`` whose names must be joints of ``hand``."""
    pairs: dict[str, str] = {}
    for item in data.split():
        name, sep, value = item.partition(":")
        if not sep or not value:
            raise ModelError(f"{hand.source}: {what}: expected NAME:VALUE, got {item!r}")
        if name not in hand.joint_names:
            raise ModelError(f"{hand.source}: {what}: unknown joint {name!r}; joints are "
                             f"{format_choices(hand.joint_names)}")
        pairs[name] = value
    return pairs


def _symmetry(text: Mapping[str, str], numeric: Mapping[str, FloatArray],
              hand: Hand) -> Symmetry | None:
    joints_key, rotation_key = PREFIX + "symmetry:joints", PREFIX + "symmetry:rotation"
    if joints_key not in text and rotation_key not in numeric:
        return None
    if rotation_key not in numeric:
        raise ModelError(f"{hand.source}: underact:symmetry:joints needs "
                         "underact:symmetry:rotation too")
    return make_symmetry(parse_joint_map(text.get(joints_key, ""), hand,
                                         "underact:symmetry:joints"),
                         numeric[rotation_key], hand)


def make_symmetry(pairs: Mapping[str, str], rotation: FloatArray | list[float],
                  hand: Hand) -> Symmetry:
    """Validate a joint pairing and a rotation into a :class:`Symmetry` (pairs go both ways)."""
    joint_map = {name: name for name in hand.joint_names}
    for a, b in pairs.items():
        for name in (a, b):
            if name not in joint_map:
                raise ModelError(f"{hand.source}: symmetry: unknown joint {name!r}; joints "
                                 f"are {format_choices(hand.joint_names)}")
        for x, y in ((a, b), (b, a)):
            if joint_map[x] not in (x, y):
                raise ModelError(f"{hand.source}: symmetry: joint {x!r} is paired twice")
            joint_map[x] = y
    return Symmetry(joint_map=joint_map,
                    rotation=_unit(np.asarray(rotation, dtype=float), "symmetry rotation",
                                   hand.source, size=4))


def _custom_numeric(model: mujoco.MjModel) -> dict[str, FloatArray]:
    values: dict[str, FloatArray] = {}
    for index in range(model.nnumeric):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, index)
        start, size = int(model.numeric_adr[index]), int(model.numeric_size[index])
        values[name] = np.array(model.numeric_data[start:start + size], dtype=float)
    return values


def _custom_text(model: mujoco.MjModel) -> dict[str, str]:
    texts: dict[str, str] = {}
    for index in range(model.ntext):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, index)
        start, size = int(model.text_adr[index]), int(model.text_size[index])
        texts[name] = bytes(model.text_data[start:start + size]).split(b"\0", 1)[0].decode()
    return texts


def _unit(vector: FloatArray, what: str, source: str, size: int = 3) -> FloatArray:
    norm = float(np.linalg.norm(vector)) if vector.shape == (size,) else 0.0
    if vector.shape != (size,) or not np.isfinite(norm) or norm < _UNIT_TOL:
        raise ModelError(f"{source}: {what} needs {size} finite numbers, not all zero, got "
                         f"{vector.tolist()}")
    return vector / norm


def _spread_axis(declared: FloatArray | None, approach: FloatArray, source: str) -> FloatArray:
    candidate = np.array([1.0, 0.0, 0.0]) if declared is None else declared
    if declared is None and abs(approach[0]) > 0.9:  # approach along x: take y instead
        candidate = np.array([0.0, 1.0, 0.0])
    spread = _unit(np.asarray(candidate, dtype=float), "underact:spread", source)
    if declared is not None and abs(float(spread @ approach)) > 1e-6:
        raise ModelError(f"{source}: underact:spread must be perpendicular to "
                         f"underact:approach, got cosine {float(spread @ approach):.3g}")
    return _unit(spread - (spread @ approach) * approach, "underact:spread", source)
