"""A sweep's or search's design file is checked against the hand, one parameter at a time.

Every parameter's names (on the grid or not) and every grid value are tried on their own before a
store is made, and an error names the parameter that is wrong (and its field or value), not
another one of the file or the first grid axis. A bound is not a value: a stiffness min of 0 is
refused only where a grid (a search's: its bounds) asks for 0. The bad parameter is second in
each file, so that a check that labels the whole design with the first parameter fails these
tests.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from underact.design.search_run import open_search_store
from underact.design.sweep import SweepSpec, check_designs
from underact.design.sweep_run import open_sweep_store, sweep_spec
from underact.exceptions import InputError
from underact.model.builtin_hands import two_finger_xml

ARM = """
[[parameter]]
name = "distal_arm"
kind = "moment_arm"
entries = [["left_flexor", "left_j3"], ["right_flexor", "right_j3"]]
min = 0.002
max = 0.010
"""


def _stiffness(joints: str = '["left_j3", "right_j3"]', low: float = 0.002) -> str:
    return (f'\n[[parameter]]\nname = "distal_stiffness"\nkind = "stiffness"\njoints = {joints}\n'
            f"min = {low}\nmax = 0.030\n")


GOOD = ARM + _stiffness()
BAD_JOINT = ARM + _stiffness('["left_j3", "nosuch"]')
ZERO_MIN = ARM + _stiffness(low=0.0)
BAD_TENDON = _stiffness() + ARM.replace('"right_flexor"', '"nosuch_flexor"')
BOTH = "distal_arm=0.006,distal_stiffness=0.01"


def _spec(tmp_path: Path, design: str, grid: str) -> SweepSpec:
    (tmp_path / "hand.xml").write_text(two_finger_xml())
    (tmp_path / "design.toml").write_text(design)
    return sweep_spec(tmp_path / "hand.xml", tmp_path / "design.toml", grid, ["can"],
                      approaches_per_object=4)


def _refused(spec: SweepSpec, store: Path, *, search: bool = False) -> str:
    """The message refusing ``spec`` before ``store`` is made (asserts it is not made)."""
    with pytest.raises(InputError) as caught:
        if search:
            open_search_store(spec, store, method="nelder-mead", seed=0, max_evaluations=3,
                              resume=False)
        else:
            open_sweep_store(spec, store, resume=False)
    assert not store.exists()
    return str(caught.value)


@pytest.mark.parametrize(("design", "name", "field", "other"), [
    (BAD_JOINT, "distal_stiffness", "(joints): unknown joint 'nosuch'", "distal_arm"),
    (BAD_TENDON, "distal_arm", "(entries): unknown tendon 'nosuch_flexor'", "distal_stiffness"),
])
@pytest.mark.parametrize("grid", [BOTH, "distal_stiffness=0.01,distal_arm=0.006"])
def test_a_sweep_names_the_bad_parameter_and_field(tmp_path: Path, design: str, name: str,
                                                   field: str, other: str, grid: str) -> None:
    message = _refused(_spec(tmp_path, design, grid), tmp_path / "results.sqlite")
    assert f"design.toml: parameter {name!r} {field}" in message
    assert repr(other) not in message


@pytest.mark.parametrize("grid", ["distal_arm=0.006,distal_stiffness=0.0;0.01",
                                  "distal_stiffness=0.0;0.01,distal_arm=0.006"])
def test_a_grid_value_the_hand_cannot_take_is_named(tmp_path: Path, grid: str) -> None:
    message = _refused(_spec(tmp_path, ZERO_MIN, grid), tmp_path / "results.sqlite")
    assert "design.toml: parameter 'distal_stiffness' = 0: " in message
    assert "needs a spring" in message and "'distal_arm'" not in message


@pytest.mark.parametrize(("design", "name", "field", "other"), [
    (BAD_JOINT, "distal_stiffness", "(joints): unknown joint 'nosuch'", "distal_arm"),
    (ZERO_MIN, "distal_stiffness", "= 0: ", "distal_arm"),
    (BAD_TENDON, "distal_arm", "(entries): unknown tendon 'nosuch_flexor'", "distal_stiffness"),
])
def test_a_search_names_the_bad_parameter_and_field(tmp_path: Path, design: str, name: str,
                                                    field: str, other: str) -> None:
    # as `underact search` builds it: every parameter over its [min, max]
    grid = ("distal_arm=0.002;0.01,distal_stiffness=0.002;0.03" if design != ZERO_MIN
            else "distal_arm=0.002;0.01,distal_stiffness=0.0;0.03")
    message = _refused(_spec(tmp_path, design, grid), tmp_path / "results.sqlite", search=True)
    assert f"design.toml: parameter {name!r} {field}" in message
    assert repr(other) not in message


@pytest.mark.parametrize(("design", "name", "field", "grid"), [
    (BAD_JOINT, "distal_stiffness", "(joints): unknown joint 'nosuch'", "distal_arm=0.006"),
    (BAD_TENDON, "distal_arm", "(entries): unknown tendon 'nosuch_flexor'",
     "distal_stiffness=0.01"),
])
def test_a_bad_parameter_off_the_grid_is_refused_before_the_store(
        tmp_path: Path, design: str, name: str, field: str, grid: str) -> None:
    spec = _spec(tmp_path, design, grid)
    message = _refused(spec, tmp_path / "results.sqlite")
    assert f"design.toml: parameter {name!r} {field}" in message
    assert _refused(spec, tmp_path / "search.sqlite", search=True) == message


@pytest.mark.parametrize("design", [GOOD, ZERO_MIN], ids=["good", "zero-min"])
@pytest.mark.parametrize("grid", [BOTH, "distal_arm=0.006", "distal_stiffness=0.002;0.03"])
def test_a_good_design_file_passes_on_or_off_the_grid(tmp_path: Path, design: str,
                                                      grid: str) -> None:
    check_designs(_spec(tmp_path, design, grid))


def test_a_spring_the_grid_sets_need_not_be_in_the_mjcf(tmp_path: Path) -> None:
    """The MJCF's distal springs are 0; every design of the grid sets them: a valid sweep. Off
    the grid they keep the MJCF's 0, and the hand cannot close: refused."""
    text = two_finger_xml()
    for side in ("left", "right"):
        joint = f'<joint name="{side}_j3" type="hinge" axis="0 1 0" range="0 1.6" '
        assert text.count(joint + 'stiffness="0.01"') == 1
        text = text.replace(joint + 'stiffness="0.01"', joint + 'stiffness="0"')
    spec = _spec(tmp_path, GOOD, BOTH)
    (tmp_path / "hand.xml").write_text(text)
    on_grid = sweep_spec(tmp_path / "hand.xml", tmp_path / "design.toml", BOTH, ["can"],
                         approaches_per_object=4, force=spec.closing_force())
    check_designs(on_grid)
    off_grid = sweep_spec(tmp_path / "hand.xml", tmp_path / "design.toml", "distal_arm=0.006",
                          ["can"], approaches_per_object=4, force=spec.closing_force())
    message = _refused(off_grid, tmp_path / "results.sqlite")
    assert "needs a spring" in message and "left_j3" in message
