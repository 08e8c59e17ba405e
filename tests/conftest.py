"""Shared fixtures. The ground-truth data lives in ``../shared`` beside the checkout (set
``RCSS_SHARED`` to point elsewhere)."""

from __future__ import annotations

from pathlib import Path

import pytest

from paths import DATA, TRANSCRIPTS


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")


@pytest.fixture(scope="session")
def transcripts_dir() -> Path:
    if not TRANSCRIPTS.is_dir():
        pytest.fail(f"ground-truth transcripts not found at {TRANSCRIPTS} (set RCSS_SHARED)")
    return TRANSCRIPTS


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA.is_dir():
        pytest.fail(f"shared traces not found at {DATA} (set RCSS_SHARED)")
    return DATA
