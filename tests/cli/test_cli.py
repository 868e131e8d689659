"""The ``underact`` command line, through ``typer.testing.CliRunner``.

Typer's runner keeps stdout and stderr apart (``result.stdout`` / ``result.stderr``), so the
JSON on stdout is parsed as is. Exit codes (cli/main.py): 0 ran, 1 an underact error without a
traceback, 2 usage, 3 ``--fail-on-unstable`` with a non-stable grasp.
"""

from __future__ import annotations

import dataclasses
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner, Result

import underact
from underact.cli.main import app
from underact.model.demo import demo_hand_xml
from underact.model.grasp_file import save_grasps

VERDICTS = {"stable", "unbalanced", "slip"}
REQUIRED_KEYS = {"id", "verdict", "residual_force", "residual_torque", "tendon_tensions",
                 "contacts", "solver", "status"}
CONTACT_KEYS = {"body", "normal_force", "tangential_force"}
COMMANDS = ["analyze", "demo", "hand", "backends", "optimize", "sweep", "search", "render",
            "report"]


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The demo gripper and grasps, written with the library (not with the ``demo`` command)."""
    folder = tmp_path_factory.mktemp("demo files")
    hand_path, grasps_path = folder / "gripper.xml", folder / "grasps.json"
    hand_path.write_text(demo_hand_xml(), encoding="utf-8")
    save_grasps(grasps_path, underact.load_demo()[1], hand_path=hand_path.name)
    return hand_path, grasps_path


def _run(runner: CliRunner, *args: object) -> Result:
    return runner.invoke(app, [str(a) for a in args])


def _json(result: Result) -> list[dict[str, Any]]:
    assert result.exit_code == 0, (result.stdout, result.stderr)
    document = json.loads(result.stdout)
    assert isinstance(document, list)
    return document


def _assert_clean_error(result: Result, *words: str) -> None:
    """Exit 1, a one-line message on stderr, no traceback, nothing raised past the boundary."""
    assert result.exit_code == 1, (result.stdout, result.stderr, result.exception)
    assert isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    assert result.stderr.startswith("error: "), result.stderr
    for word in words:
        assert word in result.stderr, f"{word!r} not in {result.stderr!r}"


def _grasp_file_document(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def _coactuation_ratios(hand_xml: str) -> dict[str, float]:
    """Tendon ratios of the ``hand`` actuator, read from the MJCF text itself."""
    root = ET.fromstring(hand_xml)
    text = root.find("./custom/text[@name='underact:coactuation:hand']")
    assert text is not None
    pairs = (item.split(":") for item in text.attrib["data"].split())
    return {tendon: float(ratio) for tendon, ratio in pairs}


def _assert_entry_shape(entry: dict[str, Any]) -> None:
    assert REQUIRED_KEYS <= set(entry), sorted(REQUIRED_KEYS - set(entry))
    assert isinstance(entry["id"], str)
    assert entry["verdict"] in VERDICTS
    for key in ("residual_force", "residual_torque"):
        vector = entry[key]
        assert isinstance(vector, list) and len(vector) == 3
        assert all(v is None or isinstance(v, float | int) for v in vector)
    assert isinstance(entry["tendon_tensions"], dict)
    assert all(isinstance(k, str) for k in entry["tendon_tensions"])
    assert isinstance(entry["contacts"], list) and entry["contacts"]
    for contact in entry["contacts"]:
        assert CONTACT_KEYS <= set(contact)
        assert isinstance(contact["body"], str)
        assert contact["normal_force"] is None or isinstance(contact["normal_force"], float)
        assert len(contact["tangential_force"]) == 3
    assert isinstance(entry["solver"], str)
    assert isinstance(entry["status"], str)


def _api_verdicts(actuation: Any) -> dict[str, str]:
    hand, grasps = underact.load_demo()
    return {g.id: underact.analyze_grasp(hand, g, actuation=actuation).verdict.value
            for g in grasps}


# ----------------------------------------------------------------------------- demo


def test_demo_writes_both_files(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "demo out"
    result = _run(runner, "demo", "--out", out)
    assert result.exit_code == 0, result.stderr
    hand_file, grasp_file = out / "planar_gripper.xml", out / "grasps.json"
    assert hand_file.is_file() and grasp_file.is_file()
    hand = underact.Hand.from_file(hand_file)
    grasps = underact.load_grasps(grasp_file)
    assert grasps.hand_path == hand_file.resolve()
    assert [g.id for g in grasps.grasps] == [g.id for g in underact.load_demo()[1]]
    assert set(hand.actuator_names) == {"hand"}


def test_demo_reruns_over_its_own_files_but_not_over_a_users(runner: CliRunner,
                                                              tmp_path: Path) -> None:
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "grasps.json").write_text('{"my": "precious"}\n')
    result = runner.invoke(app, ["demo", "--out", str(mine)])
    assert result.exit_code == 1 and "not written by 'underact demo'" in result.stderr
    assert (mine / "grasps.json").read_text() == '{"my": "precious"}\n'
    assert not (mine / "planar_gripper.xml").exists()


def test_a_grasp_of_another_hand_names_the_file_grasp_and_field(runner: CliRunner,
                                                                 tmp_path: Path) -> None:
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    grasps = tmp_path / "grasps.json"
    document = json.loads(grasps.read_text())
    document["grasps"][1]["contacts"][0]["body"] = "left_3"
    grasps.write_text(json.dumps(document))
    for command in (["analyze", "-t", "hand=20"], ["render", "--grasp",
                                                   document["grasps"][1]["id"],
                                                   "--out", str(tmp_path / "g.png")]):
        result = runner.invoke(app, [command[0], str(tmp_path / "planar_gripper.xml"),
                                     str(grasps), *command[1:]])
        assert result.exit_code == 1, result.output
        assert (f"grasps.json: grasps[1] ({document['grasps'][1]['id']!r}): contacts[0].body "
                "'left_3' is not a body of") in result.stderr, result.stderr


def test_a_joint_value_outside_its_range_is_warned_about(runner: CliRunner,
                                                         tmp_path: Path) -> None:
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    grasps = tmp_path / "grasps.json"
    document = json.loads(grasps.read_text())
    document["grasps"][0]["joints"]["left_j2"] = 5.0
    grasps.write_text(json.dumps(document))
    result = runner.invoke(app, ["analyze", str(tmp_path / "planar_gripper.xml"), str(grasps),
                                 "-t", "hand=20"])
    assert result.exit_code == 0, result.output
    hand = underact.Hand.from_file(tmp_path / "planar_gripper.xml")
    low, high = hand.joint_ranges[hand.joint_names.index("left_j2")]
    assert ("1 problem(s) with a posture the hand cannot take" in result.stderr
            and f"grasps[0] ('envelope_palm') left_j2 = 5 outside [{low:.4g}, {high:.4g}]"
            in result.stderr), result.stderr


def test_a_contact_point_off_its_link_is_warned_about(runner: CliRunner,
                                                      tmp_path: Path) -> None:
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    grasps, hand_file = tmp_path / "grasps.json", tmp_path / "planar_gripper.xml"
    clean = runner.invoke(app, ["analyze", str(hand_file), str(grasps), "-t", "hand=20"])
    assert clean.exit_code == 0 and "warning" not in clean.stderr, clean.stderr
    document = json.loads(grasps.read_text())
    document["grasps"][0]["contacts"][0]["point"] = [5.0, 5.0, 5.0]
    grasps.write_text(json.dumps(document))
    result = runner.invoke(app, ["analyze", str(hand_file), str(grasps), "-t", "hand=20"])
    assert result.exit_code == 0, result.output
    assert "1 problem(s) with a posture the hand cannot take" in result.stderr, result.stderr
    assert result.stderr.count("warning") == 1  # the CLI's check; the analysis does not repeat
    off = int(result.stderr.split("contacts[0] ")[1].split(" mm")[0])
    assert off > 8000  # (5, 5, 5) m is 8.7 m from the origin, the hand within 0.2 m of it


def test_demo_json_has_the_documented_shape(runner: CliRunner, tmp_path: Path) -> None:
    document = _json(_run(runner, "demo", "--out", tmp_path, "--json"))
    _, grasps = underact.load_demo()
    assert [entry["id"] for entry in document] == [g.id for g in grasps]
    ratios = _coactuation_ratios(demo_hand_xml())
    for entry, grasp in zip(document, grasps, strict=True):
        _assert_entry_shape(entry)
        assert [c["body"] for c in entry["contacts"]] == [c.body for c in grasp.contacts]
        # demo pulls `hand` with 20 N; tendon i carries ratio_i × 20 N
        assert entry["tendon_tensions"] == pytest.approx({t: 20.0 * r for t, r in
                                                          ratios.items()})
        # the demo uses the default backend: the fastest installed exact one
        from underact.solvers import resolve_backend_name

        assert entry["solver"] == resolve_backend_name("auto")


def test_demo_json_residuals_match_the_contact_forces(runner: CliRunner, tmp_path: Path) -> None:
    """Recompose the residual wrench from the per-contact forces and the grasp file geometry."""
    document = _json(_run(runner, "demo", "--out", tmp_path, "--json"))
    grasps = _grasp_file_document(tmp_path / "grasps.json")["grasps"]
    checked = 0
    for entry, grasp in zip(document, grasps, strict=True):
        if entry["verdict"] == "slip":
            assert entry["residual_force"] == [None, None, None]
            continue
        center = np.array(grasp["object"]["center_of_mass"])
        force = np.zeros(3)
        torque = np.zeros(3)
        for contact, geometry in zip(entry["contacts"], grasp["contacts"], strict=True):
            assert contact["normal_force"] >= -1e-9
            f = contact["normal_force"] * np.array(geometry["normal"]) + np.array(
                contact["tangential_force"])
            force += f
            torque += np.cross(np.array(geometry["point"]) - center, f)
        scale = 20.0
        np.testing.assert_allclose(entry["residual_force"], force, rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose(entry["residual_torque"], torque, rtol=1e-9,
                                   atol=1e-9 * scale * grasp["object"]["rho"])
        if entry["verdict"] == "stable":
            assert np.linalg.norm(force) < 1e-4 * scale
        checked += 1
    assert checked >= 2


# ----------------------------------------------------------------------------- analyze


def test_analyze_given_tension_matches_the_python_api(runner: CliRunner,
                                                      files: tuple[Path, Path]) -> None:
    document = _json(_run(runner, "analyze", *files, "--tendon-force", "hand=20", "--json"))
    for entry in document:
        _assert_entry_shape(entry)
    expected = _api_verdicts(underact.GivenTension({"hand": 20.0}))
    assert {e["id"]: e["verdict"] for e in document} == expected
    assert len(set(expected.values())) > 1  # the demo is not all one verdict


def test_analyze_total_tension(runner: CliRunner, files: tuple[Path, Path]) -> None:
    document = _json(_run(runner, "analyze", *files, "--total-tension", "12.5", "--json"))
    assert {e["id"]: e["verdict"] for e in document} == _api_verdicts(
        underact.TotalTension(12.5))
    feasible = [e for e in document if e["verdict"] != "slip"]
    assert feasible
    for entry in feasible:  # one actuator: it carries the whole total
        assert entry["actuator_forces"]["hand"] == pytest.approx(12.5, rel=1e-6)


def test_analyze_tension_bounds(runner: CliRunner, files: tuple[Path, Path]) -> None:
    document = _json(_run(runner, "analyze", *files, "--tension-bounds", "hand=5:30", "--json"))
    assert {e["id"]: e["verdict"] for e in document} == _api_verdicts(
        underact.TensionBounds(lower={"hand": 5.0}, upper={"hand": 30.0}))
    feasible = [e for e in document if e["verdict"] != "slip"]
    assert feasible
    for entry in feasible:
        assert 5.0 - 1e-6 <= entry["actuator_forces"]["hand"] <= 30.0 + 1e-6


def test_analyze_table_output(runner: CliRunner, files: tuple[Path, Path]) -> None:
    result = _run(runner, "analyze", *files, "-t", "hand=20")
    assert result.exit_code == 0, result.stderr
    for grasp in underact.load_demo()[1]:
        assert grasp.id in result.stdout


def test_bracketed_names_and_units_are_printed_as_written(runner: CliRunner,
                                                          files: tuple[Path, Path],
                                                          tmp_path: Path) -> None:
    # rich reads "[word]" as a style tag: user names and our units must be escaped
    hand_path, _ = files
    grasps = [dataclasses.replace(g, id=f"{g.id}[red]") for g in underact.load_demo()[1]]
    grasps_path = tmp_path / "bracketed.json"
    save_grasps(grasps_path, grasps, hand_path=str(hand_path))
    result = _run(runner, "analyze", hand_path, grasps_path, "-t", "hand=20", "--details")
    assert result.exit_code == 0, result.stderr
    for grasp in grasps:
        assert grasp.id in result.stdout and f"{grasp.id}: contacts" in result.stdout
    assert "size x × y × z [mm]" in _run(runner, "objects", "list").stdout
    assert "Picture width [px]" in _run(runner, "render", "--help").stdout
    assert "pip install 'underact[view]'" in " ".join(_run(runner, "view", "--help").stdout.split())


@pytest.mark.parametrize("backend", ["piqp", "clarabel"])
def test_analyze_other_backends_agree(runner: CliRunner, files: tuple[Path, Path],
                                      backend: str) -> None:
    document = _json(_run(runner, "analyze", *files, "-t", "hand=20", "--backend", backend,
                          "--json"))
    assert {e["solver"] for e in document} == {backend}
    assert {e["id"]: e["verdict"] for e in document} == _api_verdicts(
        underact.GivenTension({"hand": 20.0}))


def test_out_writes_the_same_json(runner: CliRunner, files: tuple[Path, Path],
                                  tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--json", "--out", out)
    assert json.loads(out.read_text(encoding="utf-8")) == _json(result)


def test_out_without_json_still_writes_the_document(runner: CliRunner, files: tuple[Path, Path],
                                                    tmp_path: Path) -> None:
    out = tmp_path / "result.json"
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--out", out)
    assert result.exit_code == 0, result.stderr
    document = json.loads(out.read_text(encoding="utf-8"))
    assert [e["id"] for e in document] == [g.id for g in underact.load_demo()[1]]
    for entry in document:
        _assert_entry_shape(entry)


def test_fail_on_unstable_exits_3(runner: CliRunner, files: tuple[Path, Path]) -> None:
    assert set(_api_verdicts(underact.GivenTension({"hand": 20.0})).values()) != {"stable"}
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--json", "--fail-on-unstable")
    assert result.exit_code == 3, result.stderr
    assert len(json.loads(result.stdout)) == 3  # the output is still printed


def test_fail_on_unstable_exits_0_when_all_grasps_are_stable(runner: CliRunner,
                                                             tmp_path: Path) -> None:
    hand_path, grasps_path = tmp_path / "gripper.xml", tmp_path / "grasps.json"
    hand_path.write_text(demo_hand_xml(), encoding="utf-8")
    hand, grasps = underact.load_demo()
    stable = [g for g in grasps if underact.analyze_grasp(
        hand, g, actuation=underact.GivenTension({"hand": 20.0})).is_stable]
    assert stable
    save_grasps(grasps_path, stable)
    result = _run(runner, "analyze", hand_path, grasps_path, "-t", "hand=20",
                  "--fail-on-unstable")
    assert result.exit_code == 0, result.stderr


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("modes", [
    [],
    ["--tendon-force", "hand=20", "--total-tension", "20"],
    ["--total-tension", "20", "--tension-bounds", "hand=5:30"],
    ["--tendon-force", "hand=20", "--tension-bounds", "hand=5:30"],
], ids=["none", "force+total", "total+bounds", "force+bounds"])
def test_exactly_one_actuation_mode(runner: CliRunner, files: tuple[Path, Path],
                                    modes: list[str]) -> None:
    """A usage error, as the help's exit codes say: 2, with the usage line."""
    result = _run(runner, "analyze", *files, *modes)
    assert result.exit_code == 2, (result.stdout, result.stderr, result.exception)
    assert "Traceback" not in result.output and result.stdout == ""
    text = " ".join(result.stderr.replace("│", " ").split())
    assert text.startswith("Usage: underact analyze")
    for word in ("--tendon-force", "--total-tension", "--tension-bounds"):
        assert word in text, text


def test_a_built_in_hand_by_name_analyses_and_renders_as_its_file(
        runner: CliRunner, files: tuple[Path, Path], tmp_path: Path) -> None:
    """``files`` wrote the planar gripper's MJCF text: by name, the same hand and numbers, and
    no other-hand warning (the grasp file records that text's sha256); another built-in is
    warned about and refused by its joints."""
    hand_path, grasps_path = files
    force = ("--tendon-force", "hand=20", "--json")
    by_file = _json(_run(runner, "analyze", hand_path, grasps_path, *force))
    by_name = _run(runner, "analyze", "planar-gripper", grasps_path, *force)
    assert _untimed(_json(by_name)) == _untimed(by_file) and "warning" not in by_name.stderr
    other = _run(runner, "analyze", "two-finger", grasps_path, *force)
    _assert_clean_error(other, "was it made for another hand?")
    grasp_id = underact.load_demo()[1][0].id
    picture = _run(runner, "render", "planar-gripper", grasps_path, "--grasp", grasp_id,
                   "--out", tmp_path / "g.png")
    assert picture.exit_code == 0, picture.stderr
    assert (tmp_path / "g.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _untimed(document: Any) -> Any:
    """``document`` without its solve times (the one field two identical analyses differ in)."""
    if isinstance(document, dict):
        return {k: _untimed(v) for k, v in document.items() if "time" not in k}
    if isinstance(document, list):
        return [_untimed(v) for v in document]
    return document


def test_the_hand_argument_help_lists_every_built_in_hand(runner: CliRunner) -> None:
    from underact.model.builtin_hands import BUILTIN_HANDS

    text = " ".join(_run(runner, "analyze", "--help").stdout.replace("│", " ").split())
    for name in BUILTIN_HANDS:
        assert name in text, name


def test_unknown_actuator_lists_valid_actuators(runner: CliRunner,
                                                files: tuple[Path, Path]) -> None:
    result = _run(runner, "analyze", *files, "--tendon-force", "nope=3")
    _assert_clean_error(result, "'nope'", "'hand'")


@pytest.mark.parametrize(("item", "why"), [
    ("hand", "expected NAME=NEWTONS"), ("=3", "expected NAME=NEWTONS"),
    ("hand=lots", "'lots' is not a number"), ("hand=nan", "NaN"), ("hand=-1", "≥ 0 N")])
def test_malformed_tendon_force(runner: CliRunner, files: tuple[Path, Path], item: str,
                                why: str) -> None:
    result = _run(runner, "analyze", *files, "--tendon-force", item)
    _assert_clean_error(result, f"--tendon-force {item!r}", why)


@pytest.mark.parametrize(("item", "why"), [
    ("hand=5", "expected NAME=LO:HI"), ("hand=a:3", "'a' is not a number"),
    ("hand=30:5", "lower bound exceeds the upper")])
def test_malformed_tension_bounds(runner: CliRunner, files: tuple[Path, Path], item: str,
                                  why: str) -> None:
    result = _run(runner, "analyze", *files, "--tension-bounds", item)
    _assert_clean_error(result, f"--tension-bounds {item!r}", why)


def test_malformed_grasp_file_names_the_file(runner: CliRunner, files: tuple[Path, Path],
                                             tmp_path: Path) -> None:
    bad = tmp_path / "bad grasps.json"
    bad.write_text('{"format": "underact.grasps", "version": 1, "grasps": [', encoding="utf-8")
    result = _run(runner, "analyze", files[0], bad, "-t", "hand=20")
    _assert_clean_error(result, str(bad), "GraspFileError")


def test_invalid_grasp_names_the_file_and_grasp(runner: CliRunner, files: tuple[Path, Path],
                                                tmp_path: Path) -> None:
    document = _grasp_file_document(files[1])
    document["grasps"][1]["contacts"][0]["mu"] = -1.0
    bad = tmp_path / "negative mu.json"
    bad.write_text(json.dumps(document), encoding="utf-8")
    result = _run(runner, "analyze", files[0], bad, "-t", "hand=20")
    _assert_clean_error(result, str(bad), f"(id '{document['grasps'][1]['id']}')", "mu")


def test_missing_grasp_file(runner: CliRunner, files: tuple[Path, Path],
                            tmp_path: Path) -> None:
    missing = tmp_path / "nope.json"
    _assert_clean_error(_run(runner, "analyze", files[0], missing, "-t", "hand=20"),
                        str(missing))


def test_missing_hand_file(runner: CliRunner, files: tuple[Path, Path], tmp_path: Path) -> None:
    missing = tmp_path / "no hand.xml"
    _assert_clean_error(_run(runner, "analyze", missing, files[1], "-t", "hand=20"),
                        str(missing), "ModelError")


def test_malformed_hand_file(runner: CliRunner, files: tuple[Path, Path],
                             tmp_path: Path) -> None:
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody>", encoding="utf-8")
    _assert_clean_error(_run(runner, "analyze", bad, files[1], "-t", "hand=20"), str(bad))
    _assert_clean_error(_run(runner, "hand", bad), str(bad))


def test_unknown_backend_lists_valid_ones(runner: CliRunner, files: tuple[Path, Path]) -> None:
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--backend", "gurobi")
    _assert_clean_error(result, "'gurobi'", "'nnls'", "'piqp'", "'clarabel'")


def test_debug_shows_the_underact_error(runner: CliRunner, files: tuple[Path, Path]) -> None:
    result = _run(runner, "--debug", "analyze", *files, "--tendon-force", "nope=3")
    assert result.exit_code != 0
    assert isinstance(result.exception, underact.ModelError)


def test_friction_edges_below_3_is_a_usage_error(runner: CliRunner,
                                                 files: tuple[Path, Path]) -> None:
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--friction-edges", "2")
    assert result.exit_code == 2


def test_out_in_a_missing_folder_is_a_clean_error(runner: CliRunner, files: tuple[Path, Path],
                                                  tmp_path: Path) -> None:
    out = tmp_path / "no such folder" / "result.json"
    result = _run(runner, "analyze", *files, "-t", "hand=20", "--out", out)
    _assert_clean_error(result, str(out))


# ----------------------------------------------------------------------------- other commands


@pytest.mark.parametrize("command", [[], *([c] for c in COMMANDS)],
                         ids=["root", *COMMANDS])
def test_help_of_every_command(runner: CliRunner, command: list[str]) -> None:
    result = _run(runner, *command, "--help")
    assert result.exit_code == 0, result.stderr
    assert "Usage" in result.stdout
    if command:
        assert command[0] in result.stdout


def test_root_help_lists_every_command(runner: CliRunner) -> None:
    result = _run(runner, "--help")
    for command in COMMANDS:
        assert re.search(rf"\b{command}\b", result.stdout), command


def test_analyze_help_states_units(runner: CliRunner) -> None:
    result = _run(runner, "analyze", "--help")
    assert result.exit_code == 0
    assert "[N]" in result.stdout
    for option in ("--tendon-force", "--total-tension", "--tension-bounds", "--json"):
        assert option in result.stdout


def test_backends_lists_the_three_backends(runner: CliRunner) -> None:
    result = _run(runner, "backends")
    assert result.exit_code == 0, result.stderr
    lines = {line.split()[0]: line.split()[1] for line in result.stdout.splitlines()
             if line.strip()}
    assert set(lines) >= {"nnls", "piqp", "clarabel"}
    # every one is a hard dependency in pyproject.toml, so all are installed here
    assert all(lines[name] == "installed" for name in ("nnls", "piqp", "clarabel"))


def test_hand_prints_the_joint_names(runner: CliRunner, files: tuple[Path, Path]) -> None:
    result = _run(runner, "hand", files[0])
    assert result.exit_code == 0, result.stderr
    joints = [j.attrib["name"] for j in ET.fromstring(demo_hand_xml()).iter("joint")
              if "name" in j.attrib]
    assert len(joints) == 4
    for name in joints:
        assert name in result.stdout
    assert "hand" in result.stdout  # the actuator


def test_hand_shows_each_tendons_moment_arms_from_the_mjcf(runner: CliRunner,
                                                           files: tuple[Path, Path]) -> None:
    result = _run(runner, "hand", files[0])
    assert result.exit_code == 0, result.stderr
    rows = {line.split("│")[1].strip(): line.split("│")[2].strip()
            for line in result.stdout.splitlines() if line.count("│") == 3}
    for tendon in ET.fromstring(demo_hand_xml()).iter("fixed"):  # L = Σ c θ, so r = −c
        expected = ", ".join(f"{j.attrib['joint']} {-float(j.attrib['coef']):.4g}"
                             for j in tendon.iter("joint"))
        assert rows[tendon.attrib["name"]] == expected


def test_hand_missing_file(runner: CliRunner, tmp_path: Path) -> None:
    missing = tmp_path / "none.xml"
    _assert_clean_error(_run(runner, "hand", missing), str(missing))


def test_no_arguments_shows_help(runner: CliRunner) -> None:
    result = _run(runner)
    assert "Usage" in result.output
    assert result.exit_code in (0, 2)


def test_a_grasp_file_made_for_another_hand_warns(tmp_path):
    import json

    from typer.testing import CliRunner

    from underact.cli.main import app

    runner = CliRunner()
    assert runner.invoke(app, ["demo", "--out", str(tmp_path)]).exit_code == 0
    grasps = tmp_path / "grasps.json"
    document = json.loads(grasps.read_text())
    document["hand"]["sha256"] = "0" * 64
    grasps.write_text(json.dumps(document))
    result = runner.invoke(app, ["analyze", str(tmp_path / "planar_gripper.xml"), str(grasps),
                                 "--tendon-force", "hand=20", "--json"])
    assert result.exit_code == 0
    assert "another version of the hand" in result.stderr
    json.loads(result.stdout)  # the warning does not pollute the JSON on stdout


def _interrupt_then(error: BaseException | None) -> None:
    """Raise ``error`` while handling a KeyboardInterrupt (or the interrupt itself)."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as interrupt:
        if error is None:
            raise
        raise error from interrupt


@pytest.mark.parametrize(("raised", "code", "said"), [
    (None, 130, "interrupted"),
    (ImportError("initialization failed"), 130, "interrupted"),
    (underact.InputError("a reason"), 130, "interrupted"),
])
def test_a_ctrl_c_in_any_command_is_one_line_and_exit_130(
        raised: BaseException | None, code: int, said: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    import typer

    from underact.cli.common import guard

    with pytest.raises(typer.Exit) as info:
        guard(lambda: _interrupt_then(raised))
    assert info.value.exit_code == code
    assert capsys.readouterr().err == f"{said}\n"


def test_a_commands_own_exit_and_errors_are_not_taken_for_interrupts(
        capsys: pytest.CaptureFixture[str]) -> None:
    import typer

    from underact.cli.common import EXIT_NOT_STABLE, guard

    with pytest.raises(typer.Exit) as info:  # e.g. the sweep's own note, raised after a Ctrl-C
        guard(lambda: _interrupt_then(typer.Exit(EXIT_NOT_STABLE)))
    assert info.value.exit_code == EXIT_NOT_STABLE
    with pytest.raises(typer.Exit) as info:

        def fails() -> None:
            raise underact.InputError("a reason")

        guard(fails)
    assert info.value.exit_code == 1
    assert capsys.readouterr().err == "error: InputError: a reason\n"
    with pytest.raises(ImportError):
        guard(lambda: (_ for _ in ()).throw(ImportError("no module")))


def test_hand_shows_and_writes_a_builtin_hand(tmp_path: Path) -> None:
    """`underact hand NAME --mjcf` writes a built-in hand as a file, to edit; Hand.from_file of
    a built-in's name says how to get that hand."""
    from underact.exceptions import ModelError
    from underact.model.builtin_hands import load_hand
    from underact.model.hand import Hand

    out = tmp_path / "paper-gripper.xml"
    result = CliRunner().invoke(app, ["hand", "paper-gripper", "--mjcf", str(out)])
    assert result.exit_code == 0, (result.stdout, result.stderr)
    written, builtin = Hand.from_file(out), load_hand("paper-gripper")
    assert written.joint_names == builtin.joint_names
    np.testing.assert_array_equal(written.joint_stiffness, builtin.joint_stiffness)
    np.testing.assert_array_equal(written.joint_ranges, builtin.joint_ranges)
    with pytest.raises(ModelError, match="is a built-in hand.*--mjcf"):
        Hand.from_file("paper-gripper")
