"""The commands' progress without a terminal: a line at each task's start, then at most one
every LINE_EVERY_S seconds, and one at its end (rich alone prints nothing until the work ends)."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from arte.cli import progress
from arte.cli.progress import Progress


def _lines(buf: io.StringIO) -> list[str]:
    return [line for line in buf.getvalue().splitlines() if line.strip()]


def test_without_a_terminal_each_task_says_its_start_its_pace_and_its_end(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    buf = io.StringIO()
    clock = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    with Progress(console=Console(file=buf, force_terminal=False, width=120)) as bar:
        task = bar.add_task("collecting samples", total=500)
        assert _lines(buf) == ["collecting samples ..."]  # at once, not at the end
        bar.update(task, completed=10)
        clock[0] += 3.0
        bar.update(task, completed=40)
        assert len(_lines(buf)) == 1  # nothing within LINE_EVERY_S
        clock[0] += progress.LINE_EVERY_S
        bar.update(task, completed=120)
        assert _lines(buf)[-1] == "collecting samples: 120/500"
        bar.advance(task, 380)
        assert _lines(buf)[-1] == "collecting samples: 500/500"
        n = len(_lines(buf))
        bar.update(task, completed=500)
        assert len(_lines(buf)) == n  # the end is said once


def test_on_a_terminal_it_is_rich_bar_alone() -> None:
    buf = io.StringIO()
    with Progress(console=Console(file=buf, force_terminal=True, width=120)) as bar:
        task = bar.add_task("collecting samples", total=2)
        bar.update(task, completed=2)
    assert "collecting samples ..." not in buf.getvalue()
    assert "collecting samples: 2/2" not in buf.getvalue()
