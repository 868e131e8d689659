"""Results print as one short line in a notebook (a list of them must not dump the problems)."""

from __future__ import annotations

import underact
from underact.analysis.closing import TendonClosing
from underact.analysis.pools import PoolResult


def test_an_analysis_result_is_one_line_with_its_verdict_and_forces() -> None:
    hand, grasps = underact.load_demo()
    results = underact.analyze_grasps(hand, grasps, actuation=underact.GivenTension(
        {"hand": 20.0}))
    for result in results:
        text = repr(result)
        assert "\n" not in text and len(text) < 300, text
        assert repr(result.grasp_id) in text and result.verdict.value in text
        assert "problem" not in text and "array" not in text
        if result.is_feasible:
            assert f"{result.residual_norm:.3g} N" in text
    assert len(repr(results)) < 300 * len(results)


def test_closing_and_pool_results_are_one_line() -> None:
    hand, grasps = underact.load_demo()
    final = underact.analyze_grasp(hand, grasps[0],
                                   actuation=underact.GivenTension({"hand": 20.0}))
    closing = TendonClosing(trace=None, event_results=(final, final), final=final,  # type: ignore[arg-type]
                            stable_throughout=True, slipped=False, max_unbalanced=0.25)
    assert repr(closing) == ("TendonClosing(stable, stable_throughout=True, slipped=False, "
                             "2 analysed events, max_unbalanced=0.25 N)")
    pool = PoolResult(grasps=(grasps[0], grasps[0]), records={}, objects={
        grasps[0].object.name: None}, stats={}, seconds=1.5)  # type: ignore[dict-item]
    assert repr(pool) == f"PoolResult(2 grasps ({grasps[0].object.name}: 2) in 1.5 s)"


def test_result_arrays_are_read_only() -> None:
    """Frozen results hold read-only arrays (STYLE): `f *= 2` must not rewrite a result."""
    import numpy as np
    import pytest

    hand, grasps = underact.load_demo()
    result = underact.analyze_grasp(hand, grasps[0],
                                    actuation=underact.GivenTension({"hand": 20.0}))
    for name in ("contact_forces", "normal_forces", "tangential_forces", "torsional_moments",
                 "actuator_forces", "tendon_tensions", "limit_torques", "residual_force",
                 "residual_torque", "x", "multipliers", "certificate"):
        array = getattr(result, name)
        assert isinstance(array, np.ndarray) and not array.flags.writeable, name
    with pytest.raises(ValueError, match="read-only"):
        result.normal_forces[0] = 0.0
