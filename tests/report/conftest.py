"""Markers of the report tests."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "chromium: loads a report in headless Chromium (/usr/bin/chromium); skipped "
                   "where it is not installed")
