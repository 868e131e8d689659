"""Static pictures of grasps, closings and pools: matplotlib (Agg), headless, no GL, no display.

Frames and units
----------------
Everything is drawn in the **world frame**, which is also the object frame (pools record grasps
there, :mod:`underact.model.scene`); axes are in metres [m], equally scaled.

* hand: every drawable geom of the MuJoCo model (box, sphere, capsule, cylinder, ellipsoid,
  mesh) at the grasp posture, the base body posed by the grasp's ``base_pose``;
* object: its collision parts (object frame = world), else only its centre of mass (a star);
* contact i: point p_i (dot), normal n_i from the hand **into** the object (line of length
  ``0.4 ρ``), linearised friction cone: the m edges ``p_i + 0.25 ρ (n_i + μ_i t_ik)`` with the
  analysis' tangents (:func:`underact.mechanics.frames.compute_contact_frames`), apex at p_i;
* with a result: arrows of the contact forces c_i [N] (the force the hand applies to the object,
  world), tail at p_i, tip ``p_i + s c_i``; the residual object force [N] at the centre of mass,
  tail there, tip ``com + s f``. The scale s [m/N] is one for all arrows of a picture (default:
  the longest arrow is ρ long) and is printed in the title. ρ is the object's characteristic
  length [m]. Verdict colours: stable green, unbalanced orange, slip red, indeterminate magenta.

Pixel sizes (at :data:`DPI` = 100 dots per inch, never cropped): :func:`render_grasp` ``size``
(default 960 × 720 px); :func:`plot_closing_snapshots` 320 × 320 px per panel, up to 5 panels a
row; :func:`plot_pool_statistics` 1200 × 480 px. Files are written to a temporary name in the
target folder, then moved into place (``Path.replace``).
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from underact.analysis.result import EquilibriumResult, Verdict
from underact.atomic import discard_temporary
from underact.exceptions import InputError, ModelError, ProblemDefinitionError
from underact.mechanics.frames import compute_contact_frames
from underact.model.collision import CollisionPart
from underact.model.grasp import Grasp
from underact.model.pose import Pose, quaternion_to_matrix
from underact.typed import FloatArray, IntArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D

    from underact.analysis.closing import ClosingTrace
    from underact.model.hand import Hand

__all__ = ["DPI", "VERDICT_COLOURS", "ZERO_FORCE_REL", "ForceArrows", "Surface",
           "compute_cone_edges", "compute_force_arrows", "compute_hand_surfaces",
           "compute_part_surfaces", "plot_closing_snapshots", "plot_pool_statistics",
           "primitive_triangles", "render_grasp"]

DPI = 100
"""Dots per inch of every figure: a figure of W × H px is W/100 × H/100 in."""
ZERO_FORCE_REL = 1e-9
"""A force is drawn when its norm exceeds this fraction of the result's actuation scale F."""
VERDICT_COLOURS = {Verdict.STABLE: "#2ca02c", Verdict.UNBALANCED: "#ff7f0e",
                   Verdict.SLIP: "#d62728", Verdict.INDETERMINATE: "#c000c0"}
CONE_LENGTH_RHO = 0.25  # cone axis length / ρ
NORMAL_LENGTH_RHO = 0.4  # drawn normal length / ρ
_SEGMENTS = 16  # facets around a revolved primitive's axis
_ARC = 5  # profile points per quarter circle
_HAND_ALPHA, _OBJECT_ALPHA = 0.85, 0.3
_PANEL_PX, _PANEL_COLUMNS = 320, 5
_HAND_FOCUS = 1.3  # closing panels: a cube 1.3 × the hand's largest extent, around the hand
_POOL_PX = (1200, 480)
_VIEW = (20.0, -60.0)  # (elevation, azimuth) [deg]


@dataclass(frozen=True, slots=True, kw_only=True)
class Surface:
    """One triangulated shape to draw.

    Attributes
    ----------
    triangles
        (f, 3, 3) float, [m], world frame: corners of each triangle.
    rgba
        (4,) float in [0, 1]: colour.
    """

    triangles: FloatArray
    rgba: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class ForceArrows:
    """The arrows :func:`render_grasp` draws for a result (module docstring).

    Attributes
    ----------
    contact_index
        (n,) int: the contacts whose force is drawn (finite, norm > ``ZERO_FORCE_REL · F``).
    tails
        (n, 3) float, [m], world: the contact points.
    tips
        (n, 3) float, [m], world: ``tails + scale · contact_forces[contact_index]``.
    residual_tails, residual_tips
        (r, 3) float, [m], world, r = 1 when the residual force is drawn, else 0: the centre of
        mass and ``com + scale · residual_force``.
    scale
        s [m/N] > 0 (0 when nothing is drawn).
    """

    contact_index: IntArray
    tails: FloatArray
    tips: FloatArray
    residual_tails: FloatArray
    residual_tips: FloatArray
    scale: float


# ---------------------------------------------------------------------- geometry (pure numpy)
def _revolve(profile: FloatArray) -> FloatArray:
    """(f, 3, 3) outward-wound triangles of the profile (n, 2) = (r, z), z rising, about z."""
    phi = np.linspace(0.0, 2.0 * np.pi, _SEGMENTS + 1)
    grid = np.zeros((len(profile), _SEGMENTS + 1, 3))
    grid[..., 0] = profile[:, :1] * np.cos(phi)
    grid[..., 1] = profile[:, :1] * np.sin(phi)
    grid[..., 2] = profile[:, 1:]
    a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]
    triangles = np.concatenate([np.stack((a, b, c), axis=2).reshape(-1, 3, 3),
                                np.stack((a, c, d), axis=2).reshape(-1, 3, 3)])
    area = np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0],
                                   triangles[:, 2] - triangles[:, 0]), axis=1)
    kept: FloatArray = triangles[area > 1e-12 * max(float(np.abs(profile).max()), 1e-300) ** 2]
    return kept


def _arc(radius: float, z: float, start: float, stop: float) -> FloatArray:
    angle = np.linspace(start, stop, _ARC + 1)
    return np.stack((radius * np.cos(angle), z + radius * np.sin(angle)), axis=1)


def _box(half: FloatArray) -> FloatArray:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = np.array([corners[[q[0], q[i], q[i + 1]]] for q in quads for i in (1, 2)])
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    inward = np.einsum("fk,fk->f", normals, triangles.mean(axis=1)) < 0
    triangles[inward] = triangles[inward][:, ::-1]
    return triangles


def primitive_triangles(kind: str, size: Sequence[float] | FloatArray) -> FloatArray:
    """Triangles of a MuJoCo primitive in its own frame (MuJoCo's geom size conventions).

    Parameters
    ----------
    kind
        ``box`` (half-extents), ``sphere`` (r), ``ellipsoid`` (radii), ``cylinder`` or
        ``capsule`` ((r, half length) along z).
    size
        [m], as MuJoCo's ``geom_size`` (extra entries are ignored).

    Returns
    -------
    FloatArray
        (f, 3, 3) float, [m], part frame, wound outwards.

    Raises
    ------
    InputError
        Another kind.
    """
    s = np.asarray(size, dtype=float)
    quarter = np.pi / 2
    if kind == "box":
        return _box(s[:3])
    if kind in ("sphere", "ellipsoid"):
        unit = _revolve(np.concatenate([_arc(1.0, 0.0, -quarter, 0.0),
                                        _arc(1.0, 0.0, 0.0, quarter)[1:]]))
        return np.asarray(unit * (s[:3] if kind == "ellipsoid" else s[0]), dtype=float)
    if kind == "cylinder":
        r, h = s[0], s[1]
        return _revolve(np.array([[0.0, -h], [r, -h], [r, h], [0.0, h]]))
    if kind == "capsule":
        r, h = s[0], s[1]
        return _revolve(np.concatenate([_arc(r, -h, -quarter, 0.0), _arc(r, h, 0.0, quarter)]))
    raise InputError(f"cannot draw a {kind!r} shape; drawable primitives: box, sphere, "
                     "ellipsoid, cylinder, capsule")


def _posed(triangles: FloatArray, rotation: FloatArray, position: FloatArray) -> FloatArray:
    return np.asarray(triangles @ np.asarray(rotation).T + position, dtype=float)


def compute_hand_surfaces(hand: Hand, joint_values: FloatArray, base_pose: Pose
                          ) -> list[Surface]:
    """The hand's drawable geoms at a posture (planes, height fields and invisible geoms skipped).

    Runs ``mj_kinematics`` on a fresh ``MjData`` with the base pose written to the base body
    (the model's previous base pose is restored afterwards).

    Parameters
    ----------
    hand
        The hand.
    joint_values
        (nv,) float, [rad | m], MuJoCo nv order (e.g. ``hand.joint_vector(grasp.joint_values)``).
    base_pose
        Pose of the base body in the world.

    Returns
    -------
    list[Surface]
        One per drawn geom, world frame, coloured by the geom's ``rgba``.

    Raises
    ------
    ModelError
        ``joint_values`` is not (nv,).
    """
    import mujoco

    q = np.asarray(joint_values, dtype=float)
    if q.shape != (hand.nv,):
        raise ModelError(f"joint_values must have shape ({hand.nv},), got {q.shape}")
    model = hand.mj_model
    data = mujoco.MjData(model)
    base = hand.body_id(hand.base_body)
    saved = (model.body_pos[base].copy(), model.body_quat[base].copy())
    try:
        model.body_pos[base], model.body_quat[base] = base_pose.position, base_pose.quaternion
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
    finally:
        model.body_pos[base], model.body_quat[base] = saved
    kinds = {int(getattr(mujoco.mjtGeom, f"mjGEOM_{name.upper()}")): name
             for name in ("sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh")}
    surfaces = []
    for g in range(model.ngeom):
        local = _geom_triangles(model, g, kinds.get(int(model.geom_type[g])))
        rgba = np.array(model.geom_rgba[g], dtype=float)
        if local is None or rgba[3] <= 0:
            continue
        triangles = _posed(local, np.asarray(data.geom_xmat[g]).reshape(3, 3), data.geom_xpos[g])
        surfaces.append(Surface(triangles=triangles, rgba=rgba))
    return surfaces


def _geom_triangles(model: Any, g: int, kind: str | None) -> FloatArray | None:
    """(f, 3, 3) [m], geom frame, of MuJoCo geom g of ``kind``; None: not drawable."""
    if kind is None:
        return None
    if kind != "mesh":
        return primitive_triangles(kind, model.geom_size[g])
    mesh = int(model.geom_dataid[g])
    vertex0, face0 = int(model.mesh_vertadr[mesh]), int(model.mesh_faceadr[mesh])
    vertices = np.asarray(model.mesh_vert[vertex0:vertex0 + int(model.mesh_vertnum[mesh])])
    faces = np.asarray(model.mesh_face[face0:face0 + int(model.mesh_facenum[mesh])])
    return np.asarray(vertices[faces], dtype=float)


def compute_part_surfaces(parts: Sequence[CollisionPart], *,
                          rgba: Sequence[float] = (0.3, 0.5, 0.9, 1.0)) -> list[Surface]:
    """Triangles of an object's collision parts, object frame (= world)."""
    colour = np.asarray(rgba, dtype=float)
    surfaces = []
    for part in parts:
        if part.kind == "mesh" and part.vertices is not None and part.faces is not None:
            triangles = np.asarray(part.vertices[part.faces], dtype=float)
        else:
            triangles = _posed(primitive_triangles(part.kind, part.size),
                               quaternion_to_matrix(part.quaternion), part.position)
        surfaces.append(Surface(triangles=triangles, rgba=colour))
    return surfaces


def compute_cone_edges(grasp: Grasp, *, length: float, num_edges: int = 8) -> FloatArray:
    """(k, m, 3) float, [m], world: far ends ``p_i + length (n_i + μ_i t_ik)`` of the cone edges.

    ``t_ik = cos φ_k t1 + sin φ_k t2``, ``φ_k = 2πk/m``, the analysis' tangents; the apex is p_i.
    """
    frames = compute_contact_frames(grasp.contact_normals, grasp.base_pose.rotation)
    phi = 2.0 * np.pi * np.arange(num_edges) / num_edges
    tangents = (np.cos(phi)[None, :, None] * frames[:, None, :, 1]
                + np.sin(phi)[None, :, None] * frames[:, None, :, 2])
    edges = frames[:, None, :, 0] + grasp.contact_mu[:, None, None] * tangents
    return np.asarray(grasp.contact_points[:, None, :] + length * edges, dtype=float)


def compute_force_arrows(grasp: Grasp, result: EquilibriumResult, *,
                         force_scale: float | None = None) -> ForceArrows:
    """Tails and tips of the force arrows of a result (module docstring).

    Parameters
    ----------
    grasp
        The analysed grasp (contact points, centre of mass, ρ).
    result
        Its result: ``contact_forces`` (k, 3) [N], world; ``residual_force`` (3,) [N], world.
    force_scale
        s [m/N] > 0; None: the longest drawn arrow is ρ long.

    Raises
    ------
    ProblemDefinitionError
        The result has another number of contacts than the grasp, or a bad ``force_scale``.
    """
    forces = np.asarray(result.contact_forces, dtype=float)
    if forces.shape != grasp.contact_points.shape:
        raise ProblemDefinitionError(f"result {result.grasp_id!r} has {len(forces)} contact "
                                     f"forces, grasp {grasp.id!r} has {len(grasp.contacts)} "
                                     "contacts")
    threshold = ZERO_FORCE_REL * result.actuation_scale
    magnitude = np.linalg.norm(forces, axis=1)
    shown = np.flatnonzero(np.isfinite(magnitude) & (magnitude > threshold))
    residual = np.asarray(result.residual_force, dtype=float)
    residual_norm = float(np.linalg.norm(residual))
    has_residual = bool(np.isfinite(residual_norm) and residual_norm > threshold)
    longest = max([*magnitude[shown].tolist(), residual_norm if has_residual else 0.0, 0.0])
    if force_scale is None:
        scale = grasp.object.rho / longest if longest > 0 else 0.0
    elif math.isfinite(force_scale) and force_scale > 0:
        scale = float(force_scale)
    else:
        raise ProblemDefinitionError(f"force_scale must be finite and > 0 m/N, got "
                                     f"{force_scale!r}")
    tails = np.array(grasp.contact_points[shown], dtype=float).reshape(-1, 3)
    com = np.array(grasp.object.center_of_mass, dtype=float).reshape(1, 3)[:int(has_residual)]
    return ForceArrows(contact_index=shown, tails=tails, tips=tails + scale * forces[shown],
                       residual_tails=com, residual_tips=com + scale * residual[None, :],
                       scale=scale)


# ---------------------------------------------------------------------- drawing
def _new_figure(size: tuple[int, int]) -> Figure:
    from matplotlib.figure import Figure

    width, height = (int(v) for v in size)
    if not (100 <= width <= 10000 and 100 <= height <= 10000):
        raise InputError(f"figure size must be 100 to 10000 px each way, got {size!r}")
    return Figure(figsize=(width / DPI, height / DPI), dpi=DPI)


def _add_3d(figure: Figure, *args: int) -> Axes3D:
    axes = figure.add_subplot(*args, projection="3d", computed_zorder=False)
    axes.view_init(elev=_VIEW[0], azim=_VIEW[1])
    return cast("Axes3D", axes)


def _draw_surfaces(axes: Axes3D, surfaces: Sequence[Surface], alpha: float) -> None:
    from matplotlib.colors import LightSource
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    for surface in surfaces:
        colour = (*surface.rgba[:3].tolist(), alpha)
        axes.add_collection3d(Poly3DCollection(
            surface.triangles, facecolors=colour, linewidths=0.0, shade=True,
            lightsource=LightSource(azdeg=225, altdeg=50), zorder=1))


def _draw_segments(axes: Axes3D, starts: FloatArray, ends: FloatArray, colour: str,
                   width: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    if len(starts):
        axes.add_collection3d(Line3DCollection(np.stack((starts, ends), axis=1), colors=colour,
                                               linewidths=width, zorder=4))


def _draw_contacts(axes: Axes3D, points: FloatArray, normals: FloatArray, rho: float) -> None:
    axes.scatter(points[:, 0], points[:, 1], points[:, 2], color="black", s=14, zorder=5,
                 depthshade=False)
    _draw_segments(axes, points, points + NORMAL_LENGTH_RHO * rho * normals, "black", 1.0)


def _draw_cones(axes: Axes3D, grasp: Grasp) -> None:
    tips = compute_cone_edges(grasp, length=CONE_LENGTH_RHO * grasp.object.rho)
    apexes = np.repeat(grasp.contact_points[:, None, :], tips.shape[1], axis=1)
    _draw_segments(axes, apexes.reshape(-1, 3), tips.reshape(-1, 3), "tab:gray", 0.6)
    _draw_segments(axes, tips.reshape(-1, 3), np.roll(tips, -1, axis=1).reshape(-1, 3),
                   "tab:gray", 0.6)


def _draw_arrows(axes: Axes3D, tails: FloatArray, tips: FloatArray, colour: str,
                 width: float) -> None:
    if len(tails):
        vectors = tips - tails
        axes.quiver(tails[:, 0], tails[:, 1], tails[:, 2], vectors[:, 0], vectors[:, 1],
                    vectors[:, 2], color=colour, linewidths=width, arrow_length_ratio=0.2,
                    zorder=6)


def _bounds(surfaces: Sequence[Surface], *points: FloatArray, scale: float = 1.1) -> FloatArray:
    """(2, 3) [m]: low and high corners of a cube around everything given.

    The cube is ``scale`` × the largest extent wide (default: a 5 % margin each side).
    """
    clouds = [s.triangles.reshape(-1, 3) for s in surfaces]
    clouds += [np.asarray(p, dtype=float).reshape(-1, 3) for p in points]
    every = np.concatenate(clouds) if clouds else np.zeros((1, 3))
    every = every[np.all(np.isfinite(every), axis=1)]
    low, high = every.min(axis=0), every.max(axis=0)
    half = 0.5 * scale * max(float(np.max(high - low)), 1e-3)
    centre = 0.5 * (low + high)
    return np.stack((centre - half, centre + half))


def _cropped(surfaces: Sequence[Surface], bounds: FloatArray) -> list[Surface]:
    """The surfaces without their triangles that have no corner inside ``bounds`` (2, 3)."""
    kept = []
    for surface in surfaces:
        inside = np.all((surface.triangles >= bounds[0]) & (surface.triangles <= bounds[1]),
                        axis=2).any(axis=1)
        if inside.any():
            kept.append(Surface(triangles=surface.triangles[inside], rgba=surface.rgba))
    return kept


def _set_bounds(axes: Axes3D, bounds: FloatArray, fontsize: float = 10.0) -> None:
    """Equal scaling: the same cube of limits [m] on the three axes."""
    axes.set_xlim(bounds[0, 0], bounds[1, 0])
    axes.set_ylim(bounds[0, 1], bounds[1, 1])
    axes.set_zlim(bounds[0, 2], bounds[1, 2])
    axes.set_box_aspect((1.0, 1.0, 1.0))
    for name, setter in zip("xyz", (axes.set_xlabel, axes.set_ylabel, axes.set_zlabel),
                            strict=True):
        setter(f"{name} [m]", fontsize=fontsize)
    axes.tick_params(labelsize=0.8 * fontsize)
    if fontsize < 8:  # small panels: fewer ticks, or their labels run into each other
        from matplotlib.ticker import MaxNLocator

        for axis in (axes.xaxis, axes.yaxis, axes.zaxis):
            axis.set_major_locator(MaxNLocator(4))


def _save(figure: Figure, path: str | Path) -> None:
    """Write the PNG at its fixed pixel size under a temporary name, then move it into place."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise InputError(f"{path}: pictures are written as PNG; give a name ending in .png")
    if not path.parent.is_dir():
        raise InputError(f"{path}: the folder {path.parent} does not exist")
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        figure.savefig(temporary, format="png", dpi=DPI)
        temporary.replace(path)
    except OSError as err:
        raise InputError(f"{path}: cannot write the picture: {err.strerror or err}") from err
    finally:
        discard_temporary(temporary)


# ---------------------------------------------------------------------- figures
def render_grasp(hand: Hand, grasp: Grasp, path: str | Path, *,
                 result: EquilibriumResult | None = None,
                 object_parts: Sequence[CollisionPart] | None = None,
                 size: tuple[int, int] = (960, 720), title: str | None = None,
                 force_scale: float | None = None) -> None:
    """Draw one grasp in 3-D (module docstring) and write a PNG of exactly ``size`` pixels.

    Parameters
    ----------
    hand
        The hand the grasp is for.
    grasp
        Posture, base pose, contacts and object reference point (world frame).
    path
        PNG to write (atomically).
    result
        Its equilibrium result: adds force arrows and the verdict colour; None: geometry only.
    object_parts
        The object's collision parts, object frame (= world); None: the centre of mass only.
    size
        (width, height) [px], 100 to 10000 each; the figure is width/100 × height/100 in.
    title
        Figure title; default the grasp id (and the verdict).
    force_scale
        Arrow scale [m/N]; None: the longest arrow is ρ long.

    Raises
    ------
    InputError
        A bad size, a missing output folder, unknown joints (``ModelError``), a result that does
        not match the grasp (``ProblemDefinitionError``).
    """
    q = hand.joint_vector(grasp.joint_values, what=f"grasp {grasp.id!r}")
    surfaces = compute_hand_surfaces(hand, q, grasp.base_pose)
    parts = compute_part_surfaces(object_parts or ())
    arrows = None if result is None else compute_force_arrows(grasp, result,
                                                              force_scale=force_scale)
    figure = _new_figure(size)
    axes = _add_3d(figure, 1, 1, 1)
    _draw_surfaces(axes, surfaces, _HAND_ALPHA)
    _draw_surfaces(axes, parts, _OBJECT_ALPHA)
    com = grasp.object.center_of_mass
    axes.scatter([com[0]], [com[1]], [com[2]], marker="*", s=80, color="black", zorder=5,
                 depthshade=False)
    _draw_contacts(axes, grasp.contact_points, grasp.contact_normals, grasp.object.rho)
    _draw_cones(axes, grasp)
    extra: list[FloatArray] = [grasp.contact_points, com]
    colour = "black"
    if arrows is not None and result is not None:
        colour = VERDICT_COLOURS[result.verdict]
        _draw_arrows(axes, arrows.tails, arrows.tips, colour, 1.8)
        _draw_arrows(axes, arrows.residual_tails, arrows.residual_tips, "tab:purple", 2.2)
        extra += [arrows.tips, arrows.residual_tips]
    _set_bounds(axes, _bounds([*surfaces, *parts], *extra))
    axes.set_title(title or _grasp_title(grasp, result, arrows), color=colour)
    figure.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.92)
    _save(figure, path)


def _grasp_title(grasp: Grasp, result: EquilibriumResult | None,
                 arrows: ForceArrows | None) -> str:
    if result is None or arrows is None:
        return f"grasp {grasp.id} (geometry only)"
    if arrows.scale == 0:
        forces = "no contact forces"
    else:
        forces = f"contact forces, arrows {arrows.scale * 1e3:.3g} mm/N"
        if len(arrows.residual_tails):
            forces += "; residual force at the centre of mass in purple"
    residual = (f", |w| = {result.residual_norm:.3g} N" if np.isfinite(result.residual_norm)
                else "")  # a slip has no balanced forces, hence no residual
    return f"grasp {grasp.id}: {result.verdict.value}{residual}\n{forces}"


def plot_closing_snapshots(hand: Hand, scene_parts: Sequence[CollisionPart],
                           trace: ClosingTrace, path: str | Path, *,
                           title: str | None = None) -> None:
    """One small 3-D panel per contact event of a closing, then the final posture.

    Each panel shows the hand at the snapshot's joint values (base at ``trace.base_pose``), the
    object parts, and the contacts detected there (points and normals, world frame), and is
    titled with its force fraction s. All panels share one view and one cube of axis limits,
    centred on the hand (object triangles wholly outside it are left out, so a large object
    does not shrink the hand to a few pixels).
    The PNG is 320 px per panel column (up to 5 columns) by 320 px per row.

    Parameters
    ----------
    hand
        The closing hand (geometry and joint order of the trace).
    scene_parts
        The object's collision parts, object frame (= world).
    trace
        :class:`~underact.analysis.closing.ClosingTrace`.
    path
        PNG to write (atomically).
    title
        Figure title; default "underactuated closing".

    Raises
    ------
    InputError
        A missing output folder.
    """
    snapshots = (*trace.events, trace.final)
    labels = [f"event {i + 1}: {e.ramp:.0%} force" for i, e in enumerate(trace.events)]
    labels.append(f"final: {trace.final.ramp:.0%} force")
    columns = min(len(snapshots), _PANEL_COLUMNS)
    rows = math.ceil(len(snapshots) / columns)
    hands = [compute_hand_surfaces(hand, s.joint_values, trace.base_pose) for s in snapshots]
    bounds = _bounds([s for h in hands for s in h], scale=_HAND_FOCUS)
    parts = _cropped(compute_part_surfaces(scene_parts), bounds)
    figure = _new_figure((_PANEL_PX * columns, _PANEL_PX * rows))
    rho = float(np.max(bounds[1] - bounds[0])) / 4
    for index, (snapshot, surfaces) in enumerate(zip(snapshots, hands, strict=True)):
        axes = _add_3d(figure, rows, columns, index + 1)
        _draw_surfaces(axes, surfaces, _HAND_ALPHA)
        _draw_surfaces(axes, parts, _OBJECT_ALPHA)
        if snapshot.contacts:
            _draw_contacts(axes, np.array([c.point for c in snapshot.contacts]),
                           np.array([c.normal for c in snapshot.contacts]), rho)
        _set_bounds(axes, bounds, fontsize=6.0)
        axes.set_title(labels[index], fontsize=8)
    figure.suptitle(title or "underactuated closing", fontsize=9)
    _save(figure, path)


def plot_pool_statistics(epsilons: Sequence[float] | FloatArray,
                         contacts_per_grasp: Sequence[int] | IntArray, path: str | Path, *,
                         title: str) -> None:
    """Two panels: a histogram of the grasps' ε and a bar chart of their contact counts.

    The PNG is 1200 × 480 px (12 × 4.8 in at 100 dpi).

    Parameters
    ----------
    epsilons
        (N,) float ≥ 0, dimensionless: Ferrari–Canny ε of each grasp (0 without closure).
    contacts_per_grasp
        (M,) int ≥ 0: number of contacts of each grasp.
    path
        PNG to write (atomically).
    title
        Figure title.

    Raises
    ------
    InputError
        A negative or non-finite ε, a negative or non-integer count, a missing output folder.
    """
    eps = np.asarray(epsilons, dtype=float).ravel()
    counts = np.asarray(contacts_per_grasp).ravel()
    if not np.all(np.isfinite(eps) & (eps >= 0)):
        raise InputError("epsilons must be finite and ≥ 0")
    if counts.size and not (np.all(counts == np.round(counts)) and counts.min() >= 0):
        raise InputError("contacts_per_grasp must be integers ≥ 0")
    figure = _new_figure(_POOL_PX)
    left, right = figure.subplots(1, 2)
    if eps.size:
        left.hist(eps, bins=min(30, max(5, int(np.sqrt(eps.size)))), color="tab:blue")
    left.set(xlabel="ε (Ferrari–Canny) [-]", ylabel="grasps", title=f"ε of {eps.size} grasps")
    values, numbers = np.unique(counts.astype(int), return_counts=True)
    right.bar(values, numbers, color="tab:green")
    right.set(xlabel="contacts per grasp", ylabel="grasps",
              title=f"contacts of {counts.size} grasps")
    right.set_xticks(values.tolist())
    figure.suptitle(title)
    figure.tight_layout()
    _save(figure, path)
