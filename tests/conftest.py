"""Shared fixtures. Optional system parts skip their tests locally; under CI
(ARTE_REQUIRE_OPTIONAL=1) a skip of such a test is turned into a failure."""

from __future__ import annotations

import os

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def require_or_skip(reason: str) -> None:
    """Skip (locally) or fail (when CI asks for every optional part) with `reason`."""
    if os.environ.get("ARTE_REQUIRE_OPTIONAL") == "1":
        pytest.fail(f"required optional part missing: {reason}")
    pytest.skip(reason)


_MISSING: list[str] = []


def pytest_collectreport(report: pytest.CollectReport) -> None:
    """Record modules skipped by `pytest.importorskip` (a missing optional dependency)."""
    if report.skipped and "could not import" in str(report.longrepr):
        _MISSING.append(f"{report.nodeid}: {report.longrepr}")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Under ARTE_REQUIRE_OPTIONAL=1 (CI) a missing optional dependency fails the run."""
    if os.environ.get("ARTE_REQUIRE_OPTIONAL") == "1" and _MISSING:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            for line in _MISSING:
                reporter.write_line(f"REQUIRED OPTIONAL PART MISSING: {line}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
