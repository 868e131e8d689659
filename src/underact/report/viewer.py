"""Interactive 3-D viewer (viser, in a browser): browse a pool, filter by verdict, scrub a closing.

What is drawn is what :mod:`underact.report.render` draws, from the same geometry functions, in
the **world frame** (= object frame) in metres: the hand at the grasp posture, the object's
collision parts, the contact points, normals (hand into object, ``0.4 ρ`` long), friction-cone
edges, and with a result the contact-force arrows and the residual object force, coloured by
verdict (:data:`~underact.report.render.VERDICT_COLOURS`).

:func:`grasp_drawing` is the pure-numpy part (tested without a browser); :class:`PoolViewer` puts
drawings into a :class:`viser.ViserServer` and adds the controls:

* **verdict** filter (all, or one verdict present in the results) and a **grasp** slider over the
  grasps it keeps;
* **forces**, **friction cones** and **object** toggles;
* **closing**: the underactuated closing of the hand from the grasp's palm pose
  (:func:`~underact.analysis.closing.trace_closing`, with the hand's own springs and tendons or
  the design's values below, i.e. the posture of that design) traced on request, and a
  **closing step** slider to scrub it; contact events are listed with their force fraction s;
* **design** (with a design space): one slider per parameter (moment arms as torque ratios,
  stiffnesses, …) and a button that closes again with those values, to see how a design changes
  the pre-contact shape and the closing (:meth:`PoolViewer.set_design`).

The server binds ``127.0.0.1`` unless told otherwise (``host="0.0.0.0"`` shares it on the
network) and needs no internet: viser serves its own client.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from underact.analysis.result import EquilibriumResult, Verdict
from underact.exceptions import InputError
from underact.model.collision import CollisionPart
from underact.model.grasp import Grasp
from underact.report.render import (
    CONE_LENGTH_RHO,
    VERDICT_COLOURS,
    Surface,
    compute_cone_edges,
    compute_force_arrows,
    compute_hand_surfaces,
    compute_part_surfaces,
)
from underact.typed import FloatArray, IntArray

if TYPE_CHECKING:
    from underact.analysis.closing import ClosingTrace
    from underact.design.design_file import DesignSpace
    from underact.model.hand import Hand

__all__ = ["DEFAULT_HOST", "GraspDrawing", "PoolViewer", "grasp_drawing", "surface_mesh"]

_VIEW_DIRECTION = np.array([1.0, -1.0, 0.8]) / np.linalg.norm([1.0, -1.0, 0.8])  # from the scene

DEFAULT_HOST = "127.0.0.1"
NORMAL_LENGTH_RHO = 0.4  # normal line length / ρ (as the static pictures)
_GEOMETRY_COLOUR = (90, 110, 140)  # contacts and cones of a grasp without a result
_ALL = "all"


@dataclass(frozen=True, slots=True, kw_only=True)
class GraspDrawing:
    """Everything drawn for one grasp, world frame, metres.

    Attributes
    ----------
    hand, object
        Surfaces (triangles (f, 3, 3) [m] and rgba) of the hand at the posture and of the object.
    contact_points
        (k, 3) [m].
    normal_segments, cone_segments, force_segments, residual_segments
        (n, 2, 3) [m]: segment ends. Normals ``p_i → p_i + 0.4 ρ n_i``; cone edges from p_i;
        forces ``p_i → p_i + s c_i`` and the residual ``com → com + s f`` (one scale s [m/N],
        :func:`~underact.report.render.compute_force_arrows`; none without a result).
    colour
        (r, g, b) 0–255: the verdict's colour, or a neutral grey-blue without a result.
    caption
        Markdown: id, object, verdict and residual.
    """

    hand: tuple[Surface, ...]
    object: tuple[Surface, ...]
    contact_points: FloatArray
    normal_segments: FloatArray
    cone_segments: FloatArray
    force_segments: FloatArray
    residual_segments: FloatArray
    colour: tuple[int, int, int]
    caption: str


def grasp_drawing(hand: Hand, grasp: Grasp, *, result: EquilibriumResult | None = None,
                  object_parts: Sequence[CollisionPart] | None = None,
                  joint_values: FloatArray | None = None, friction_edges: int = 8
                  ) -> GraspDrawing:
    """The drawing of one grasp (module docstring).

    Parameters
    ----------
    hand
        The hand.
    grasp
        The grasp (posture, palm pose, contacts, object).
    result
        Its analysis; None: geometry only.
    object_parts
        The object's collision parts, world frame; None: the object is not drawn.
    joint_values
        (nv,) [rad | m]: draw the hand at this posture instead (a closing step); the grasp's
        contacts and forces are then left out, they belong to the grasp's own posture.
    friction_edges
        Cone edges drawn per contact.

    Raises
    ------
    ProblemDefinitionError
        The result has another number of contacts than the grasp.
    """
    own_posture = joint_values is None
    q = hand.joint_vector(grasp.joint_values) if joint_values is None else joint_values
    rho = grasp.object.rho
    points = grasp.contact_points if own_posture else np.zeros((0, 3))
    normals = grasp.contact_normals if own_posture else np.zeros((0, 3))
    none = np.zeros((0, 2, 3))
    forces, residual = none, none
    if result is not None and own_posture:
        arrows = compute_force_arrows(grasp, result)
        forces = np.stack((arrows.tails, arrows.tips), axis=1)
        residual = np.stack((arrows.residual_tails, arrows.residual_tips), axis=1)
    cones = none
    if own_posture and len(points):
        edges = compute_cone_edges(grasp, length=CONE_LENGTH_RHO * rho, num_edges=friction_edges)
        cones = np.stack((np.repeat(points, friction_edges, axis=0), edges.reshape(-1, 3)),
                         axis=1)
    return GraspDrawing(
        hand=tuple(compute_hand_surfaces(hand, q, grasp.base_pose)),
        object=tuple(compute_part_surfaces(object_parts)) if object_parts else (),
        contact_points=np.asarray(points, dtype=float),
        normal_segments=np.stack((points, points + NORMAL_LENGTH_RHO * rho * normals), axis=1),
        cone_segments=cones, force_segments=forces, residual_segments=residual,
        colour=_colour(result), caption=_caption(grasp, result))


def surface_mesh(surface: Surface) -> tuple[FloatArray, IntArray]:
    """Vertices (3f, 3) [m] and faces (f, 3) of a surface's triangles (corners not shared)."""
    triangles = np.asarray(surface.triangles, dtype=float).reshape(-1, 3, 3)
    return triangles.reshape(-1, 3), np.arange(triangles.shape[0] * 3).reshape(-1, 3)


def _colour(result: EquilibriumResult | None) -> tuple[int, int, int]:
    if result is None:
        return _GEOMETRY_COLOUR
    code = VERDICT_COLOURS[result.verdict].lstrip("#")
    red, green, blue = (int(code[i:i + 2], 16) for i in (0, 2, 4))
    return red, green, blue


def _caption(grasp: Grasp, result: EquilibriumResult | None) -> str:
    lines = [f"**{grasp.id}** on `{grasp.object.name}`, {len(grasp.contacts)} contacts"]
    if result is None:
        lines.append("not analysed (geometry only)")
    elif np.isfinite(result.residual_norm):
        lines.append(f"verdict **{result.verdict.value}**, residual wrench "
                     f"{result.residual_norm:.3g} N")
    else:
        lines.append(f"verdict **{result.verdict.value}** (no equilibrium force exists)")
    return "  \n".join(lines)


def _verdict_label(result: EquilibriumResult | None) -> str:
    return "not analysed" if result is None else result.verdict.value


class PoolViewer:
    """A browser viewer of the grasps of one hand (module docstring).

    Parameters
    ----------
    hand
        The hand.
    grasps
        The grasps to browse, in order.
    results
        One result (or None) per grasp; None: geometry only.
    object_parts
        The object's parts for a grasp (world frame), or None when it cannot be found; default:
        no object drawn, and no closing.
    host, port
        Where the server listens; ``127.0.0.1`` by default (this machine only). viser moves to
        the next free port when ``port`` is taken: see :attr:`port`.
    friction_edges
        Cone edges drawn per contact.
    design
        A design space of ``hand`` (:func:`~underact.design.design_file.load_design`): the panel
        then has one slider per parameter, and closings use the hand with those values
        (:meth:`set_design`). They start at the hand's own values
        (:func:`~underact.design.linear_design.design_values`).

    Raises
    ------
    InputError
        viser is not installed (``pip install 'underact[view]'``), no grasps, results that
        do not match the grasps, or a design space that names what the hand does not have.
    """

    def __init__(self, hand: Hand, grasps: Sequence[Grasp], *,
                 results: Sequence[EquilibriumResult | None] | None = None,
                 object_parts: Callable[[Grasp], Sequence[CollisionPart] | None] | None = None,
                 host: str = DEFAULT_HOST, port: int = 8080, friction_edges: int = 8,
                 design: DesignSpace | None = None) -> None:
        from underact.design.linear_design import design_values

        viser = _import_viser()
        if not grasps:
            raise InputError("nothing to view: no grasps")
        self.hand, self.grasps = hand, tuple(grasps)
        self.design = design
        self.design_values = design_values(hand, design) if design is not None else ()
        self.closing_hand = hand  # the hand with the design's values: what closings use
        self.results = tuple(results) if results is not None else (None,) * len(self.grasps)
        if len(self.results) != len(self.grasps):
            raise InputError(f"{len(self.results)} results for {len(self.grasps)} grasps")
        self._parts = object_parts or (lambda grasp: None)
        self._edges = friction_edges
        self.verdict = _ALL  # the filter's choice
        self.shown: tuple[int, ...] = tuple(range(len(self.grasps)))  # indices the filter keeps
        self.current = 0  # index into ``grasps``
        self.trace: ClosingTrace | None = None
        self.drawing: GraspDrawing | None = None
        _check_listenable(host)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._handles: dict[str, Any] = {}
        self._controls()
        self.show(0)
        self._frame_camera()

    # ------------------------------------------------------------------ state
    @property
    def host(self) -> str:
        """The address the server listens on."""
        return str(self.server.get_host())

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """Where to point a browser."""
        return f"http://{self.host}:{self.port}"

    @property
    def verdicts(self) -> tuple[str, ...]:
        """The filter's choices: ``all`` and the verdicts present, in a fixed order."""
        present = {_verdict_label(r) for r in self.results}
        order = [v.value for v in Verdict] + ["not analysed"]
        return (_ALL, *(v for v in order if v in present))

    def filter(self, verdict: str) -> tuple[int, ...]:
        """Keep the grasps with ``verdict`` (or ``all``); shows the first of them.

        Raises
        ------
        InputError
            A verdict none of the grasps has.
        """
        if verdict not in self.verdicts:
            raise InputError(f"no grasp has verdict {verdict!r}; choose one of "
                             f"{', '.join(self.verdicts)}")
        self.verdict = verdict
        self.shown = tuple(i for i, r in enumerate(self.results)
                           if verdict == _ALL or _verdict_label(r) == verdict)
        slider = self._gui["grasp"]
        with self.server.atomic():
            slider.max = max(len(self.shown) - 1, 0)
            slider.value = 0
            slider.disabled = len(self.shown) < 2
        if self._gui["verdict"].value != verdict:
            self._gui["verdict"].value = verdict
        self.show(0)
        return self.shown

    def show(self, position: int) -> None:
        """Draw grasp ``shown[position]`` at its own posture (any traced closing is dropped)."""
        if not 0 <= position < len(self.shown):
            raise InputError(f"grasp position {position} is outside 0..{len(self.shown) - 1}")
        self.current = self.shown[position]
        self.trace = None
        grasp = self.grasps[self.current]
        self._draw(grasp_drawing(self.hand, grasp, result=self.results[self.current],
                                 object_parts=self._parts(grasp),
                                 friction_edges=self._edges))
        self._gui["closing step"].disabled = True
        self._gui["events"].content = ""

    def set_grasps(self, grasps: Sequence[Grasp], *,
                   results: Sequence[EquilibriumResult | None] | None = None,
                   object_parts: Callable[[Grasp], Sequence[CollisionPart] | None] | None = None,
                   ) -> None:
        """Browse other grasps (of the same hand) from now on; shows the first of them.

        Raises
        ------
        InputError
            No grasps, or results that do not match them.
        """
        if not grasps:
            raise InputError("nothing to view: no grasps")
        shown = tuple(results) if results is not None else (None,) * len(grasps)
        if len(shown) != len(grasps):
            raise InputError(f"{len(shown)} results for {len(grasps)} grasps")
        self.grasps, self.results = tuple(grasps), shown
        self._parts = object_parts or (lambda grasp: None)
        with self.server.atomic():
            self._gui["summary"].content = self._summary_text()
            self._gui["verdict"].options = self.verdicts
        self.filter(_ALL)

    def set_design(self, values: Sequence[float]) -> None:
        """Close with the design's parameters at ``values`` (file order) from now on.

        A traced closing is traced again with them.

        Raises
        ------
        InputError
            No design space was given, the wrong number of values, or one outside its bounds.
        """
        from underact.design.linear_design import design_variant

        if self.design is None:
            raise InputError("no design space: give the viewer one (underact view --design)")
        self.closing_hand = design_variant(self.hand, self.design, [float(v) for v in values])
        self.design_values = tuple(float(v) for v in values)
        for parameter, value in zip(self.design.parameters, self.design_values, strict=True):
            slider = self._gui[f"design/{parameter.name}"]
            if slider.value != value:
                slider.value = value
        if self.trace is not None:
            self.trace_closing()

    def trace_closing(self, force: float | None = None) -> ClosingTrace:
        """Close the hand from the current grasp's palm pose; scrub it after.

        The hand has the design's values (:meth:`set_design`), else its own.

        Parameters
        ----------
        force
            [N], the closing force ``a_max`` (default
            :func:`~underact.analysis.closing.closing_force`).

        Raises
        ------
        InputError
            The grasp's object parts are unknown (a closing needs the object).
        ModelError
            A joint without a spring (no quasistatic closing).
        """
        from underact.analysis.closing import (
            TendonClosingSettings,
            TendonMechanism,
        )
        from underact.analysis.closing import (
            trace_closing as run_closing,
        )
        from underact.model.scene import Scene

        grasp = self.grasps[self.current]
        parts = self._parts(grasp)
        if not parts:
            raise InputError(f"grasp {grasp.id!r}: its object's shape is unknown, so the hand "
                             "cannot be closed on it")
        scene = Scene(self.closing_hand, parts, object_name=grasp.object.name)
        self.trace = run_closing(scene, grasp.base_pose, TendonMechanism(self.closing_hand),
                                 force=force,
                                 settings=TendonClosingSettings(record_trajectory=True))
        assert self.trace.trajectory is not None
        steps = len(self.trace.trajectory[0])
        slider = self._gui["closing step"]
        with self.server.atomic():
            slider.max = max(steps - 1, 1)
            slider.value = steps - 1
            slider.disabled = False
        self._gui["events"].content = _design_text(self.design, self.design_values) \
            + _events_text(self.trace)
        self.scrub(steps - 1)
        return self.trace

    def scrub(self, step: int) -> None:
        """Draw step ``step`` of the traced closing (0: rest posture; last: full force)."""
        if self.trace is None or self.trace.trajectory is None:
            raise InputError("no closing traced: call trace_closing() first")
        ramps, postures = self.trace.trajectory
        step = min(max(int(step), 0), len(ramps) - 1)
        grasp = self.grasps[self.current]
        drawing = grasp_drawing(self.closing_hand, grasp, object_parts=self._parts(grasp),
                                joint_values=postures[step], friction_edges=self._edges)
        self._draw(drawing, caption=f"{drawing.caption}  \nclosing step {step}: "
                                    f"s = {ramps[step]:.3f}")

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()

    # ------------------------------------------------------------------ drawing
    def _summary_text(self) -> str:
        counts = {v: sum(_verdict_label(r) == v for r in self.results)
                  for v in self.verdicts[1:]}
        return (f"**underact** — {len(self.grasps)} grasps: "
                + ", ".join(f"{n} {v}" for v, n in counts.items()))

    def _controls(self) -> None:
        gui = self.server.gui
        self._gui: dict[str, Any] = {"summary": gui.add_markdown(self._summary_text())}
        self._gui |= {
            "verdict": gui.add_dropdown("verdict", self.verdicts, initial_value=_ALL),
            "grasp": gui.add_slider("grasp", 0, max(len(self.grasps) - 1, 1), 1, 0,
                                    disabled=len(self.grasps) < 2),
            "caption": gui.add_markdown(""),
            "forces": gui.add_checkbox("forces", True),
            "cones": gui.add_checkbox("friction cones", True),
            "object": gui.add_checkbox("object", True),
        }
        with gui.add_folder("closing"):
            self._gui["trace"] = gui.add_button("trace the closing")
            self._gui["closing step"] = gui.add_slider("closing step", 0, 1, 1, 0,
                                                       disabled=True)
            self._gui["events"] = gui.add_markdown("")
        if self.design is not None:
            with gui.add_folder("design"):
                for parameter, value in zip(self.design.parameters, self.design_values,
                                            strict=True):
                    self._gui[f"design/{parameter.name}"] = gui.add_slider(
                        parameter.name, parameter.low, parameter.high,
                        (parameter.high - parameter.low) / 100 or 1.0, value)
                self._gui["apply design"] = gui.add_button("close with this design")
            self._gui["apply design"].on_click(lambda _: self._on_design())
        self._gui["verdict"].on_update(lambda _: self._on_verdict())
        self._gui["grasp"].on_update(lambda _: self._on_grasp())
        self._gui["trace"].on_click(lambda _: self.trace_closing())
        self._gui["closing step"].on_update(
            lambda _: self.scrub(int(self._gui["closing step"].value)))
        for name in ("forces", "cones", "object"):
            self._gui[name].on_update(lambda _: self._apply_visibility())

    def _frame_camera(self) -> None:
        """Aim the opening view (and Reset View) at the first grasp, from 2 × its size away."""
        assert self.drawing is not None
        corners = [s.triangles.reshape(-1, 3) for s in (*self.drawing.hand, *self.drawing.object)]
        points = np.concatenate(corners) if corners else np.zeros((1, 3))
        low, high = points.min(axis=0), points.max(axis=0)
        centre, size = 0.5 * (low + high), max(float(np.max(high - low)), 1e-3)
        camera = self.server.initial_camera
        camera.look_at = centre
        camera.position = centre + 2.0 * size * _VIEW_DIRECTION
        camera.near = size / 100

    def _on_design(self) -> None:
        assert self.design is not None
        self.set_design([float(self._gui[f"design/{p.name}"].value)
                         for p in self.design.parameters])
        if self.trace is None:
            self.trace_closing()

    def _on_verdict(self) -> None:
        chosen = str(self._gui["verdict"].value)
        if chosen != self.verdict:  # not the echo of filter() setting the dropdown
            self.filter(chosen)

    def _on_grasp(self) -> None:
        position = int(self._gui["grasp"].value)
        if position < len(self.shown) and self.shown[position] != self.current:
            self.show(position)

    def _draw(self, drawing: GraspDrawing, caption: str | None = None) -> None:
        scene = self.server.scene
        self.drawing = drawing
        with self.server.atomic():
            for handle in self._handles.values():
                handle.remove()
            self._handles = {}
            for group, surfaces in (("hand", drawing.hand), ("object", drawing.object)):
                for i, surface in enumerate(surfaces):
                    vertices, faces = surface_mesh(surface)
                    rgba = np.asarray(surface.rgba, dtype=float)
                    self._handles[f"{group}/{i}"] = scene.add_mesh_simple(
                        f"/{group}/{i}", vertices, faces,
                        color=tuple(int(255 * c) for c in rgba[:3]),
                        opacity=float(rgba[3]) if group == "hand" else 0.6,
                        side="double")
            self._segments("normals", drawing.normal_segments, drawing.colour, 0.0015)
            self._segments("cones", drawing.cone_segments, drawing.colour, 0.0006)
            self._segments("forces", drawing.force_segments, drawing.colour, 0.003)
            self._segments("residual", drawing.residual_segments, (0, 0, 0), 0.004)
            if len(drawing.contact_points):
                self._handles["contacts"] = scene.add_point_cloud(
                    "/contacts", drawing.contact_points.astype(np.float32), drawing.colour,
                    point_size=0.006, point_shape="circle")
            self._gui["caption"].content = caption or drawing.caption
        self._apply_visibility()

    def _segments(self, name: str, segments: FloatArray, colour: tuple[int, int, int],
                  thickness: float) -> None:
        if len(segments):
            self._handles[name] = self.server.scene.add_line_segments(
                f"/{name}", segments.astype(np.float32), colour, thickness=thickness)

    def _apply_visibility(self) -> None:
        toggles = {"forces": ("forces", "residual"), "cones": ("cones",), "object": ("object",)}
        for control, groups in toggles.items():
            visible = bool(self._gui[control].value)
            for key, handle in self._handles.items():
                if key.split("/")[0] in groups:
                    handle.visible = visible


def _design_text(design: DesignSpace | None, values: Sequence[float]) -> str:
    if design is None:
        return ""
    return "design: " + ", ".join(f"{p.name} = {v:.4g}" for p, v in zip(
        design.parameters, values, strict=True)) + "  \n"


def _events_text(trace: ClosingTrace) -> str:
    if not trace.events:
        return "no contact events: the hand closed without touching"
    return "  \n".join(f"event {i}: s = {event.ramp:.3f}, {', '.join(event.touched) or '—'} "
                       f"touched ({len(event.contacts)} contacts)"
                       for i, event in enumerate(trace.events))


def _import_viser() -> Any:
    try:
        import viser
    except ImportError as err:
        raise InputError("the viewer needs viser: pip install 'underact[view]'") from err
    return viser


def _check_listenable(host: str) -> None:
    """Refuse a host this machine cannot listen on (viser would try port after port forever).

    Raises
    ------
    InputError
        Naming the host and the system's reason.
    """
    import socket

    try:
        family = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)[0][0]
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            probe.bind((host, 0))
    except OSError as err:
        raise InputError(f"--host {host}: cannot serve on this address "
                         f"({err.strerror or err}); use 127.0.0.1, 0.0.0.0 or one of this "
                         "machine's addresses") from err
