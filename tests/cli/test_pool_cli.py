"""``underact objects`` and ``underact pool``: generate, stats, transpose, then analyze."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh
from typer.testing import CliRunner

from underact.cli.main import app
from underact.model.grasp_file import load_grasps
from underact.model.household import builtin_names


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="module")
def pool(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("pool")
    out = folder / "pool.json"
    result = CliRunner().invoke(app, ["pool", "generate", "--hand", "two-finger", "--objects",
                                      "can", "--spacing", "0.03", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def test_objects_list_shows_every_builtin(runner: CliRunner) -> None:
    result = runner.invoke(app, ["objects", "list"])
    assert result.exit_code == 0
    for name in builtin_names():
        assert name in result.stdout


def test_generate_writes_a_pool_with_hand_objects_and_provenance(pool: Path) -> None:
    document = json.loads(pool.read_text())
    assert document["version"] == 2
    assert (pool.parent / document["hand"]["path"]).is_file()
    assert set(document["objects"]) == {"can"}
    assert document["provenance"]["parameters"]["spacing"] == 0.03
    assert document["grasps"] and all("quality" in g for g in document["grasps"])


def test_stats_counts_the_grasps(runner: CliRunner, pool: Path) -> None:
    result = runner.invoke(app, ["pool", "stats", str(pool), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    grasps = load_grasps(pool).grasps
    assert summary["grasps"] == len(grasps) == summary["per_object"]["can"]
    assert sum(summary["contacts_per_grasp"].values()) == len(grasps)
    assert sum(summary["epsilon_l1_histogram"]["counts"]) == len(grasps)
    table = runner.invoke(app, ["pool", "stats", str(pool)])
    assert table.exit_code == 0 and "ε_L1" in table.stdout


def test_transpose_doubles_the_pool_and_analyze_reads_it(runner: CliRunner, pool: Path,
                                                         tmp_path: Path) -> None:
    out = tmp_path / "pool_t.json"
    result = runner.invoke(app, ["pool", "transpose", str(pool), "--out", str(out)])
    assert result.exit_code == 0, result.output
    original, doubled = load_grasps(pool), load_grasps(out)
    assert len(doubled) == 2 * len(original)
    images = [g for g in doubled.grasps if doubled.records[g.id].transpose_of is not None]
    assert {doubled.records[g.id].transpose_of for g in images} == {g.id for g in original}
    assert doubled.hand_path == original.hand_path
    again = runner.invoke(app, ["pool", "transpose", str(out), "--out", str(tmp_path / "x")])
    assert again.exit_code == 0  # transposes of transposes are not added twice
    assert len(load_grasps(tmp_path / "x")) == len(doubled)
    analysis = runner.invoke(app, ["analyze", str(original.hand_path), str(out),
                                   "--total-tension", "20", "--json"])
    assert analysis.exit_code == 0, analysis.output
    results = {r["id"]: r for r in json.loads(analysis.stdout)}
    assert images
    for image in images:  # a symmetric hand: the transpose balances like the original
        mirrored = results[doubled.records[image.id].transpose_of]
        assert results[image.id]["verdict"] == mirrored["verdict"]
        objectives = [float("nan") if r["objective"] is None else r["objective"]  # slip
                      for r in (results[image.id], mirrored)]
        assert objectives[0] == pytest.approx(objectives[1], rel=1e-6, abs=1e-12, nan_ok=True)


def test_transpose_with_an_explicit_map(runner: CliRunner, pool: Path, tmp_path: Path) -> None:
    symmetry = tmp_path / "symmetry.json"
    pairs = {f"left_j{i}": f"right_j{i}" for i in (1, 2, 3)}
    symmetry.write_text(json.dumps({"joints": pairs, "rotation": [0, 0, 0, 1]}))
    result = runner.invoke(app, ["pool", "transpose", str(pool), "--map", str(symmetry),
                                 "--out", str(tmp_path / "t.json")])
    assert result.exit_code == 0, result.output
    symmetry.write_text(json.dumps({"joints": {"left_j9": "right_j1"}, "rotation": [0, 0, 0, 1]}))
    bad = runner.invoke(app, ["pool", "transpose", str(pool), "--map", str(symmetry),
                              "--out", str(tmp_path / "t.json")])
    assert bad.exit_code == 1
    assert "symmetry.json" in bad.stderr and "left_j9" in bad.stderr


@pytest.mark.parametrize(("args", "needles"), [
    (["--objects", "teapot"], ("teapot",)),
    (["--objects", "can", "--unit", "inch"], ("--unit",)),
    (["--objects", "missing.stl"], ("missing.stl",)),
    (["--objects", ""], ("--objects",)),
])
def test_generate_bad_input_is_one_clear_error(runner: CliRunner, tmp_path: Path,
                                               args: list[str], needles: tuple[str, ...]) -> None:
    out = tmp_path / "pool.json"
    result = runner.invoke(app, ["pool", "generate", "--hand", "two-finger", *args,
                                 "--out", str(out)])
    assert result.exit_code == 1, result.output
    assert result.stderr.startswith("error:") and result.stderr.count("\n") == 1
    for needle in needles:
        assert needle in result.stderr
    assert not out.exists()


def test_generate_on_a_user_mesh_in_millimetres(runner: CliRunner, tmp_path: Path) -> None:
    mesh = tmp_path / "block.stl"
    trimesh.creation.box(extents=(40.0, 50.0, 60.0)).export(mesh)  # millimetres
    out = tmp_path / "pool.json"
    result = runner.invoke(app, ["pool", "generate", "--hand", "two-finger", "--objects",
                                 str(mesh), "--unit", "mm", "--spacing", "0.03",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    ref = load_grasps(out).objects["block"]
    assert ref.unit == "mm" and ref.size_mm.tolist() == pytest.approx([40.0, 50.0, 60.0])


def test_pool_help_teaches(runner: CliRunner) -> None:
    result = runner.invoke(app, ["pool", "generate", "--help"])
    assert result.exit_code == 0
    for needle in ("force closure", "--min-epsilon", "CoACD", "Example"):
        assert needle in result.stdout


@pytest.mark.parametrize(("document", "needles"), [
    ({"joints": {f"left_j{i}": f"right_j{i}" for i in (1, 2, 3)}, "rotation": [1, 0, 0, 0]},
     ("is not a symmetry", "mm")),  # the pairing without the half turn
    ({"joints": {"left_j1": "right_j1"}, "rotation": [0, 0, 0, 1]},
     ("is not a symmetry",)),  # an incomplete pairing
    ({"joints": {f"left_j{i}": f"right_j{i}" for i in (1, 2, 3)}, "rotation": [0, 0, 1, 1]},
     ("rotation", "unit quaternion")),
], ids=["no-rotation", "one-pair-only", "not-a-unit-quaternion"])
def test_transpose_refuses_a_map_that_is_not_a_symmetry(
        runner: CliRunner, pool: Path, tmp_path: Path, document: dict[str, object],
        needles: tuple[str, ...]) -> None:
    symmetry = tmp_path / "symmetry.json"
    symmetry.write_text(json.dumps(document))
    out = tmp_path / "t.json"
    bad = runner.invoke(app, ["pool", "transpose", str(pool), "--map", str(symmetry),
                              "--out", str(out)])
    assert bad.exit_code == 1 and "Traceback" not in bad.output, bad.output
    assert "symmetry.json" in bad.stderr
    for needle in needles:
        assert needle in bad.stderr, bad.stderr
    assert not out.exists()


def test_transpose_of_a_pool_of_another_hand_is_one_error(runner: CliRunner, pool: Path,
                                                          tmp_path: Path) -> None:
    bad = runner.invoke(app, ["pool", "transpose", str(pool), "--hand", "planar-gripper",
                              "--out", str(tmp_path / "t.json")])
    assert bad.exit_code == 1 and "Traceback" not in bad.output, bad.output
    assert bad.stderr.startswith("error: ") and "another hand" in bad.stderr, bad.output


def test_no_command_writes_over_its_input(runner: CliRunner, pool: Path, tmp_path: Path) -> None:
    before = pool.read_bytes()
    hand = pool.parent / "two-finger.xml"
    for args, needle in (
            (["analyze", str(hand), str(pool), "--total-tension", "10", "--out", str(pool)],
             "is the input"),
            (["pool", "transpose", str(pool), "--out", str(pool)], "is the input"),
            (["render", str(hand), str(pool), "--grasp", load_grasps(pool).grasps[0].id,
              "--out", str(pool)], "give a name ending in .png"),
            (["render", str(hand), str(pool), "--grasp", load_grasps(pool).grasps[0].id,
              "--out", str(tmp_path / "g.jpg")], "give a name ending in .png"),
            (["hand", str(hand), "--mjcf", str(hand)], "is the input")):
        result = runner.invoke(app, args)
        assert result.exit_code == 1 and needle in result.stderr, (args, result.output)
    assert pool.read_bytes() == before and not (tmp_path / "g.jpg").exists()
    assert load_grasps(pool).hand_sha256 is not None  # the hand file is intact too
    from underact.model.grasp_file import sha256_file

    assert sha256_file(hand) == load_grasps(pool).hand_sha256


def test_an_edited_copy_of_a_builtin_hand_is_never_overwritten(runner: CliRunner,
                                                               tmp_path: Path) -> None:
    mine = tmp_path / "two-finger.xml"
    mine.write_text("<!-- my edited hand -->\n", encoding="utf-8")
    result = runner.invoke(app, ["pool", "generate", "--hand", "two-finger", "--objects", "can",
                                 "--spacing", "0.08", "--out", str(tmp_path / "q.json")])
    assert result.exit_code == 1 and "is not the built-in 'two-finger' hand" in result.stderr
    assert mine.read_text(encoding="utf-8") == "<!-- my edited hand -->\n"
    assert not (tmp_path / "q.json").exists()


def test_an_actuator_given_twice_is_refused(runner: CliRunner, pool: Path) -> None:
    hand = pool.parent / "two-finger.xml"
    for option, first, second in (("--tendon-force", "hand=20", "hand=30"),
                                  ("--tension-bounds", "hand=0:10", "hand=0:20")):
        result = runner.invoke(app, ["analyze", str(hand), str(pool), option, first, option,
                                     second])
        assert result.exit_code == 1 and "'hand' is given twice" in result.stderr, result.output


def test_stats_lists_an_object_that_kept_no_grasp(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "pool.json"
    made = runner.invoke(app, ["pool", "generate", "--hand", "two-finger", "--objects", "can",
                               "--spacing", "0.03", "--no-linf", "--out", str(out)])
    assert made.exit_code == 0, made.output
    document = json.loads(out.read_text())
    document["objects"]["can_too"] = dict(document["objects"]["can"])  # an object kept nothing
    out.write_text(json.dumps(document))
    result = runner.invoke(app, ["pool", "stats", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["per_object"] == {"can": len(document["grasps"]), "can_too": 0}
    assert summary["with_quality"] == len(document["grasps"])


@pytest.mark.filterwarnings("default::underact.warnings.MeshWarning")  # as a user sees it
def test_a_mesh_in_the_wrong_unit_is_refused_before_millions_of_approaches(
        runner: CliRunner, tmp_path: Path) -> None:
    mesh = tmp_path / "part.stl"
    trimesh.creation.capsule(height=40.0, radius=15.0).export(mesh)  # [mm]
    result = runner.invoke(app, ["pool", "generate", "--hand", "two-finger", "--objects",
                                 str(mesh), "--out", str(tmp_path / "pool.json")])
    assert result.exit_code == 1, result.output
    assert "'part'" in result.stderr and "--unit mm" in result.stderr
    count = int(result.stderr.split("would take ")[1].split()[0])
    assert count > 200_000
    assert not (tmp_path / "pool.json").exists()


def test_a_ctrl_c_stops_pool_generation_workers_at_once() -> None:
    """The workers ignore Ctrl-C (the driver stops them), so the driver must not wait for
    their queued tasks: it used to take the rest of the pool's work to exit."""
    import time

    from underact.cli.pool_run import _executor

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with _executor(2) as executor:
            assert executor is not None
            futures = [executor.submit(time.sleep, 30) for _ in range(6)]
            time.sleep(0.5)
            raise KeyboardInterrupt
    assert time.monotonic() - start < 10
    assert all(f.done() for f in futures)
    with _executor(1) as serial:
        assert serial is None  # one worker: generate_pool runs in this process
