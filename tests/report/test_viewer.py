"""The browser viewer: drawings against closed forms, a real viser server on 127.0.0.1, the CLI."""

from __future__ import annotations

import socket
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

import underact
from underact.analysis.closing import TendonMechanism
from underact.analysis.result import EquilibriumResult, Verdict
from underact.exceptions import InputError
from underact.model.collision import CollisionPart
from underact.model.demo import demo_hand_xml
from underact.model.grasp import Grasp
from underact.model.grasp_file import save_grasps
from underact.model.hand import Hand

pytest.importorskip("viser")

from underact.report.viewer import (  # noqa: E402  (after the skip: viser is an extra)
    NORMAL_LENGTH_RHO,
    PoolViewer,
    grasp_drawing,
    surface_mesh,
)

# a cylinder under the demo gripper: its fingers touch it while closing (as test_render.py)
CYLINDER = (CollisionPart(kind="cylinder", size=(0.018, 0.03), position=np.array([0, 0, -0.04]),
                          quaternion=np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])),)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture
def viewer(demo: tuple[Hand, list[Grasp]], results: list[EquilibriumResult]):  # type: ignore[no-untyped-def]
    hand, grasps = demo
    shown = PoolViewer(hand, grasps, results=results, object_parts=lambda grasp: CYLINDER,
                       port=free_port())
    yield shown
    shown.close()


# ---------------------------------------------------------------------- drawings (no server)
def test_drawing_segments_are_the_closed_forms(demo: tuple[Hand, list[Grasp]],
                                               results: list[EquilibriumResult]) -> None:
    hand, grasps = demo
    for grasp, result in zip(grasps, results, strict=True):
        drawing = grasp_drawing(hand, grasp, result=result, friction_edges=6)
        rho, points = grasp.object.rho, grasp.contact_points
        np.testing.assert_allclose(drawing.normal_segments[:, 0], points)
        np.testing.assert_allclose(drawing.normal_segments[:, 1] - points,
                                   NORMAL_LENGTH_RHO * rho * grasp.contact_normals, atol=1e-15)
        # every cone edge leaves its contact point at atan(μ) from the normal
        apex, ends = drawing.cone_segments[:, 0], drawing.cone_segments[:, 1]
        normals = np.repeat(grasp.contact_normals, 6, axis=0)
        mu = np.repeat(grasp.contact_mu, 6)
        edge = (ends - apex) / np.linalg.norm(ends - apex, axis=1)[:, None]
        np.testing.assert_allclose(np.arccos(np.einsum("ij,ij->i", edge, normals)),
                                   np.arctan(mu), atol=1e-9)
        np.testing.assert_allclose(apex, np.repeat(points, 6, axis=0))
        if result.verdict is Verdict.SLIP:
            continue  # no equilibrium forces to draw
        # force arrows: parallel to the contact forces, one scale, the longest ρ long
        vectors = drawing.force_segments[:, 1] - drawing.force_segments[:, 0]
        forces = np.asarray(result.contact_forces)
        drawn = np.linalg.norm(forces, axis=1) > 1e-9 * result.actuation_scale
        scales = np.linalg.norm(vectors, axis=1) / np.linalg.norm(forces[drawn], axis=1)
        np.testing.assert_allclose(scales, scales[0])
        lengths = [*np.linalg.norm(vectors, axis=1),
                   *np.linalg.norm(np.diff(drawing.residual_segments, axis=1)[:, 0], axis=1)]
        assert max(lengths) == pytest.approx(rho)
        np.testing.assert_allclose(np.cross(vectors, forces[drawn]), 0.0, atol=1e-12)


def test_drawing_colours_by_verdict_and_captions(demo: tuple[Hand, list[Grasp]],
                                                 results: list[EquilibriumResult]) -> None:
    hand, grasps = demo
    colours = {r.verdict: grasp_drawing(hand, g, result=r).colour
               for g, r in zip(grasps, results, strict=True)}
    assert colours[Verdict.STABLE] == (0x2C, 0xA0, 0x2C)
    assert colours[Verdict.SLIP] == (0xD6, 0x27, 0x28)
    plain = grasp_drawing(hand, grasps[0])
    assert "not analysed" in plain.caption and len(plain.force_segments) == 0
    assert grasps[0].id in plain.caption


def test_a_closing_step_draws_the_hand_only_and_meshes_are_the_triangles(
        demo: tuple[Hand, list[Grasp]]) -> None:
    hand, grasps = demo
    rest = TendonMechanism(hand).rest
    drawing = grasp_drawing(hand, grasps[0], joint_values=rest, object_parts=CYLINDER)
    assert len(drawing.contact_points) == len(drawing.cone_segments) == 0
    assert len(drawing.object) == 1
    for surface in drawing.hand:
        vertices, faces = surface_mesh(surface)
        np.testing.assert_array_equal(vertices[faces], surface.triangles)


# ---------------------------------------------------------------------- the server
def test_serves_its_client_on_localhost_only(viewer: PoolViewer) -> None:
    assert viewer.host == "127.0.0.1"
    with urllib.request.urlopen(viewer.url, timeout=10) as response:
        assert response.status == 200
        assert b"<html" in response.read().lower()


def test_filters_by_verdict_and_browses(viewer: PoolViewer,
                                        results: list[EquilibriumResult]) -> None:
    verdicts = [r.verdict.value for r in results]
    assert set(viewer.verdicts) == {"all", *verdicts}
    for verdict in set(verdicts):
        kept = viewer.filter(verdict)
        assert kept == tuple(i for i, v in enumerate(verdicts) if v == verdict)
        assert viewer.current == kept[0]
        assert viewer.drawing is not None
        assert viewer.grasps[kept[0]].id in viewer.drawing.caption
    everything = viewer.filter("all")
    viewer.show(len(everything) - 1)
    assert viewer.current == len(verdicts) - 1
    with pytest.raises(InputError, match="no grasp has verdict 'indeterminate'"):
        viewer.filter("indeterminate")
    with pytest.raises(InputError, match="outside"):
        viewer.show(len(everything))


def test_scrubs_the_closing_from_the_palm_pose(viewer: PoolViewer,
                                               demo: tuple[Hand, list[Grasp]]) -> None:
    hand = demo[0]
    with pytest.raises(InputError, match="no closing traced"):
        viewer.scrub(0)
    trace = viewer.trace_closing()
    assert trace.events  # the fingers meet the cylinder
    assert trace.trajectory is not None
    ramps, postures = trace.trajectory
    np.testing.assert_array_equal(postures[0], TendonMechanism(hand).rest)  # spring rest
    viewer.scrub(0)
    assert viewer.drawing is not None and "s = 0.000" in viewer._gui["caption"].content
    at_rest = [s.triangles for s in viewer.drawing.hand]
    viewer.scrub(len(ramps) - 1)
    closed = [s.triangles for s in viewer.drawing.hand]
    moved = [not np.allclose(a, b) for a, b in zip(at_rest, closed, strict=True)]
    assert any(moved) and not all(moved)  # the links close, the palm stays
    assert "event 0" in viewer._gui["events"].content
    viewer.show(0)  # back to the grasp: its posture, the closing dropped
    assert viewer.trace is None


def test_closing_needs_the_object(demo: tuple[Hand, list[Grasp]]) -> None:
    hand, grasps = demo
    shown = PoolViewer(hand, grasps, port=free_port())
    try:
        with pytest.raises(InputError, match="shape is unknown"):
            shown.trace_closing()
        assert shown.verdicts == ("all", "not analysed")
    finally:
        shown.close()


def test_rejects_no_grasps_and_mismatched_results(demo: tuple[Hand, list[Grasp]],
                                                  results: list[EquilibriumResult]) -> None:
    hand, grasps = demo
    with pytest.raises(InputError, match="no grasps"):
        PoolViewer(hand, [], port=free_port())
    with pytest.raises(InputError, match="2 results for 3 grasps"):
        PoolViewer(hand, grasps, results=results[:2], port=free_port())


# ---------------------------------------------------------------------- the CLI
def test_cli_serves_analysed_grasps_then_stops(tmp_path: Path) -> None:
    from underact.cli.view_cmd import EPILOG, view

    hand_path, grasps_path = tmp_path / "gripper.xml", tmp_path / "grasps.json"
    hand_path.write_text(demo_hand_xml(), encoding="utf-8")
    save_grasps(grasps_path, underact.load_demo()[1], hand_path=hand_path.name)
    app = typer.Typer()
    app.command("view", epilog=EPILOG)(view)
    app.command("unused")(lambda: None)
    port = free_port()
    answers: list[int] = []

    def fetch() -> None:  # while the command serves
        for _ in range(100):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=2) as page:
                    answers.append(page.status)
                    return
            except OSError:
                time.sleep(0.1)

    probe = threading.Thread(target=fetch)
    probe.start()
    result = CliRunner().invoke(app, ["view", str(hand_path), str(grasps_path), "--port",
                                      str(port), "--tendon-force", "hand=20", "--backend",
                                      "nnls", "--serve-seconds", "4"])
    probe.join()
    assert result.exit_code == 0, result.stderr
    assert f"http://127.0.0.1:{port}" in result.stderr and "3 grasps" in result.stderr
    assert answers == [200]


def test_palm_pose_of_demo_grasps_is_the_identity(demo: tuple[Hand, list[Grasp]]) -> None:
    # the closing test closes from the grasps' palm pose onto CYLINDER, placed for the identity
    assert demo[1]
    for grasp in demo[1]:
        np.testing.assert_allclose(grasp.base_pose.position, np.zeros(3))
        quaternion = np.asarray(grasp.base_pose.quaternion)  # (w, x, y, z), up to sign
        np.testing.assert_allclose(quaternion * np.sign(quaternion[0]), [1.0, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------- a design's closing
def test_design_sliders_close_the_hand_as_the_mjcf_built_with_those_values() -> None:
    from underact.analysis.closing import TendonClosingSettings, trace_closing
    from underact.design.sweep_builtin import builtin_sweep, sdm_design_space
    from underact.design.sweep_replay import replay
    from underact.model.objects import get_object
    from underact.model.scene import Scene
    from underact.model.sdm_hand import sdm_hand_xml

    spec = builtin_sweep("sdm", grid="torque_ratio=0.6,stiffness_ratio=0.5",
                         approaches_per_object=4, objects=("glass",))
    grasp = replay(spec, 0, 0).grasp
    assert grasp is not None
    parts = get_object("glass").collision_parts()
    hand = Hand.from_xml_string(sdm_hand_xml())  # torque ratio 0.6, stiffness ratio 0.5
    shown = PoolViewer(hand, [grasp], object_parts=lambda _: parts, port=free_port(),
                       design=sdm_design_space())
    try:
        np.testing.assert_allclose(shown.design_values, (0.6, 0.5), rtol=1e-12)
        before = shown.trace_closing()
        shown.set_design([0.2, 1.0])  # re-traces the shown closing with the new design
        assert shown.trace is not None and shown.trace is not before
        assert "torque_ratio = 0.2, stiffness_ratio = 1" in shown._gui["events"].content
        built = Hand.from_xml_string(sdm_hand_xml(torque_ratio=0.2, stiffness_ratio=1.0))
        expected = trace_closing(Scene(built, parts, object_name=grasp.object.name),
                                 grasp.base_pose, TendonMechanism(built),
                                 settings=TendonClosingSettings(record_trajectory=True))
        assert shown.trace.trajectory is not None and expected.trajectory is not None
        np.testing.assert_allclose(shown.trace.trajectory[1], expected.trajectory[1],
                                   atol=1e-9)
        assert not np.allclose(before.final.joint_values, shown.trace.final.joint_values)
        with pytest.raises(InputError, match="'torque_ratio' = 1.5 is outside"):
            shown.set_design([1.5, 0.5])
        shown.show(0)  # the panel's button: the sliders' values, then a closing traced
        shown._gui["design/torque_ratio"].value = 0.8
        shown._on_design()
        assert shown.design_values == (0.8, 1.0) and shown.trace is not None
    finally:
        shown.close()
    plain = PoolViewer(hand, [grasp], port=free_port())
    try:
        with pytest.raises(InputError, match="no design space"):
            plain.set_design([0.6, 0.5])
    finally:
        plain.close()


def test_cli_names_a_bad_design_file(tmp_path: Path) -> None:
    from underact.cli.view_cmd import view

    hand_path, grasps_path = tmp_path / "gripper.xml", tmp_path / "grasps.json"
    hand_path.write_text(demo_hand_xml(), encoding="utf-8")
    save_grasps(grasps_path, underact.load_demo()[1], hand_path=hand_path.name)
    design = tmp_path / "design.toml"
    design.write_text('[[parameter]]\nname = "arm"\nkind = "moment_arm"\n'
                      'entries = [["hand", "no_such_joint"]]\nmin = 0.001\nmax = 0.01\n',
                      encoding="utf-8")
    app = typer.Typer()
    app.command("view")(view)
    app.command("unused")(lambda: None)
    result = CliRunner().invoke(app, ["view", str(hand_path), str(grasps_path), "--design",
                                      str(design), "--port", str(free_port()),
                                      "--serve-seconds", "0"])
    assert result.exit_code == 1
    assert "design.toml: parameter 'arm'" in result.stderr and "no_such_joint" in result.stderr


def test_the_opening_view_frames_the_first_grasp(viewer: PoolViewer) -> None:
    assert viewer.drawing is not None
    corners = np.concatenate([s.triangles.reshape(-1, 3)
                              for s in (*viewer.drawing.hand, *viewer.drawing.object)])
    low, high = corners.min(axis=0), corners.max(axis=0)
    size = float(np.max(high - low))
    camera = viewer.server.initial_camera
    np.testing.assert_allclose(camera.look_at, 0.5 * (low + high), atol=1e-12)
    assert np.linalg.norm(camera.position - camera.look_at) == pytest.approx(2 * size)
    assert camera.near < 0.05 * size  # nothing of a centimetre-scale hand is clipped


def test_set_grasps_swaps_the_browsed_set(viewer: PoolViewer, demo: tuple[Hand, list[Grasp]],
                                          results: list[EquilibriumResult]) -> None:
    grasps = demo[1]
    viewer.set_grasps(grasps[1:], results=results[1:])
    assert viewer.grasps == tuple(grasps[1:]) and viewer.shown == (0, 1)
    assert f"{len(grasps) - 1} grasps" in viewer._gui["summary"].content
    assert tuple(viewer._gui["verdict"].options) == viewer.verdicts
    with pytest.raises(InputError, match="no grasps"):
        viewer.set_grasps([])
    with pytest.raises(InputError, match="1 results for 2 grasps"):
        viewer.set_grasps(grasps[1:], results=results[:1])


def test_a_host_this_machine_cannot_serve_on_is_refused_at_once() -> None:
    from underact.report.viewer import _check_listenable

    _check_listenable("127.0.0.1")
    with pytest.raises(InputError, match=r"--host 192\.0\.2\.1: cannot serve on this address"):
        _check_listenable("192.0.2.1")  # TEST-NET-1 (RFC 5737): assigned to no machine
