"""Shared fixtures. Optional system parts skip their tests locally; under CI
(ARTE_REQUIRE_OPTIONAL=1) a skip of such a test is turned into a failure.

The run also counts what it ran: a test counts once it reported a call, or a skip or failure at
any stage (a test whose pytest-xdist worker crashed is reported failed, naming the worker and the
test). If fewer tests ran than were collected (deselected ones aside), for instance because
pytest-xdist gave up replacing crashed workers, the run fails and says so with both counts.

The workers of a parallel run declare themselves as a study's do (`core.threads.sharing_cores`):
each test's loop takes its share of the machine, so two workers on two cores do not each start
a helper thread (tests that are about the cores set `ArteConfig.cores` themselves)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from arte.core.threads import LOOPS_ENV

if "PYTEST_XDIST_WORKER_COUNT" in os.environ:
    os.environ.setdefault(LOOPS_ENV, os.environ["PYTEST_XDIST_WORKER_COUNT"])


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


_RAN: set[str] = set()
_COUNTS: list[str] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Record each test that ran: its call reported, or it was skipped or failed anywhere."""
    if report.when == "call" or report.outcome != "passed":
        _RAN.add(report.nodeid)


def _is_xdist_worker(config: pytest.Config) -> bool:
    return hasattr(config, "workerinput")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Under ARTE_REQUIRE_OPTIONAL=1 (CI) a missing optional dependency fails the run; on the
    controller, a run that ran fewer tests than it collected fails, with both counts."""
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if os.environ.get("ARTE_REQUIRE_OPTIONAL") == "1" and _MISSING:
        if reporter is not None:
            for line in _MISSING:
                reporter.write_line(f"REQUIRED OPTIONAL PART MISSING: {line}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    if _is_xdist_worker(session.config) or session.config.option.collectonly:
        return
    collected, ran = session.testscollected, len(_RAN)
    _COUNTS.append(f"tests collected: {collected}, ran: {ran}")
    if ran < collected and exitstatus != pytest.ExitCode.INTERRUPTED:
        _COUNTS.append(
            f"FEWER TESTS RAN THAN WERE COLLECTED: {collected - ran} never ran "
            "(crashed workers past --max-worker-restart, or an internal error)"
        )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """The counts of `pytest_sessionfinish`, on lines of their own in the summary."""
    for i, line in enumerate(_COUNTS):
        terminalreporter.write_line(line, red=i > 0, bold=i > 0)
