"""``underact optimize gripper``: the files it writes, on a small pool (and the default, slow)."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from underact.cli.main import app
from underact.model.hand import Hand
from underact.model.pose import Pose

FILES = ("table1.md", "table1.csv", "unbalanced.csv", "fig6.png", "solver.log", "summary.json",
         "gripper_ad-hoc.xml", "gripper_opt1.xml", "gripper_opt2.xml")


@pytest.fixture(scope="module")
def small_pool(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pool") / "pool.json"
    result = CliRunner().invoke(app, ["pool", "generate", "--hand", "paper-gripper",
                                      "--objects", "can,box", "--spacing", "0.04", "--no-linf",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


def _check_run(out: Path, grasps: int) -> None:
    for name in FILES:
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "table1.csv").open()))
    assert [r["design"] for r in rows] == ["ad-hoc", "optimisation 1", "optimisation 2"]
    for row in rows:
        values = {k: float(v) for k, v in row.items() if k != "design"}
        assert all(-5.0 - 1e-6 <= values[f"l{i}"] <= 5.0 + 1e-6 for i in range(3))
        assert all(1.0 - 1e-6 <= values[f"k{i}"] <= 2.0 + 1e-6 for i in range(3))
    opt1, opt2 = ({k: float(v) for k, v in r.items() if k != "design"} for r in rows[1:])
    assert (opt1["r"], opt1["d"]) == (5.0, 20.0)
    assert opt2["r"] + opt2["d"] == pytest.approx(25.0, abs=1e-5)
    assert 3.0 - 1e-6 <= opt2["r"] <= 10.0 + 1e-6
    unbalanced = list(csv.reader((out / "unbalanced.csv").open()))
    assert len(unbalanced) == grasps + 1
    for column, row in enumerate(rows, start=1):  # the table's median, from the per-grasp file
        per_grasp = [float(line[column]) for line in unbalanced[1:]]
        assert float(row["median_unbalanced_N_mm"]) == pytest.approx(np.median(per_grasp),
                                                                      rel=1e-5, abs=1e-4)
    assert _png_size(out / "fig6.png") == (960, 540)
    log = [json.loads(line) for line in (out / "solver.log").read_text().splitlines()]
    # the ad-hoc design's evaluation, then two stages for each of the two optimisations
    assert len(log) == 1 + 2 * 2 and all(entry["status"].startswith("solved") for entry in log)
    hand = Hand.from_file(out / "gripper_opt2.xml")  # MuJoCo loads the exported optimum
    model = hand.mj_model
    pitch = opt2["d"] + 2 * opt2["r"]
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    first, second = (data.xanchor[model.joint(f"left_j{j}").id] for j in (1, 2))
    assert np.linalg.norm(second - first) == pytest.approx(pitch * 1e-3, abs=1e-9)
    np.testing.assert_allclose(model.jnt_stiffness[:3], [opt2[f"k{i}"] * 1e-3 for i in range(3)],
                               rtol=1e-4)


def test_optimize_on_a_given_pool(small_pool: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["optimize", "gripper", "--pool", str(small_pool),
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "Table 1" in result.stdout
    from underact.model.grasp_file import load_grasps

    _check_run(out, len(load_grasps(small_pool)))


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_rerun_replaces_the_earlier_run_whole_or_not_at_all(
        small_pool: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A rerun into a run folder: a failure part-way leaves the earlier run as it was (a full
    disk used to leave half of each); a success leaves none of the earlier run's files that it
    did not write (a default run's pool.json beside a --pool run's table), and no user file is
    touched."""
    from underact.cli import optimize_run
    from underact.exceptions import InputError

    out = tmp_path / "run"
    runner = CliRunner()
    args = ["optimize", "gripper", "--pool", str(small_pool), "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    (out / "pool.json").write_bytes(small_pool.read_bytes())  # as a default-pool run left them
    (out / "paper-gripper.xml").write_text("<mujoco/>")
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    real = optimize_run._write_outputs

    def full_disk(folder: Path, study: object) -> None:
        real(folder, study)  # type: ignore[arg-type]
        raise InputError(f"{folder / 'fig6.png'}: cannot write the figure: No space left")

    monkeypatch.setattr(optimize_run, "_write_outputs", full_disk)
    failed = runner.invoke(app, args)
    assert failed.exit_code == 1 and "No space left" in failed.stderr
    assert _snapshot(out) == before  # nothing of the failed run, no staging folder
    monkeypatch.undo()
    assert runner.invoke(app, args).exit_code == 0
    names = {p.name for p in out.iterdir()}
    assert set(FILES) | {"notes.txt"} == names  # the stale pool and hand are gone
    inside = [*args[:3], str(out / "pool.json"), *args[4:]]  # a pool read from OUT is kept
    (out / "pool.json").write_bytes(small_pool.read_bytes())
    assert runner.invoke(app, inside).exit_code == 0
    assert (out / "pool.json").read_bytes() == small_pool.read_bytes()


def test_two_runs_into_one_folder_at_once_are_refused(small_pool: Path, tmp_path: Path) -> None:
    from underact.design.store import writer_lock

    out = tmp_path / "run"
    out.mkdir()
    with writer_lock(out / "table1.md", what="run folder"):  # another run holds it
        result = CliRunner().invoke(app, ["optimize", "gripper", "--pool", str(small_pool),
                                          "--out", str(out)])
    assert result.exit_code == 1
    assert "another underact run is writing this run folder now" in result.stderr
    assert not any(out.iterdir())


def test_optimize_with_an_empty_pool_is_a_clear_error(tmp_path: Path) -> None:
    pool = tmp_path / "empty.json"
    pool.write_text(json.dumps({"format": "underact.grasps", "version": 1, "grasps": []}))
    result = CliRunner().invoke(app, ["optimize", "gripper", "--pool", str(pool),
                                      "--out", str(tmp_path / "run")])
    assert result.exit_code == 1
    assert "no grasps" in result.stderr


@pytest.mark.slow
def test_the_default_study_from_a_clean_checkout(tmp_path: Path) -> None:
    out = tmp_path / "gripper"
    result = CliRunner().invoke(app, ["optimize", "gripper", "--out", str(out), "--workers",
                                      "2"])
    assert result.exit_code == 0, result.output
    pool = json.loads((out / "pool.json").read_text())
    originals = [g for g in pool["grasps"] if "transpose_of" not in g]
    assert len(originals) >= 70 and len(pool["grasps"]) >= 140
    assert len({g["object"]["name"] for g in originals}) >= 14
    _check_run(out, len(pool["grasps"]))


def test_optimize_any_hand_with_a_design_file(tmp_path: Path) -> None:
    from underact.model.builtin_hands import two_finger_xml

    hand = tmp_path / "two_finger.xml"
    hand.write_text(two_finger_xml())
    design = tmp_path / "design.toml"
    design.write_text('[[parameter]]\nname = "arm1"\nkind = "moment_arm"\n'
                      'entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]\n'
                      'min = 0.004\nmax = 0.012\n')
    pool = tmp_path / "pool.json"
    runner = CliRunner()
    made = runner.invoke(app, ["pool", "generate", "--hand", str(hand), "--objects", "can",
                               "--no-linf", "--out", str(pool)])
    assert made.exit_code == 0, made.output
    out = tmp_path / "run"
    result = runner.invoke(app, ["optimize", str(hand), "--pool", str(pool), "--design",
                                 str(design), "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "design.json").read_text())
    assert 0.004 - 1e-9 <= summary["parameters_SI"]["arm1"] <= 0.012 + 1e-9
    baseline = summary["input_design"]  # no design beats the optimum within the same bounds
    assert baseline["objective_N2m2"] >= summary["objective_N2m2"] * (1 - 1e-6) - 1e-12
    with (out / "unbalanced.csv").open() as handle:
        header = handle.readline().strip().split(",")
    assert header == ["grasp", "input design [N·mm]", "optimised [N·mm]"]
    wrote = next(x for x in result.stderr.splitlines() if x.startswith("wrote "))
    assert wrote == f"wrote {out}/: " + ", ".join(sorted(p.name for p in out.iterdir()))
    assert {"design.json", "fig6.png", "two_finger_optimised.xml", "unbalanced.csv"} <= {
        p.name for p in out.iterdir()}
    optimised = Hand.from_file(out / "two_finger_optimised.xml")
    assert optimised.joint_names == Hand.from_file(hand).joint_names
    missing = runner.invoke(app, ["optimize", str(hand), "--out", str(out)])
    assert missing.exit_code == 1 and "--design" in missing.stderr
    # the built-in by name (the file above holds its MJCF text): the same optimum and MJCF,
    # and no other-hand warning (the pool records that text's sha256)
    by_name = tmp_path / "by-name"
    named = runner.invoke(app, ["optimize", "two-finger", "--pool", str(pool), "--design",
                                str(design), "--out", str(by_name)])
    assert named.exit_code == 0, named.output
    assert "warning" not in named.stderr

    def untimed(folder: Path) -> dict[str, object]:
        document = json.loads((folder / "design.json").read_text())
        return {k: v for k, v in document.items() if k != "solve_time_s"}

    assert untimed(by_name) == untimed(out)
    assert ((by_name / "two-finger_optimised.xml").read_text()
            == (out / "two_finger_optimised.xml").read_text())


def test_optimize_refuses_what_it_would_ignore_overwrite_or_misread(
        small_pool: Path, tmp_path: Path) -> None:
    from underact.model.builtin_hands import two_finger_xml

    runner = CliRunner()
    hand, design = tmp_path / "two_finger.xml", tmp_path / "design.toml"
    hand.write_text(two_finger_xml())
    design.write_text('[[parameter]]\nname = "arm1"\nkind = "moment_arm"\n'
                      'entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]\n'
                      'min = 0.004\nmax = 0.012\n')
    pool = tmp_path / "pool.json"
    assert runner.invoke(app, ["pool", "generate", "--hand", str(hand), "--objects", "can",
                               "--no-linf", "--out", str(pool)]).exit_code == 0
    renamed = tmp_path / "renamed.json"
    renamed.write_text(pool.read_text().replace('"left_j1"', '"left_jX"'))
    cases = [
        (["gripper", "--pool", small_pool, "--design", design], "--design would be ignored"),
        (["gripper", "--pool", small_pool, "--spacing", "0.05"], "--spacing would be ignored"),
        ([hand, "--pool", pool, "--design", design, "--workers", "2"],
         "--workers would be ignored"),
        ([hand, "--pool", renamed, "--design", design], "made for another hand"),
    ]
    for args, needle in cases:
        result = runner.invoke(app, ["optimize", *map(str, args), "--out", str(tmp_path / "x")])
        assert result.exit_code == 1 and needle in result.stderr, (args, result.output)
    assert not (tmp_path / "x").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "design.json").write_text('{"my": "own"}\n')
    result = runner.invoke(app, ["optimize", str(hand), "--pool", str(pool), "--design",
                                 str(design), "--out", str(mine)])
    assert result.exit_code == 1 and "holds other files" in result.stderr, result.output
    assert (mine / "design.json").read_text() == '{"my": "own"}\n'
    out = tmp_path / "run"
    for _ in range(2):  # an earlier run of the same kind is replaced
        result = runner.invoke(app, ["optimize", str(hand), "--pool", str(pool), "--design",
                                     str(design), "--out", str(out)])
        assert result.exit_code == 0, result.output
        assert "another version of the hand" not in result.stderr
    for args in ([hand, "--pool", small_pool, "--design", design],  # a paper-gripper pool
                 ["gripper", "--pool", pool]):  # a two-finger pool on the paper gripper
        result = runner.invoke(app, ["optimize", *map(str, args), "--out",
                                     str(tmp_path / f"w{len(args)}")])
        assert "another version of the hand" in result.stderr, (args, result.output)


def test_a_design_box_of_one_point_optimises_to_the_input_design(tmp_path: Path) -> None:
    """Bounds min = max = the MJCF's own moment arm: the optimum is the input design."""
    from underact.model.builtin_hands import two_finger_xml

    runner = CliRunner()
    hand = tmp_path / "two_finger.xml"
    hand.write_text(two_finger_xml())
    model = Hand.from_file(hand)
    rest = model.compute_kinematics(np.zeros(len(model.joint_names)), base_pose=Pose.identity(),
                                    contact_bodies=[], contact_points=np.zeros((0, 3)),
                                    limit_tolerance=0.0)
    arm = -float(rest.tendon_jacobian[model.tendon_names.index("left_flexor"),
                                      model.joint_names.index("left_j1")])
    design = tmp_path / "design.toml"
    design.write_text('[[parameter]]\nname = "arm1"\nkind = "moment_arm"\n'
                      'entries = [["left_flexor", "left_j1"], ["right_flexor", "right_j1"]]\n'
                      f"min = {arm!r}\nmax = {arm!r}\n")
    pool = tmp_path / "pool.json"
    assert runner.invoke(app, ["pool", "generate", "--hand", str(hand), "--objects", "can",
                               "--no-linf", "--out", str(pool)]).exit_code == 0
    out = tmp_path / "run"
    result = runner.invoke(app, ["optimize", str(hand), "--pool", str(pool), "--design",
                                 str(design), "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "design.json").read_text())
    assert summary["input_design"]["parameters_SI"] == {"arm1": pytest.approx(arm)}
    assert summary["input_design"]["objective_N2m2"] == pytest.approx(
        summary["objective_N2m2"], rel=1e-6, abs=1e-12)
