"""The one observer type of a loop: told when the loop starts, after each cycle, and when it
ends, whatever ended it.

The simulator episode (`arte.runners.episode.navigate`: a cycle is the simulator's
`StepOutput`) and the bag runner (`arte.runners.bag`: a cycle is the stream's `Cycle`) take a
sequence of them. An observer sees what the loop did (the cycle, what `Arte.process` made of it,
and the loop) and must not change the loop. `each_cycle(fn)` makes a function an observer of
the cycles.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

from arte.pipeline.arte import Arte, CycleResult

StepT = TypeVar("StepT", contravariant=True)


class Observer(Generic[StepT]):
    """An observer of a loop whose cycles are `StepT`s. Every method does nothing unless
    overridden."""

    def start(self, arte: Arte) -> None:
        """Before the first cycle."""

    def cycle(self, step: StepT, result: CycleResult, arte: Arte) -> None:
        """After each cycle: the cycle's input, what `Arte.process` did with it, the loop."""

    def end(self, arte: Arte) -> None:
        """After the last cycle, also when the loop stopped on an exception."""


class EachCycle(Observer[StepT]):
    """`fn(step, result, arte)` after each cycle (`each_cycle`)."""

    def __init__(self, fn: Callable[[StepT, CycleResult, Arte], object]) -> None:
        self.fn = fn

    def cycle(self, step: StepT, result: CycleResult, arte: Arte) -> None:
        self.fn(step, result, arte)


def each_cycle(fn: Callable[[StepT, CycleResult, Arte], object]) -> Observer[StepT]:
    """An observer that calls `fn(step, result, arte)` after each cycle."""
    return EachCycle(fn)
