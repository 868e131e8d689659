"""Bad numbers inside an MJCF are refused when the hand loads, naming the file and the element.

MuJoCo compiles ``nan``/``inf`` in most numeric attributes (it only prints a warning) and makes
a joint with an inverted or empty ``range`` silently unlimited; each case below must instead be
one ``ModelError`` at :meth:`Hand.from_file` that names the file, the joint / tendon / actuator /
body, and the attribute. Expectations are written from the MJCF text, not from the messages.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from underact import Hand, ModelError

# Two-joint finger: a fixed tendon "flexor" driven by actuator "pull", and a spatial tendon
# "routed" over sites with a pulley.
_HAND = """<mujoco model="values">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="palm">
      <geom name="palm_box" type="box" size="0.03 0.015 0.005"/>
      <site name="s0" pos="0 0 -0.005"/>
      <body name="link1" pos="0 0 -0.01">
        <joint name="j1" type="hinge" axis="0 1 0" range="0 1.6" stiffness="0.01"
               springref="0.1"/>
        <geom name="bone1" type="capsule" fromto="0 0 0 0 0 -0.04" size="0.006" mass="0.01"/>
        <site name="s1" pos="0.004 0 -0.02"/>
        <body name="link2" pos="0 0 -0.04">
          <joint name="j2" type="hinge" axis="0 1 0" range="0 1.6" stiffness="0.02"/>
          <geom name="bone2" type="capsule" fromto="0 0 0 0 0 -0.03" size="0.006" mass="0.01"/>
          <site name="s2" pos="0.004 0 -0.015"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="flexor">
      <joint joint="j1" coef="-0.01"/>
      <joint joint="j2" coef="-0.006"/>
    </fixed>
    <spatial name="routed">
      <site site="s0"/><site site="s1"/>
      <pulley divisor="2"/>
      <site site="s1"/><site site="s2"/>
    </spatial>
  </tendon>
  <actuator>
    <motor name="pull" tendon="flexor" gear="1"/>
  </actuator>
</mujoco>
"""

# case → (text in _HAND, its replacement, words the message must contain)
_BAD_VALUES: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "nan-stiffness": ('stiffness="0.01"', 'stiffness="nan"', ("'j1'", "stiffness", "nan")),
    "inf-stiffness": ('stiffness="0.02"', 'stiffness="inf"', ("'j2'", "stiffness", "inf")),
    "nan-springref": ('springref="0.1"', 'springref="nan"', ("'j1'", "springref", "nan")),
    "inf-springref": ('springref="0.1"', 'springref="-inf"', ("'j1'", "springref", "inf")),
    "nan-ref": ('stiffness="0.02"', 'stiffness="0.02" ref="nan"', ("'j2'", "ref", "nan")),
    "nan-axis": ('<joint name="j2" type="hinge" axis="0 1 0"',
                 '<joint name="j2" type="hinge" axis="0 nan 0"', ("'j2'", "axis", "nan")),
    "inverted-range": ('range="0 1.6" stiffness="0.01"', 'range="1.6 0" stiffness="0.01"',
                       ("'j1'", "range", "1.6", "lower")),
    "inverted-negative-range": ('range="0 1.6" stiffness="0.02"',
                                'range="-0.2 -0.5" stiffness="0.02"',
                                ("'j2'", "range", "-0.2", "-0.5", "lower")),
    "empty-range": ('range="0 1.6" stiffness="0.02"', 'range="0.7 0.7" stiffness="0.02"',
                    ("'j2'", "range", "0.7", "unlimited")),
    "nan-range": ('range="0 1.6" stiffness="0.01"', 'range="nan 1.6" stiffness="0.01"',
                  ("'j1'", "range", "nan")),
    "nan-coefficient": ('coef="-0.01"', 'coef="nan"', ("'flexor'", "'j1'", "coefficient",
                                                       "nan")),
    "inf-coefficient": ('coef="-0.006"', 'coef="inf"', ("'flexor'", "'j2'", "coefficient",
                                                        "inf")),
    "nan-pulley-divisor": ('divisor="2"', 'divisor="nan"', ("'routed'", "divisor", "nan")),
    "nan-gear": ('gear="1"', 'gear="nan"', ("'pull'", "gear", "nan")),
    "inf-gear": ('gear="1"', 'gear="inf"', ("'pull'", "gear", "inf")),
    "nan-body-pos": ('<body name="link2" pos="0 0 -0.04">', '<body name="link2" pos="0 nan -0.04">',
                     ("'link2'", "pos", "nan")),
    "nan-body-orientation": ('<body name="link1" pos="0 0 -0.01">',
                             '<body name="link1" pos="0 0 -0.01" euler="0 nan 0">',
                             ("'link1'", "orientation", "nan")),
    "nan-geom-pos": ('type="box" size="0.03 0.015 0.005"',
                     'type="box" size="0.03 0.015 0.005" pos="0 nan 0"',
                     ("'palm_box'", "pos", "nan")),
    "nan-site-pos": ('<site name="s2" pos="0.004 0 -0.015"/>',
                     '<site name="s2" pos="0.004 nan -0.015"/>', ("'s2'", "pos", "nan")),
}


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """MuJoCo appends its NaN warnings to MUJOCO_LOG.TXT in the working folder: keep it here."""
    monkeypatch.chdir(tmp_path)


def _write(tmp_path: Path, text: str, name: str = "hand.xml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _bad(case: str) -> str:
    old, new, _ = _BAD_VALUES[case]
    assert _HAND.count(old) == 1, f"case {case!r}: {old!r} must occur once in the good hand"
    return _HAND.replace(old, new)


def test_the_good_hand_loads_with_the_values_it_states(tmp_path: Path) -> None:
    hand = Hand.from_file(_write(tmp_path, _HAND))
    assert hand.joint_names == ("j1", "j2")
    np.testing.assert_array_equal(hand.joint_stiffness, [0.01, 0.02])
    np.testing.assert_array_equal(hand.spring_reference, [0.1, 0.0])
    np.testing.assert_array_equal(hand.joint_ranges, [[0.0, 1.6], [0.0, 1.6]])
    assert hand.actuator_names == ("pull", "routed")


@pytest.mark.parametrize("case", sorted(_BAD_VALUES))
def test_a_bad_value_is_one_model_error_naming_file_element_and_attribute(
        tmp_path: Path, case: str) -> None:
    path = _write(tmp_path, _bad(case), name=f"{case} hand.xml")
    with pytest.raises(ModelError) as info:
        Hand.from_file(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    message = message.removeprefix(f"{path}: ")  # the file name holds the case's words too
    for word in _BAD_VALUES[case][2]:
        assert word in message, f"{word!r} not in {message!r}"


@pytest.mark.parametrize("case", ["nan-stiffness", "inverted-range", "nan-coefficient"])
def test_a_bad_value_in_an_xml_string_names_its_source(case: str) -> None:
    with pytest.raises(ModelError, match=r"^gripper\.xml \(generated\): "):
        Hand.from_xml_string(_bad(case), source="gripper.xml (generated)")


def test_only_the_bad_joint_is_named(tmp_path: Path) -> None:
    with pytest.raises(ModelError) as info:
        Hand.from_file(_write(tmp_path, _bad("nan-stiffness")))
    assert "'j1'" in str(info.value)
    assert "'j2'" not in str(info.value)


def test_every_bad_joint_is_named_in_one_message(tmp_path: Path) -> None:
    text = _HAND.replace('stiffness="0.01"', 'stiffness="nan"').replace(
        'stiffness="0.02"', 'stiffness="inf"')
    with pytest.raises(ModelError) as info:
        Hand.from_file(_write(tmp_path, text))
    assert "'j1'" in str(info.value) and "'j2'" in str(info.value)


def test_an_inverted_range_in_degrees_is_reported_as_written(tmp_path: Path) -> None:
    """MuJoCo keeps an inverted range unconverted (it converts limited ranges only)."""
    text = _HAND.replace('angle="radian"', 'angle="degree"').replace(
        'range="0 1.6" stiffness="0.01"', 'range="90 0" stiffness="0.01"')
    with pytest.raises(ModelError, match=r"'j1'.*range 90 > 0"):
        Hand.from_file(_write(tmp_path, text))


def test_a_joint_without_range_loads_unlimited(tmp_path: Path) -> None:
    hand = Hand.from_file(_write(tmp_path, _HAND.replace(' range="0 1.6"', "")))
    np.testing.assert_array_equal(hand.joint_ranges, [[-math.inf, math.inf]] * 2)


def test_an_explicitly_unlimited_joint_with_a_good_range_loads(tmp_path: Path) -> None:
    text = _HAND.replace('range="0 1.6" stiffness="0.01"',
                         'range="0 1.6" limited="false" stiffness="0.01"')
    hand = Hand.from_file(_write(tmp_path, text))
    np.testing.assert_array_equal(hand.joint_ranges[0], [-math.inf, math.inf])
    np.testing.assert_array_equal(hand.joint_ranges[1], [0.0, 1.6])


def test_a_half_infinite_range_loads(tmp_path: Path) -> None:
    """An infinite bound is a meaningful limit (none on that side), not a bad number."""
    text = _HAND.replace('range="0 1.6" stiffness="0.01"', 'range="0 inf" stiffness="0.01"')
    hand = Hand.from_file(_write(tmp_path, text))
    np.testing.assert_array_equal(hand.joint_ranges[0], [0.0, math.inf])


def test_a_design_variant_of_a_good_hand_still_loads(tmp_path: Path) -> None:
    hand = Hand.from_file(_write(tmp_path, _HAND))
    variant = hand.with_parameters(tendon_coefficients={("flexor", "j1"): -0.012},
                                   stiffness={"j2": 0.03})
    np.testing.assert_array_equal(variant.joint_stiffness, [0.01, 0.03])
