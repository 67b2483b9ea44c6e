"""A crashing test is one clear failure and the rest still run; a run that ran fewer tests than
it collected fails with both counts (tests/conftest.py, the Makefile's pytest flags).

Each case runs a real pytest with pytest-xdist in a subprocess, on a folder holding this
project's conftest and tests that abort their process (as a oneDNN fault does)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CRASHING = textwrap.dedent(
    """
    import os
    import pytest

    @pytest.mark.parametrize("i", range(6))
    def test_dies(i):
        os.abort()

    @pytest.mark.parametrize("i", range(6))
    def test_lives(i):
        assert i >= 0

    @pytest.mark.slow
    def test_deselected():
        pass
    """
)


def _run(tmp_path: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_crashing.py").write_text(CRASHING)
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    slow: long\n")
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-n",
            "2",
            "-m",
            "not slow",
            "-p",
            "no:randomly",
            *flags,
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.timeout(300)
def test_crashed_workers_name_their_test_and_the_rest_still_run(tmp_path):
    proc = _run(tmp_path, "--max-worker-restart=100")
    out = proc.stdout
    assert proc.returncode == 1
    assert out.count("crashed while running 'test_crashing.py::test_dies[") >= 6
    assert "tests collected: 12, ran: 12" in out
    assert "6 failed, 6 passed" in out
    assert "FEWER TESTS RAN" not in out


@pytest.mark.timeout(300)
def test_a_run_that_gives_up_on_crashed_workers_fails_with_both_counts(tmp_path):
    proc = _run(tmp_path, "--max-worker-restart=1")
    out = proc.stdout
    assert proc.returncode != 0, out[-3000:]
    line = next(x for x in out.splitlines() if x.startswith("tests collected: 12, ran: "))
    assert int(line.rsplit(" ", 1)[1]) < 12
    assert "FEWER TESTS RAN THAN WERE COLLECTED" in out
