"""Hands from MJCF, through MuJoCo: joints, springs, limits, tendons, actuation, Jacobians.

MuJoCo owns the kinematics: tendon moment arms come from its tendon Jacobian ``ten_J`` (stored
sparse in MuJoCo ≥ 3.3/4) and contact Jacobians from ``mj_jac``; nothing here re-derives them.

Conventions (see ``docs/conventions.md``):

* generalised coordinates are MuJoCo's, in ``nv`` order; only hinge and slide joints are allowed
  (so ``nq == nv``);
* the base body (the single child of the world) carries no joint; a grasp poses it;
* ``tendon_jacobian = ∂L/∂q`` [m/rad or m/m]; a tension δ ≥ 0 yields the joint torque
  ``τ = −(∂L/∂q)ᵀ δ``: pulling shortens the tendon;
* spring torque ``τ_spring = −K (q − q_rest)`` with K from ``stiffness`` and q_rest from
  ``springref`` (MuJoCo's ``qpos_spring``).

Actuation
---------
An *actuator* is one nonnegative force input a [N] that pulls one or several tendons with fixed
ratios (pulley coactuation): tendon tensions ``δ = R a`` with ``R`` (n_tendon, n_actuator) ≥ 0.
Actuators come from, in this order:

1. ``<custom><text name="underact:coactuation:NAME" data="TENDON:RATIO TENDON:RATIO ..."/>``;
2. MuJoCo actuators with a tendon transmission (ratio = ``gear[0]``, must be > 0);
3. every tendon that neither of the above drives, as its own actuator named like the tendon.
"""

from __future__ import annotations

import copy
import hashlib
import threading
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from underact.exceptions import ModelError, format_choices
from underact.model.hand_values import check_values, mj_name
from underact.model.pose import Pose
from underact.model.urdf import is_urdf, urdf_spec
from underact.typed import BoolArray, FloatArray
from underact.warnings import ModelWarning

if TYPE_CHECKING:
    from underact.model.grasp import Grasp

__all__ = ["Actuation", "Hand", "HandKinematics", "JointType", "KinematicsBatch"]

COACTUATION_PREFIX = "underact:coactuation:"
JointType = str  # "hinge" | "slide"
_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
                int(mujoco.mjtJoint.mjJNT_SLIDE): "slide"}


@dataclass(frozen=True, slots=True, kw_only=True)
class Actuation:
    """Force inputs of a hand and how they load its tendons.

    Attributes
    ----------
    actuator_names
        (n_actuator,) names of the force inputs.
    tendon_ratio
        (n_tendon, n_actuator) float, ≥ 0: tendon tensions ``δ = tendon_ratio @ a`` [N].
    """

    actuator_names: tuple[str, ...]
    tendon_ratio: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class HandKinematics:
    """Everything the mechanics layer needs about one hand posture (plain arrays, no MuJoCo).

    Attributes
    ----------
    joint_values
        (nv,) float, [rad | m], MuJoCo nv order.
    tendon_jacobian
        (n_tendon, nv) float, ∂L/∂q [m/rad | m/m].
    contact_jacobians
        (k, 6, nv) float, world-aligned Jacobian of each contact point as a point fixed on its
        body: rows 0–2 linear velocity [m/rad | m/m], rows 3–5 angular velocity [rad/rad | rad/m].
    spring_torque
        (nv,) float, ``−K (q − q_rest)`` [N·m | N].
    at_lower_limit, at_upper_limit
        (nv,) bool: joint rests on that limit (within the tolerance passed in).
    """

    joint_values: FloatArray
    tendon_jacobian: FloatArray
    contact_jacobians: FloatArray
    spring_torque: FloatArray
    at_lower_limit: BoolArray
    at_upper_limit: BoolArray


@dataclass(frozen=True, slots=True, kw_only=True)
class KinematicsBatch:
    """:class:`HandKinematics` of B postures of one hand, stacked.

    Attributes
    ----------
    joint_values
        (B, nv) float, [rad | m].
    tendon_jacobian
        (B, n_tendon, nv) float, ∂L/∂q.
    contact_jacobians
        (K, 6, nv) float: the contacts of all postures, posture by posture.
    spring_torque
        (B, nv) float, ``−K (q − q_rest)`` [N·m | N].
    at_lower_limit, at_upper_limit
        (B, nv) bool.
    """

    joint_values: FloatArray
    tendon_jacobian: FloatArray
    contact_jacobians: FloatArray
    spring_torque: FloatArray
    at_lower_limit: BoolArray
    at_upper_limit: BoolArray

    @classmethod
    def stack(cls, kinematics: Sequence[HandKinematics]) -> KinematicsBatch:
        """Stack single postures (each computed with its own contacts)."""
        return cls(joint_values=np.array([k.joint_values for k in kinematics]),
                   tendon_jacobian=np.array([k.tendon_jacobian for k in kinematics]),
                   contact_jacobians=np.concatenate([k.contact_jacobians for k in kinematics]),
                   spring_torque=np.array([k.spring_torque for k in kinematics]),
                   at_lower_limit=np.array([k.at_lower_limit for k in kinematics]),
                   at_upper_limit=np.array([k.at_upper_limit for k in kinematics]))


class Hand:
    """A compliant tendon hand loaded from MJCF.

    Not thread-safe: it owns one ``MjData`` scratch buffer. Use one ``Hand`` per thread/process.
    Immutable: its attributes are read-only and its arrays are read-only views; a design change
    is a new hand (:meth:`with_parameters`).

    Parameters
    ----------
    model
        A compiled MuJoCo model; use :meth:`from_file` or :meth:`from_xml_string`.
    source
        Where the model came from (a path or ``"<string>"``), used in error messages.
    """

    def __init__(self, model: mujoco.MjModel, *, source: str, xml: str | None = None) -> None:
        self._model = model
        self._data = mujoco.MjData(model)
        self.source = source
        self._xml = xml
        self._path: Path | None = None
        self._fingerprint: str | None = None
        self._variant: tuple[Hand, _Edits] | None = None
        self._check_joints()
        self.base_body = self._find_base()
        self._base_id = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.base_body))
        self.joint_names = tuple(mj_name(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")
                                 for j in range(model.njnt))
        self.joint_types = tuple(_JOINT_TYPES[int(t)] for t in model.jnt_type)
        self.body_names = tuple(mj_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body")
                                for b in range(1, model.nbody))
        self.tendon_names = tuple(mj_name(model, mujoco.mjtObj.mjOBJ_TENDON, t, "tendon")
                                  for t in range(model.ntendon))
        check_values(model, self.source, self.joint_names, self.tendon_names)
        self.actuation = self._build_actuation()
        self._warn_ignored_tendon_physics()
        self._body_ids = {name: index + 1 for index, name in enumerate(self.body_names)}
        self._ranges = _read_only(self._joint_ranges())
        self._stiffness = _read_only(np.array(model.jnt_stiffness, dtype=float))
        negative = [n for n, k in zip(self.joint_names, self._stiffness, strict=True) if k < 0]
        if negative:
            raise ModelError(f"{self.source}: joint stiffness must be ≥ 0 (a spring pulls back "
                             f"to its rest angle); negative on {negative}")
        self._rest = _read_only(np.array(model.qpos_spring, dtype=float))
        self._tendon_pattern = self._sparse_tendon_pattern()
        self._views = _MuJoCoViews(model.body_pos, model.body_quat, self._data.qpos,
                                   self._data.ten_J)
        self._sealed = True

    def __setattr__(self, name: str, value: object) -> None:
        """Public attributes are fixed once loaded: a hand is shared (pickled tasks, caches)."""
        if not name.startswith("_") and getattr(self, "_sealed", False):
            raise AttributeError(f"Hand.{name} is read-only; make a design variant with "
                                 "Hand.with_parameters(...) or load another MJCF")
        object.__setattr__(self, name, value)

    def __delattr__(self, name: str) -> None:
        """Public attributes cannot be removed either (:meth:`__setattr__`)."""
        if not name.startswith("_"):
            raise AttributeError(f"Hand.{name} is read-only")
        object.__delattr__(self, name)

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_file(cls, path: str | Path) -> Hand:
        """Load an MJCF or URDF file.

        A URDF is compiled by MuJoCo with its root link kept as the hand's base and its mesh
        names resolved (``package://`` too); it brings no tendons, actuators or springs
        (:mod:`underact.model.urdf`).

        Raises
        ------
        ModelError
            The file is missing, does not compile, or uses unsupported joints; a URDF's mesh is
            not found; a value the analysis reads is not finite (stiffness, springref, a
            tendon coefficient, a gear, a placement) or a joint range is inverted or empty.
        """
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: hand file not found{_builtin_hint(path)}")
        spec = urdf_spec(path) if is_urdf(path) else None
        try:
            model = spec.compile() if spec else mujoco.MjModel.from_xml_path(str(path))
        except ValueError as err:
            raise ModelError(f"{path}: MuJoCo could not compile the hand: {err}") from err
        hand = cls(model, source=str(path))
        hand._path = path.resolve()
        return hand

    @classmethod
    def from_xml_string(cls, xml: str, *, source: str = "<string>") -> Hand:
        """Compile an MJCF string (assets must be inline or absolute paths).

        Raises
        ------
        ModelError
            The XML does not compile or uses unsupported joints; a bad value, as for
            :meth:`from_file`.
        """
        try:
            model = mujoco.MjModel.from_xml_string(xml)
        except ValueError as err:
            raise ModelError(f"{source}: MuJoCo could not compile the hand: {err}") from err
        return cls(model, source=source, xml=xml)

    def __reduce__(self) -> tuple[object, tuple[object, ...]]:
        if self._variant is not None:
            base, edits = self._variant
            return (_hand_variant, (base, edits))
        if self._xml is not None:
            return (_hand_from_xml, (self._xml, self.source))
        return (Hand.from_file, (str(self._path or self.source),))

    @property
    def fingerprint(self) -> str:
        """sha256 of the MJCF text (or of the file's bytes): equal for equal hands.

        A :meth:`with_parameters` variant hashes its base's fingerprint with its edits.
        """
        if self._fingerprint is None:
            if self._variant is not None:
                base, edits = self._variant
                data = (base.fingerprint + repr(edits)).encode()
            else:
                data = (self._xml.encode() if self._xml is not None
                        else Path(self._path or self.source).read_bytes())
            self._fingerprint = hashlib.sha256(data).hexdigest()
        return self._fingerprint

    def with_parameters(self, *, tendon_coefficients: Mapping[tuple[str, str], float]
                        | None = None,
                        stiffness: Mapping[str, float] | None = None) -> Hand:
        """A design variant: the same hand with fixed-tendon coefficients and stiffnesses set.

        Parameters
        ----------
        tendon_coefficients
            (tendon, joint) → the fixed tendon's coefficient on that joint (``L = Σ c_j q_j``,
            so a flexing moment arm r is ``c = −r`` [m]); the entry must exist in the MJCF.
        stiffness
            joint → stiffness [N·m/rad | N/m], ≥ 0.

        The variant's geometry, names and everything else are this hand's; its
        :meth:`make_spec` is this hand's MJCF (geometry for scenes), without the edits.

        Raises
        ------
        ModelError
            Unknown names, an entry that is not a fixed-tendon joint term, a bad value.
        """
        base = self._variant[0] if self._variant is not None else self
        edits = _merge_edits(self._variant[1] if self._variant is not None else ((), ()),
                             tendon_coefficients or {}, stiffness or {})
        model = copy.deepcopy(base._model)
        for (tendon, joint), value in edits[0]:
            if not np.isfinite(value):
                raise ModelError(f"coefficient of tendon {tendon!r} on joint {joint!r} must be "
                                 f"finite, got {value!r}")
            model.wrap_prm[self._fixed_wrap(tendon, joint)] = value
        for joint, value in edits[1]:
            if not (np.isfinite(value) and value >= 0):
                raise ModelError(f"stiffness of joint {joint!r} must be ≥ 0, got {value!r}")
            model.jnt_stiffness[self._joint_index(joint)] = value
        variant = Hand(model, source=f"{base.source} (design variant)", xml=base._xml)
        variant._path = base._path
        variant._variant = (base, edits)
        return variant

    def _joint_index(self, joint: str) -> int:
        if joint not in self.joint_names:
            raise ModelError(f"unknown joint {joint!r}; {self.source} has joints "
                             f"{format_choices(self.joint_names)}")
        return self.joint_names.index(joint)

    def _fixed_wrap(self, tendon: str, joint: str) -> int:
        """Index into ``wrap_*`` of ``joint``'s term in fixed tendon ``tendon``."""
        model = self._model
        if tendon not in self.tendon_names:
            raise ModelError(f"unknown tendon {tendon!r}; {self.source} has tendons "
                             f"{format_choices(self.tendon_names)}")
        t, j = self.tendon_names.index(tendon), self._joint_index(joint)
        start, count = int(model.tendon_adr[t]), int(model.tendon_num[t])
        for w in range(start, start + count):
            if (int(model.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT)
                    and int(model.wrap_objid[w]) == j):
                return w
        raise ModelError(f"{self.source}: tendon {tendon!r} is not a fixed tendon with a term "
                         f"on joint {joint!r}")

    def make_spec(self) -> mujoco.MjSpec:
        """A fresh, editable ``MjSpec`` of this hand (for composing scenes)."""
        if self._xml is not None:
            return mujoco.MjSpec.from_string(self._xml)
        path = Path(self._path or self.source)
        return urdf_spec(path) if is_urdf(path) else mujoco.MjSpec.from_file(str(path))

    # ------------------------------------------------------------------ validation
    def _check_joints(self) -> None:
        bad = [f"{mj_name(self._model, mujoco.mjtObj.mjOBJ_JOINT, j, 'joint')} "
               f"({mujoco.mjtJoint(int(t)).name})"
               for j, t in enumerate(self._model.jnt_type) if int(t) not in _JOINT_TYPES]
        if bad:
            raise ModelError(
                f"{self.source}: only hinge and slide joints are supported; found "
                + ", ".join(bad) + ". The base is posed by the grasp's base_pose, so remove "
                "free joints; model ball joints as three hinges."
            )

    def _find_base(self) -> str:
        model = self._model
        roots = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
        names = [mj_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in roots]
        if len(roots) != 1:
            raise ModelError(
                f"{self.source}: the hand needs exactly one body under <worldbody> (its base), "
                f"found {len(roots)}: {format_choices(names)}"
            )
        if model.body_jntnum[roots[0]] != 0:
            raise ModelError(f"{self.source}: base body {names[0]!r} must have no joints")
        return names[0]

    def _build_actuation(self) -> Actuation:
        model = self._model
        columns: list[FloatArray] = []
        names: list[str] = []
        for index in range(model.ntext):
            text_name = mj_name(model, mujoco.mjtObj.mjOBJ_TEXT, index, "text")
            if text_name.startswith(COACTUATION_PREFIX):
                names.append(text_name[len(COACTUATION_PREFIX):])
                columns.append(self._parse_coactuation(text_name, _text_data(model, index)))
        for index in range(model.nu):
            if int(model.actuator_trntype[index]) != int(mujoco.mjtTrn.mjTRN_TENDON):
                actuator = mj_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, index, "actuator")
                warnings.warn(
                    f"{self.source}: actuator {actuator!r} does not act on a tendon; "
                    "the tendon equilibrium analysis ignores it", ModelWarning, stacklevel=3)
                continue
            names.append(mj_name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, index, "actuator"))
            columns.append(self._actuator_column(index))
        driven = np.zeros(model.ntendon, dtype=bool)
        for column in columns:
            driven |= column > 0
        for tendon in np.flatnonzero(~driven):
            names.append(self.tendon_names[tendon])
            column = np.zeros(model.ntendon)
            column[tendon] = 1.0
            columns.append(column)
        if len(set(names)) != len(names):
            raise ModelError(f"{self.source}: actuator names must be unique, got {names}")
        ratio = np.column_stack(columns) if columns else np.zeros((model.ntendon, 0))
        ratio.setflags(write=False)
        return Actuation(actuator_names=tuple(names), tendon_ratio=ratio)

    def _parse_coactuation(self, text_name: str, data: str) -> FloatArray:
        column = np.zeros(self._model.ntendon)
        where = f"{self.source}: <text name={text_name!r}>"
        for item in data.split():
            tendon, _, ratio_text = item.partition(":")
            if tendon not in self.tendon_names:
                raise ModelError(f"{where}: unknown tendon {tendon!r}; valid tendons: "
                                 f"{format_choices(self.tendon_names)}")
            try:
                ratio = float(ratio_text)
            except ValueError as err:
                raise ModelError(f"{where}: ratio of {tendon!r} is not a number: "
                                 f"{ratio_text!r}") from err
            if not np.isfinite(ratio) or ratio <= 0:
                raise ModelError(f"{where}: ratio of {tendon!r} must be > 0, got {ratio}")
            column[self.tendon_names.index(tendon)] += ratio
        if not column.any():
            raise ModelError(f"{where}: data must list TENDON:RATIO pairs, got {data!r}")
        return column

    def _actuator_column(self, index: int) -> FloatArray:
        gear = float(self._model.actuator_gear[index, 0])
        if not gear > 0:
            name = mj_name(self._model, mujoco.mjtObj.mjOBJ_ACTUATOR, index, "actuator")
            raise ModelError(f"{self.source}: actuator {name!r}: tendon gear must be > 0 "
                             f"(a tendon can only pull), got {gear}")
        column = np.zeros(self._model.ntendon)
        column[int(self._model.actuator_trnid[index, 0])] = gear
        return column

    def _warn_ignored_tendon_physics(self) -> None:
        stiff = [self.tendon_names[t] for t in np.flatnonzero(self._model.tendon_stiffness)]
        if stiff:
            warnings.warn(f"{self.source}: tendon stiffness of {stiff} is ignored by the "
                          "analysis (tensions are inputs or unknowns)", ModelWarning, stacklevel=3)

    # ------------------------------------------------------------------ properties
    @property
    def nv(self) -> int:
        """Number of generalised coordinates (joints)."""
        return int(self._model.nv)

    def _joint_ranges(self) -> FloatArray:
        ranges = np.array(self._model.jnt_range, dtype=float)
        unlimited = ~np.asarray(self._model.jnt_limited, dtype=bool)
        ranges[unlimited] = (-np.inf, np.inf)
        return ranges

    @property
    def joint_ranges(self) -> FloatArray:
        """(nv, 2) float, [rad | m], read-only: (lower, upper); ±inf where not limited."""
        return self._ranges

    @property
    def joint_stiffness(self) -> FloatArray:
        """(nv,) float, [N·m/rad | N/m], read-only: joint spring stiffness K (diagonal)."""
        return self._stiffness

    @property
    def spring_reference(self) -> FloatArray:
        """(nv,) float, [rad | m], read-only: spring rest positions q_rest (``springref``)."""
        return self._rest

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """Names of the force inputs (see :class:`Actuation`)."""
        return self.actuation.actuator_names

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The underlying MuJoCo model.

        Read it, do not modify it; note that :meth:`compute_kinematics` writes the grasp's base
        pose into the base body's ``body_pos``/``body_quat`` (and leaves it there).
        """
        return self._model

    # ------------------------------------------------------------------ names
    def joint_vector(self, values: Mapping[str, float], *,
                     what: str = "joint values") -> FloatArray:
        """Order a joint-name mapping into an (nv,) vector; every joint must be given.

        Raises
        ------
        ModelError
            Unknown or missing joint names (the message lists the valid ones).
        """
        if len(values) == len(self.joint_names):  # the common case: exactly every joint
            try:
                return np.array([values[name] for name in self.joint_names], dtype=float)
            except KeyError:
                pass  # some name is wrong: report below
        unknown = sorted(set(values) - set(self.joint_names))
        if unknown:
            raise ModelError(f"{what}: unknown joints {unknown}; {self.source} has joints "
                             f"{format_choices(self.joint_names)}")
        missing = [name for name in self.joint_names if name not in values]
        if missing:
            raise ModelError(f"{what}: missing joints {missing}; every joint of {self.source} "
                             "needs a value")
        return np.array([float(values[name]) for name in self.joint_names])

    def body_id(self, name: str) -> int:
        """MuJoCo id of a hand body.

        Raises
        ------
        ModelError
            Unknown body (the message lists the valid ones).
        """
        index = self._body_ids.get(name)
        if index is None:
            raise ModelError(f"unknown body {name!r}; {self.source} has bodies "
                             f"{format_choices(self.body_names)}")
        return index

    # ------------------------------------------------------------------ kinematics
    def compute_kinematics(
        self,
        joint_values: FloatArray,
        *,
        base_pose: Pose,
        contact_bodies: Sequence[str],
        contact_points: FloatArray,
        limit_tolerance: float,
    ) -> HandKinematics:
        """Posture-dependent quantities at ``joint_values`` with the base at ``base_pose``.

        Parameters
        ----------
        joint_values
            (nv,) float, [rad | m].
        base_pose
            Pose of the base body in the world.
        contact_bodies
            (k,) hand body names.
        contact_points
            (k, 3) float, [m], world frame.
        limit_tolerance
            [rad | m]: a joint this close to a limit rests on it.
        """
        q = np.asarray(joint_values, dtype=float)
        if q.shape != (self._model.nv,):
            raise ModelError(f"joint_values must have shape ({self._model.nv},), got {q.shape}")
        batch = self.compute_kinematics_batch(
            q[None], base_poses=(base_pose,), contact_bodies=(contact_bodies,),
            contact_points=(contact_points,), limit_tolerance=limit_tolerance)
        return HandKinematics(joint_values=batch.joint_values[0],
                              tendon_jacobian=batch.tendon_jacobian[0],
                              contact_jacobians=batch.contact_jacobians,
                              spring_torque=batch.spring_torque[0],
                              at_lower_limit=batch.at_lower_limit[0],
                              at_upper_limit=batch.at_upper_limit[0])

    def grasp_kinematics(self, grasps: Sequence[Grasp], *,
                         limit_tolerance: float) -> KinematicsBatch:
        """:meth:`compute_kinematics_batch` at the postures, base poses and contacts of grasps.

        Raises
        ------
        ModelError
            A grasp names unknown or misses joints (the message names the grasp).
        """
        q = np.array([self.joint_vector(g.joint_values, what=f"grasp {g.id!r}")
                      for g in grasps])
        return self.compute_kinematics_batch(
            q, base_poses=[g.base_pose for g in grasps],
            contact_bodies=[g.contact_bodies for g in grasps],
            contact_points=[g.contact_points for g in grasps],
            limit_tolerance=limit_tolerance)

    def compute_kinematics_batch(
        self,
        joint_values: FloatArray,
        *,
        base_poses: Sequence[Pose],
        contact_bodies: Sequence[Sequence[str]],
        contact_points: Sequence[FloatArray],
        limit_tolerance: float,
    ) -> KinematicsBatch:
        """:meth:`compute_kinematics` of B postures at once.

        Parameters
        ----------
        joint_values
            (B, nv) float, [rad | m].
        base_poses
            (B,) poses of the base body in the world.
        contact_bodies
            (B,) sequences of hand body names, k_b each.
        contact_points
            (B,) arrays (k_b, 3) float, [m], world frame.
        limit_tolerance
            [rad | m]: a joint this close to a limit rests on it.
        """
        model, data, views = self._model, self._data, self._views
        q = np.array(joint_values, dtype=float)
        if q.ndim != 2 or q.shape[1] != model.nv:
            raise ModelError(f"joint_values must have shape (B, {model.nv}), got {q.shape}")
        counts = [len(bodies) for bodies in contact_bodies]
        jacobians = np.zeros((sum(counts), 6, model.nv))
        tendon_values = np.zeros((q.shape[0], np.asarray(views.ten_j).size))
        row = 0
        for b, (pose, bodies, points) in enumerate(
                zip(base_poses, contact_bodies, contact_points, strict=True)):
            self._place(q[b], pose)
            mujoco.mj_comPos(model, data)
            mujoco.mj_tendon(model, data)
            tendon_values[b] = views.ten_j.ravel()
            points = np.asarray(points, dtype=float)
            for k, name in enumerate(bodies):
                body = self._body_ids.get(name) or self.body_id(name)
                mujoco.mj_jac(model, data, jacobians[row, :3], jacobians[row, 3:], points[k],
                              body)
                row += 1
        return KinematicsBatch(
            joint_values=q, tendon_jacobian=self._dense_tendon_jacobians(tendon_values),
            contact_jacobians=jacobians, spring_torque=-self._stiffness * (q - self._rest),
            at_lower_limit=q <= self._ranges[:, 0] + limit_tolerance,
            at_upper_limit=q >= self._ranges[:, 1] - limit_tolerance)

    def contact_clearances(self, joint_values: FloatArray, *, base_pose: Pose,
                           contact_bodies: Sequence[str], contact_points: FloatArray,
                           ) -> FloatArray:
        """(k,) [m]: how far each contact point lies outside its body, at least.

        The distance from the point (world frame) to the nearest bounding sphere of the body's
        geoms (MuJoCo's ``geom_rbound``), 0 inside one: a lower bound of its distance to the
        body, so a point on the body's surface gives 0 and a positive value means the point is
        not on the body at this posture. NaN for a body without geoms.
        """
        model, data = self._model, self._data
        self._place(np.asarray(joint_values, dtype=float), base_pose)
        points = np.asarray(contact_points, dtype=float).reshape(-1, 3)
        geom_body = np.asarray(model.geom_bodyid)
        clearances = np.full(len(contact_bodies), np.nan)
        for k, name in enumerate(contact_bodies):
            geoms = np.flatnonzero(geom_body == self.body_id(name))
            if geoms.size:
                gaps = (np.linalg.norm(data.geom_xpos[geoms] - points[k], axis=1)
                        - model.geom_rbound[geoms])
                clearances[k] = max(float(gaps.min()), 0.0)
        return clearances

    def _place(self, joint_values: FloatArray, base_pose: Pose) -> None:
        """Pose the base and the joints (nv,) and run MuJoCo's forward kinematics."""
        views = self._views
        views.body_pos[self._base_id] = base_pose.position
        views.body_quat[self._base_id] = base_pose.quaternion
        views.qpos[:] = joint_values
        mujoco.mj_kinematics(self._model, self._data)

    def _dense_tendon_jacobians(self, values: FloatArray) -> FloatArray:
        """(B, n_tendon, nv) from B copies (B, size) of MuJoCo's ``ten_J`` storage."""
        model = self._model
        batch = values.shape[0]
        if self._tendon_pattern is None:  # MuJoCo < 3.3 stores ten_J dense
            return values.reshape(batch, model.ntendon, model.nv)
        rows, columns, flat = self._tendon_pattern
        dense = np.zeros((batch, model.ntendon, model.nv))
        dense[:, rows, columns] = values[:, flat]
        return dense

    def _sparse_tendon_pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(row, column, index into ten_J) of MuJoCo's fixed sparse tendon-Jacobian pattern."""
        model = self._model
        if not hasattr(model, "ten_J_rownnz"):
            return None
        nnz = np.asarray(model.ten_J_rownnz)
        rows = np.repeat(np.arange(model.ntendon), nnz)
        offsets = np.arange(rows.size) - np.repeat(np.cumsum(nnz) - nnz, nnz)
        flat = np.repeat(np.asarray(model.ten_J_rowadr), nnz) + offsets
        return rows, np.asarray(model.ten_J_colind)[flat], flat


@dataclass(frozen=True, slots=True)
class _MuJoCoViews:
    """numpy views of the MuJoCo buffers the kinematics writes and reads."""

    body_pos: FloatArray
    body_quat: FloatArray
    qpos: FloatArray
    ten_j: FloatArray


def _builtin_hint(path: Path) -> str:
    """Where a missing hand file is named like a built-in hand: how to get that hand."""
    from underact.model.builtin_hands import BUILTIN_HANDS

    name = str(path)
    if name not in BUILTIN_HANDS:
        return ""
    return (f" ({name!r} is a built-in hand: load_hand({name!r}) in Python; "
            f"'underact hand {name} --mjcf {name}.xml' writes its MJCF)")


def _read_only(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


def _text_data(model: mujoco.MjModel, index: int) -> str:
    start = int(model.text_adr[index])
    size = int(model.text_size[index])
    raw = bytes(model.text_data[start:start + size])
    return raw.split(b"\x00", 1)[0].decode()


_Edits = tuple[tuple[tuple[tuple[str, str], float], ...], tuple[tuple[str, float], ...]]


def _merge_edits(edits: _Edits, coefficients: Mapping[tuple[str, str], float],
                 stiffness: Mapping[str, float]) -> _Edits:
    merged_coefficients = dict(edits[0]) | {(t, j): float(v) for (t, j), v in
                                            coefficients.items()}
    merged_stiffness = dict(edits[1]) | {j: float(v) for j, v in stiffness.items()}
    return (tuple(sorted(merged_coefficients.items())), tuple(sorted(merged_stiffness.items())))


def _hand_variant(base: Hand, edits: _Edits) -> Hand:
    return base.with_parameters(tendon_coefficients=dict(edits[0]), stiffness=dict(edits[1]))


_UNPICKLED = threading.local()  # per thread: a Hand's MjData is scratch space of one thread


def _hand_from_xml(xml: str, source: str) -> Hand:
    """Unpickle a hand; the same MJCF in the same thread gives the same (immutable) Hand.

    Workers receive the hand with every task; compiling its MJCF each time cost more than some
    tasks' work.
    """
    hands: dict[tuple[str, str], Hand] = _UNPICKLED.__dict__.setdefault("hands", {})
    key = (hashlib.sha256(xml.encode()).hexdigest(), source)
    hand = hands.get(key)
    if hand is None:
        if len(hands) >= 8:
            hands.clear()
        hand = hands[key] = Hand.from_xml_string(xml, source=source)
    return hand
