"""The search on the sweep engine: `SearchStudy` (the `Study` protocol: the benchmark's store
and run function, a progress tag, the report) and `run_search`, which runs phase 1, selects, and
runs phase 2 once phase 1 is complete."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arte.experiments.eru_search.benchmarks import Benchmark
from arte.experiments.eru_search.plan import SearchPlan
from arte.experiments.eru_search.report import figure_key, write_report
from arte.experiments.eru_search.selection import SearchState, verdict
from arte.sweep import Result, ResultStore, Spec, Standing
from arte.sweep import run_study as run_on_engine

Say = Callable[[str], None]


@dataclass
class SearchStudy:
    """The search as a `Study`: `plan` on `bench`, its runs and report in `out`, `command`
    written into the report; `say` (optional) gets one line per new result."""

    plan: SearchPlan
    bench: Benchmark
    out: Path
    command: str = ""
    say: Say | None = None
    _keys: tuple[str, ...] = field(default=(), repr=False)
    _seen: set[str] = field(default_factory=set, repr=False)
    _drawn: tuple[object, ...] = field(default=(), repr=False)

    def store(self) -> ResultStore:
        """The benchmark's store in `out`: `<out>/runs/<key>.json`."""
        return self.bench.store(self.out)

    def prepare(self, specs: Sequence[Spec]) -> None:
        """The benchmark reads what the runs still to do need (`Benchmark.check_data`): a
        missing data set fails here, before any run."""
        self.bench.check_data(_todo(self.store(), list(specs)))

    def run_fn(self) -> Callable[[Any], Result]:
        """The benchmark's own run function."""
        return self.bench.run_fn()

    def label(self, spec: Spec, record: Result) -> str:
        """'<key>: <final accuracy>'."""
        return f"{spec.key()}: {record['final_accuracy']:.3f}"

    def state(self, extra: Mapping[str, Result] | None = None) -> SearchState:
        """Where the search stands from the store (and `extra` records by key)."""
        store = self.store()
        more = dict(extra or {})

        def finished(specs: Sequence[Spec]) -> dict[str, Result]:
            got = store.finished(specs)
            got.update({s.key(): more[s.key()] for s in specs if s.key() in more})
            return got

        return SearchState.build(self.plan, self.bench, finished)

    def write_report(self, standing: Standing) -> None:
        """Rewrite eru_search.md / .json / .png from both phases' stored runs (the runs of the
        phase in progress as `standing` has them, its failures listed)."""
        state = self.state(standing.results)
        drawn = figure_key(state)  # phase 2's runs leave the selection grid as it is
        figure = drawn != self._drawn or not (self.out / "eru_search.png").is_file()
        write_report(
            self.plan, self.bench, state, self.out, self.command, standing.failures, figure
        )
        self._drawn = drawn
        if standing.keys != self._keys:  # a phase starts: what is stored is not news
            self._keys, self._seen = standing.keys, set(standing.results)
            return
        for key in standing.keys:
            if key in standing.results and key not in self._seen:
                self._seen.add(key)
                if self.say is not None:
                    done = sum(k in standing.results for k in standing.keys)
                    acc = standing.results[key]["final_accuracy"]
                    self.say(f"[{done}/{len(standing.keys)}] {key}: final accuracy {acc:.3f}")


def _todo(store: ResultStore, specs: Sequence[Spec]) -> list[Spec]:
    return [s for s in specs if store.lookup(s).result is None]


def run_search(
    plan: SearchPlan,
    bench: Benchmark,
    out: str | os.PathLike[str],
    workers: int = 1,
    ray_address: str | None = None,
    command: str = "",
    say: Say | None = None,
    report: Callable[[str], None] | None = None,
) -> SearchState:
    """Run the search in `out` (resumable: stored runs are skipped) and return where it stands.

    Phase 1 runs first; once every phase-1 run is stored, the setting is selected and phase 2
    runs. The report is rewritten before any run and after every run of either phase. The
    data each phase needs is read before its first run (a missing data set fails there).
    `say` gets the progress lines (one per phase and per run), `report` the engine's messages.
    Raises `SweepError` after a phase in which some runs failed (phase 2 does not start then).
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    tell: Say = say if say is not None else (lambda msg: None)
    study = SearchStudy(plan, bench, folder, command, tell)
    store = study.store()
    state = study.state()
    specs1 = [p.spec for p in state.phase1]
    todo1 = _todo(store, specs1)
    tell(
        f"phase 1 (selection, seeds {', '.join(map(str, plan.selection_seeds))}): "
        f"{len(specs1)} runs, {len(specs1) - len(todo1)} stored; "
        f"report: {folder / 'eru_search.md'}"
    )
    run_on_engine(study, specs1, workers, ray_address, progress=False, report=report)
    state = study.state()
    if state.selected is None or not state.phase2:
        tell("phase 1 is incomplete: no selection, phase 2 not started")
        return state
    sel = state.selected
    specs2 = [p.spec for p in state.phase2]
    todo2 = _todo(store, specs2)
    tell(
        f"selected λ={sel.arm.lam:g}, τ={sel.arm.tau:g} (score {sel.mean:.2f} %, standard "
        f"error {sel.se:.2f}); phase 2 (confirmation, seeds {', '.join(map(str, plan.confirm_seeds))}): "
        f"{len(specs2)} runs, {len(specs2) - len(todo2)} stored"
    )
    run_on_engine(study, specs2, workers, ray_address, progress=False, report=report)
    state = study.state()
    seeds = ", ".join(map(str, plan.confirm_seeds))
    for p in state.comparisons[:2]:
        tell(verdict(p, seeds))
    return state


__all__ = ["SearchStudy", "run_search"]
