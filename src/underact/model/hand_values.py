"""Numbers in a compiled hand model that MuJoCo accepts but the analysis cannot use.

:func:`check_values` runs when a :class:`~underact.model.hand.Hand` loads: NaN or inf in a
stiffness, spring reference, tendon coefficient, gear or placement, and joint ranges that MuJoCo
silently turns into unlimited joints (inverted or empty), are one :class:`ModelError` naming the
file, the element and the attribute.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from underact.exceptions import ModelError
from underact.typed import FloatArray

__all__ = ["check_values", "mj_name"]

_MAX_PROBLEMS = 6  # named in one message; the rest are counted


def check_values(model: mujoco.MjModel, source: str, joint_names: Sequence[str],
                  tendon_names: Sequence[str]) -> None:
    """Refuse numbers the analysis reads that MuJoCo compiles but that make no sense.

    MuJoCo accepts ``nan``/``inf`` in most numeric attributes (it only warns on stderr) and
    silently makes a joint with an inverted or empty ``range`` unlimited; each would surface
    much later as a misleading error or a wrong result. The fast path is a few vectorised
    ``isfinite`` tests on small arrays (hands are built often, in workers).

    Raises
    ------
    ModelError
        One message naming ``source`` and every bad joint, tendon, actuator, body, geom or site
        (up to a few) with its attribute.
    """
    problems = [*_joint_problems(model, joint_names),
                *_tendon_problems(model, tendon_names, joint_names),
                *_actuator_problems(model), *_frame_problems(model)]
    if problems:
        more = len(problems) - _MAX_PROBLEMS
        raise ModelError(f"{source}: " + "; ".join(problems[:_MAX_PROBLEMS])
                         + (f"; and {more} more" if more > 0 else ""))


def _joint_problems(model: mujoco.MjModel, names: Sequence[str]) -> list[str]:
    """Non-finite stiffness, springref, ref, pos or axis; a NaN, inverted or empty range.

    Hinge and slide joints only (checked before), so ``jnt_qposadr`` indexes ``qpos_spring``
    and ``qpos0`` one value per joint. A joint without ``range`` compiles to ``(0, 0)``,
    unlimited: legal. MuJoCo (≥ 3, ``autolimits``) makes a joint limited only where
    lower < upper, keeping the range as written (not even converted from degrees), so an
    inverted or empty range is still visible in ``jnt_range``.
    """
    stiffness = np.asarray(model.jnt_stiffness, dtype=float)
    address = np.asarray(model.jnt_qposadr)
    springref = np.asarray(model.qpos_spring, dtype=float)[address]
    ref = np.asarray(model.qpos0, dtype=float)[address]
    frame = np.hstack([model.jnt_pos, model.jnt_axis])
    ranges = np.asarray(model.jnt_range, dtype=float)
    limited = np.asarray(model.jnt_limited, dtype=bool)
    fine = (np.isfinite(stiffness).all() and np.isfinite(springref).all()
            and np.isfinite(ref).all() and np.isfinite(frame).all()
            and not np.isnan(ranges).any() and (limited | (ranges == 0).all(axis=1)).all())
    if fine:  # the common case: nothing to name
        return []
    problems: list[str] = []
    for j, name in enumerate(names):
        where = f"joint {name!r}"
        problems += _not_finite(where, "stiffness", stiffness[j], "a finite number ≥ 0")
        problems += _not_finite(where, "springref", springref[j], "a finite number")
        problems += _not_finite(where, "ref", ref[j], "a finite number")
        problems += _not_finite(where, "pos", model.jnt_pos[j], "finite")
        problems += _not_finite(where, "axis", model.jnt_axis[j], "finite")
        problems += _range_problems(where, ranges[j], bool(limited[j]))
    return problems


def _range_problems(where: str, bounds: FloatArray, limited: bool) -> list[str]:
    low, high = (float(b) for b in bounds)
    if np.isnan(bounds).any():
        return [f"{where}: range {low:g} {high:g} has a nan (lower and upper must be numbers)"]
    if low > high:
        return [f"{where}: range {low:g} > {high:g} (lower must be ≤ upper)"]
    if low == high and not limited and low != 0:
        return [f"{where}: range {low:g} {high:g} is empty and MuJoCo makes the joint "
                "unlimited (lower must be < upper)"]
    return []


def _tendon_problems(model: mujoco.MjModel, names: Sequence[str],
                     joint_names: Sequence[str]) -> list[str]:
    """Non-finite fixed-tendon coefficients and pulley divisors (``wrap_prm``)."""
    prm = np.asarray(model.wrap_prm, dtype=float)
    bad = np.flatnonzero(~np.isfinite(prm))
    if not bad.size:
        return []
    tendon_of = np.repeat(np.arange(model.ntendon), model.tendon_num)  # wraps are per tendon
    problems = []
    for w in bad:
        where = f"tendon {names[int(tendon_of[w])]!r}"
        kind = int(model.wrap_type[w])
        if kind == int(mujoco.mjtWrap.mjWRAP_JOINT):
            what = f"coefficient of joint {joint_names[int(model.wrap_objid[w])]!r}"
        elif kind == int(mujoco.mjtWrap.mjWRAP_PULLEY):
            what = "pulley divisor"
        else:
            what = f"parameter of path element {int(w - model.tendon_adr[tendon_of[w]])}"
        problems.append(f"{where}: {what} is {float(prm[w]):g} (must be a finite number)")
    return problems


def _actuator_problems(model: mujoco.MjModel) -> list[str]:
    """Non-finite ``gear`` of tendon actuators (its sign is checked with the actuation)."""
    gear = np.asarray(model.actuator_gear, dtype=float)[:, 0]
    on_tendon = np.asarray(model.actuator_trntype) == int(mujoco.mjtTrn.mjTRN_TENDON)
    return [f"actuator {mj_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a), 'actuator')!r}: "
            f"gear is {float(gear[a]):g} (must be a finite number > 0)"
            for a in np.flatnonzero(on_tendon & ~np.isfinite(gear))]


_ORIENTATION = "orientation (quat, euler, axisangle, xyaxes or zaxis)"
_FRAMES = (  # (MjModel field, object kind, its attribute in MJCF)
    ("body_pos", mujoco.mjtObj.mjOBJ_BODY, "pos"),
    ("body_quat", mujoco.mjtObj.mjOBJ_BODY, _ORIENTATION),
    ("geom_pos", mujoco.mjtObj.mjOBJ_GEOM, "pos (or fromto)"),
    ("geom_quat", mujoco.mjtObj.mjOBJ_GEOM, _ORIENTATION),
    ("geom_size", mujoco.mjtObj.mjOBJ_GEOM, "size"),
    ("site_pos", mujoco.mjtObj.mjOBJ_SITE, "pos"),
    ("site_quat", mujoco.mjtObj.mjOBJ_SITE, _ORIENTATION),
)


def _frame_problems(model: mujoco.MjModel) -> list[str]:
    """Non-finite placements and sizes that kinematics, tendon paths and contact checks read."""
    problems = []
    for field, obj, attribute in _FRAMES:
        values = np.asarray(getattr(model, field), dtype=float)
        if np.isfinite(values).all():
            continue
        for i in np.flatnonzero(~np.isfinite(values).all(axis=1)):
            problems += _not_finite(_object_label(model, obj, int(i)), attribute, values[i],
                                    "finite")
    return problems


def _object_label(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int) -> str:
    """``body 'palm'``; an unnamed geom or site as ``geom 2 (unnamed) of body 'palm'``."""
    kind = {mujoco.mjtObj.mjOBJ_BODY: "body", mujoco.mjtObj.mjOBJ_GEOM: "geom",
            mujoco.mjtObj.mjOBJ_SITE: "site"}[obj]
    name = mujoco.mj_id2name(model, obj, index)
    if name or obj == mujoco.mjtObj.mjOBJ_BODY:
        return f"{kind} {mj_name(model, obj, index, kind)!r}"
    body = model.geom_bodyid[index] if obj == mujoco.mjtObj.mjOBJ_GEOM else model.site_bodyid[index]
    return (f"{kind} {index} (unnamed) of body "
            f"{mj_name(model, mujoco.mjtObj.mjOBJ_BODY, int(body), 'body')!r}")


def _not_finite(where: str, attribute: str, value: FloatArray | float, must: str) -> list[str]:
    if np.isfinite(value).all():
        return []
    return [f"{where}: {attribute} is {_format(value)} (must be {must})"]


def _format(value: FloatArray | float) -> str:
    return " ".join(f"{float(v):g}" for v in np.atleast_1d(value))


def mj_name(model: mujoco.MjModel, obj: mujoco.mjtObj, index: int, fallback: str) -> str:
    """The MJCF name of object ``index``, or ``fallback`` + index where it has none."""
    name = mujoco.mj_id2name(model, obj, index)
    return name if name else f"{fallback}{index}"
