"""Built-in hands by name, and the one rule for turning a ``--hand`` argument into a hand.

``planar-gripper``
    The demo's two-finger, two-link gripper (30 mm half span): small objects only.
``two-finger``
    Two opposed three-link tendon fingers on a 130 mm palm (55 mm half span; links 40, 35 and
    30 mm, capsule radius 8 mm; pulley moment arms 10, 8 and 6 mm; one actuator pulling both
    finger tendons through a 1:1 pulley; springs 0.01 N·m/rad; joints 0–1.6 rad). Approach
    along the palm's −z axis; symmetric under a 180° roll about it. The pool gripper for
    household objects up to ≈ 90 mm across.
``paper-gripper``
    The paper's gripper (Fig 4) with its ad-hoc design: three 20 mm links per finger, joint
    radius 5 mm, route offsets 5 mm, springs 1 N·mm/rad, fingers 100 mm apart
    (:mod:`underact.model.gripper`).
``sdm``
    A Harvard/SDM-style hand: four two-joint fingers, one actuator, torque ratio 0.6 and
    stiffness ratio 0.5 (:mod:`underact.model.sdm_hand`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from underact.exceptions import ModelError, format_choices
from underact.model.builtin import FingerSpec, planar_hand_xml
from underact.model.demo import demo_hand_xml
from underact.model.gripper import GripperDesign, gripper_xml
from underact.model.hand import Hand
from underact.model.sdm_hand import sdm_hand_xml

__all__ = ["BUILTIN_HANDS", "builtin_hand_xml", "builtin_name", "load_hand", "two_finger_xml"]

_HALF_SPAN = 0.055  # [m]


def two_finger_xml() -> str:
    """MJCF of the ``two-finger`` gripper (module docstring)."""
    common = {"link_lengths": (0.040, 0.035, 0.030), "moment_arms": (0.010, 0.008, 0.006),
              "stiffness": (0.01, 0.01, 0.01), "joint_range": (0.0, 1.6), "link_radius": 0.008}
    left = FingerSpec(name="left", position=(-_HALF_SPAN, 0.0, -0.01),
                      xyaxes=(0, 0, -1, 0, -1, 0), **common)  # type: ignore[arg-type]
    right = FingerSpec(name="right", position=(_HALF_SPAN, 0.0, -0.01),
                       xyaxes=(0, 0, -1, 0, 1, 0), **common)  # type: ignore[arg-type]
    pairs = list(zip(left.joint_names(), right.joint_names(), strict=True))
    return planar_hand_xml((left, right), tendon="fixed", coactuation=(0.5, 0.5),
                           palm_half_size=(0.065, 0.02, 0.01), model_name="two_finger",
                           symmetry=(pairs, (0.0, 0.0, 0.0, 1.0)))


BUILTIN_HANDS: dict[str, Callable[[], str]] = {
    "planar-gripper": demo_hand_xml,
    "two-finger": two_finger_xml,
    "paper-gripper": lambda: gripper_xml(GripperDesign.ad_hoc()),
    "sdm": sdm_hand_xml,
}


def builtin_hand_xml(name: str) -> str:
    """MJCF text of a built-in hand.

    Raises
    ------
    ModelError
        Unknown name (the message lists the built-ins).
    """
    if name not in BUILTIN_HANDS:
        raise ModelError(f"no built-in hand {name!r}; built-ins are "
                         f"{format_choices(BUILTIN_HANDS)}")
    return BUILTIN_HANDS[name]()


_MARK = "builtin:"  # the source of a hand load_hand made from a built-in's name


def load_hand(name_or_path: str | Path) -> Hand:
    """A built-in hand by name, else the MJCF/URDF file at that path."""
    text = str(name_or_path)
    if text in BUILTIN_HANDS:
        return Hand.from_xml_string(builtin_hand_xml(text), source=f"{_MARK}{text}")
    if not Path(text).exists() and not text.endswith((".xml", ".urdf", ".mjcf")):
        raise ModelError(f"{text}: neither a hand file nor a built-in hand "
                         f"({format_choices(BUILTIN_HANDS)})")
    return Hand.from_file(text)


def builtin_name(hand: Hand) -> str | None:
    """The built-in's name of a hand :func:`load_hand` made from one; None for any other."""
    source = str(hand.source)
    return source.removeprefix(_MARK) if source.startswith(_MARK) else None
