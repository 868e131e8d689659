"""Shared fixtures: analytic planar fingers and hands built from the generator."""

from __future__ import annotations

import numpy as np
import pytest

from underact.model.builtin import FingerSpec, planar_hand_xml
from underact.model.hand import Hand

BACKENDS = ["nnls", "active-set", "piqp", "clarabel"]


@pytest.fixture(params=BACKENDS, ids=BACKENDS)
def backend(request: pytest.FixtureRequest) -> str:
    if request.param == "active-set":  # numba-backed; skip where numba does not import
        pytest.importorskip("numba")
    return str(request.param)


def make_finger(n_links: int, **overrides: object) -> FingerSpec:
    lengths = (0.05, 0.04, 0.03)[:n_links]
    defaults: dict[str, object] = {
        "name": "f", "link_lengths": lengths, "moment_arms": (0.012, 0.009, 0.006)[:n_links],
        "stiffness": (0.05, 0.04, 0.03)[:n_links], "joint_range": (-1.0, 2.0),
    }
    defaults.update(overrides)
    return FingerSpec(**defaults)  # type: ignore[arg-type]


def make_hand(fingers: list[FingerSpec], **kwargs: object) -> Hand:
    return Hand.from_xml_string(planar_hand_xml(fingers, **kwargs))  # type: ignore[arg-type]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
