"""Smoke test of bench/analysis.py: it imports and runs end to end in its quickest mode.

No timing assertions: the numbers depend on the machine.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench" / "analysis.py"
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS",
                    "RAYON_NUM_THREADS")


@pytest.mark.slow
def test_bench_runs_in_quickest_mode(monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    for variable in THREAD_VARIABLES:  # the module forces these to 1; restore them afterwards
        monkeypatch.setenv(variable, "1")
    spec = importlib.util.spec_from_file_location("underact_bench_analysis", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look the module up
    spec.loader.exec_module(module)

    status = module.main(["--quick", "--seconds", "0.02", "--repeats", "1", "--grasps", "3",
                          "--no-pin"])

    assert status == 0
    out = capsys.readouterr().out
    for section in ("machine", "throughput", "accuracy", "targets"):
        assert section in out
    assert "assembly + solve (nnls)" in out


def _load(name: str, monkeypatch: pytest.MonkeyPatch):  # noqa: ANN202
    path = BENCH.parent / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"underact_bench_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_global_qp_bench_runs_quick(monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert _load("global_qp", monkeypatch).main(["--quick"]) == 0
    out = capsys.readouterr().out
    assert "140 grasps  piqp" in out and "piqp vs clarabel" in out


@pytest.mark.slow
def test_pool_bench_runs_quick(monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    module = _load("pools", monkeypatch)
    assert module.main(["--quick", "--workers", "1", "--no-linf", "--spacing", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "approaches/s" in out and "per object" in out


@pytest.mark.slow
def test_sweep_bench_interleaved_pairs(tmp_path: Path) -> None:
    import json
    import subprocess

    numbers = tmp_path / "interleaved.json"
    done = subprocess.run([sys.executable, str(BENCH.parent / "sweep.py"), "--interleaved", "2",
                           "--designs", "1", "--approaches", "10", "--json", str(numbers)],
                          capture_output=True, text=True, timeout=300, check=True)
    result = json.loads(numbers.read_text())["interleaved"]
    assert result["evaluations"] == 1 * 10 * 5
    assert [len(result["rates"][k]) for k in ("1", "2")] == [2, 2]
    ratios = [b / a for a, b in zip(result["rates"]["1"], result["rates"]["2"], strict=True)]
    assert result["ratios"] == pytest.approx(ratios)
    assert "median of 2 adjacent pairs" in done.stdout
