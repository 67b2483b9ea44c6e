"""The progress bar of the `arte` commands: rich's, and plain lines where there is no terminal.

rich draws its bar only on a terminal; with stdout a pipe or a file (a CI log, `nohup`, `|
tee`) it prints nothing until the work ends, so a command that collects a tour for a minute
looks dead. This `Progress` prints a line as each task starts, then at most one every
`LINE_EVERY_S` seconds per task and one when it ends."""

from __future__ import annotations

import time
from typing import Any

from rich import progress as rich_progress

LINE_EVERY_S = 10.0


class Progress(rich_progress.Progress):
    """rich's Progress; without a terminal, plain lines: at the start of each task, then every
    `LINE_EVERY_S` seconds and when it completes."""

    def __init__(self, *columns: Any, **kwargs: Any) -> None:
        super().__init__(*columns, **kwargs)
        self._plain = not self.console.is_terminal
        self._said: dict[rich_progress.TaskID, float] = {}

    def add_task(self, description: str, *args: Any, **kwargs: Any) -> rich_progress.TaskID:
        task = super().add_task(description, *args, **kwargs)
        if self._plain:
            self.console.print(f"{description} ...", highlight=False, markup=False)
            self._said[task] = time.monotonic()
        return task

    def update(self, task_id: rich_progress.TaskID, **kwargs: Any) -> None:
        super().update(task_id, **kwargs)
        if not self._plain:
            return
        now = time.monotonic()
        task = next(t for t in self.tasks if t.id == task_id)
        done, total, text = task.completed, task.total, task.description
        finished = total is not None and done >= total
        if finished and self._said.get(task_id) == -1.0:
            return  # its end is said already
        if finished or now - self._said.get(task_id, 0.0) >= LINE_EVERY_S:
            self._said[task_id] = -1.0 if finished else now
            of = f"/{total:g}" if total is not None else ""
            self.console.print(f"{text}: {done:g}{of}", highlight=False, markup=False)

    def advance(self, task_id: rich_progress.TaskID, advance: float = 1) -> None:
        self.update(task_id, advance=advance)
