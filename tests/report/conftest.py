"""Markers and shared fixtures of the report tests."""

from __future__ import annotations

import pytest

import underact
from underact.analysis.actuation import GivenTension
from underact.analysis.equilibrium import analyze_grasp
from underact.analysis.result import EquilibriumResult
from underact.model.demo import DEMO_TENSION_N
from underact.model.grasp import Grasp
from underact.model.hand import Hand


@pytest.fixture(scope="module")
def demo() -> tuple[Hand, list[Grasp]]:
    """The demo gripper and its stable, unbalanced and slipping grasps."""
    return underact.load_demo()


@pytest.fixture(scope="module")
def results(demo: tuple[Hand, list[Grasp]]) -> list[EquilibriumResult]:
    """The demo grasps analysed at the demo tension."""
    hand, grasps = demo
    return [analyze_grasp(hand, g, actuation=GivenTension({"hand": DEMO_TENSION_N}),
                          backend="nnls") for g in grasps]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "chromium: loads a report in headless Chromium (/usr/bin/chromium); skipped "
                   "where it is not installed")
