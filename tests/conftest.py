"""Shared fixtures. The ground-truth data lives in ``../shared`` beside the checkout (set
``RCSS_SHARED`` to point elsewhere)."""

from __future__ import annotations

from pathlib import Path

import pytest

from paths import DATA, TRANSCRIPTS


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")
    config._cwd_before = _listing(Path.cwd())


def _listing(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def pytest_sessionfinish(session, exitstatus):
    """The suite leaves nothing in the working directory: a test that writes a default
    output (a case log, a report) there fails the run."""
    before = getattr(session.config, "_cwd_before", None)
    if before is None:
        return
    left = sorted(_listing(Path.cwd()) - before - {".pytest_cache", ".hypothesis"})
    if left:
        session.config.pluginmanager.get_plugin("terminalreporter").write_line(
            f"the tests left these in the working directory: {', '.join(left)}", red=True
        )
        session.exitstatus = 1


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


@pytest.fixture
def daemon():
    """Start ``fakeserver serve`` subprocesses as users run them (``daemon(args, ...)``:
    :class:`~fakeserver.commands.processes.Daemon`, up once its control socket answers);
    every one started is stopped at the test's end."""
    from fakeserver.commands.processes import Daemon

    started: list = []

    def start(args=(), **kw):
        d = Daemon(args, **kw)
        started.append(d)
        return d

    yield start
    for d in started:
        d.stop()
