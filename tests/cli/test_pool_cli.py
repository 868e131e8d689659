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
    verdicts = {r["id"]: r["verdict"] for r in json.loads(analysis.stdout)}
    for image in images:  # a symmetric hand: the transpose balances like the original
        assert verdicts[image.id] == verdicts[doubled.records[image.id].transpose_of]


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
