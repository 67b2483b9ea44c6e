"""`arte evaluate` on the sweep engine: one run per (env, seed) case (`EvalSpec`), its record
in the store (`<out>/runs/<key>.json`), the report over the finished cases (`EvalStudy`,
which `arte.sweep.run_study` runs: `evaluate`)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_json, atomic_write_text
from arte.experiments.evaluate.case import CaseResult, EvalConfig, run_case
from arte.sweep import IncompleteRecord, Result, ResultStore, Standing, run_study
from arte.sweep.records import JsonObject

if TYPE_CHECKING:
    from arte.experiments.data.scoring import PlaceScore

RESULT_VERSION = 1
TITLE = "Costmaps against the felt cost (arte evaluate)"
COST_ONLY_TITLE = "The cost layer alone (constraint map ignored) against the felt cost"

Progress = Callable[[str, float, float], None]
"""progress(stage, done, total)"""


@dataclass(frozen=True, slots=True)
class EvalSpec:
    """One case of the evaluation: `env` and `seed` under `config` (its sizes, its methods and
    its cache folder)."""

    env: str
    seed: int
    config: EvalConfig

    def key(self) -> str:
        """`<env>-s<seed>-off<n>-on<n>-p<n>`."""
        c = self.config
        return (
            f"{self.env}-s{self.seed}-off{c.offline_samples}-on{c.online_samples}"
            f"-p{c.places_per_env}"
        )

    def identity(self) -> JsonObject:
        """What decides the case's places, truth and predictions. The methods are not in it:
        a stored case short of some is completed (`check_case`), not recomputed."""
        c = self.config
        return {
            "env": self.env,
            "seed": self.seed,
            "offline_samples": c.offline_samples,
            "online_samples": c.online_samples,
            "places_per_env": c.places_per_env,
        }


def study_specs(config: EvalConfig) -> list[EvalSpec]:
    """Every (env, seed) of `config`, env by env."""
    return [EvalSpec(e, s, config) for e in config.envs for s in config.seeds]


def _case_of(spec: EvalSpec, record: object) -> CaseResult:
    """The case a stored record holds; ValueError (InputError) when it is not one of `spec`'s
    env, seed and places with a prediction per place."""
    case = CaseResult.from_json(record)
    if (case.env, case.seed) != (spec.env, spec.seed):
        raise ValueError(f"a case of {case.env} seed {case.seed}")
    n, places = len(case.places), spec.config.places_per_env
    if n != places or len(case.truth_raw) != n or len(case.truth_level) != n:
        raise ValueError(f"{n} places, not {places}")
    for m, p in case.pred.items():
        if len(p) != n or len(case.pred_lethal.get(m, ())) != n:
            raise ValueError(f"method {m}: not a prediction per place")
    return case


def check_sound(spec: EvalSpec, record: Result) -> None:
    """The store's check of a case whose truth and predictions can be reused."""
    _case_of(spec, record)


def check_case(spec: EvalSpec, record: Result) -> None:
    """The study store's check: a sound case (`check_sound`) with a prediction of every method
    of the spec; one short of some is partial (`IncompleteRecord`): the run completes it."""
    case = _case_of(spec, record)
    lacking = [m for m in spec.config.methods if m not in case.pred]
    if lacking:
        raise IncompleteRecord(
            f"no predictions of {', '.join(lacking)} (computed now; the truth and the other "
            "methods' predictions are kept)"
        )


def run_spec(root: str, progress: Progress | None, spec: EvalSpec) -> Result:
    """One case (the engine's run function): `run_case` as its record, reusing the truth and
    the predictions of a sound stored case of `spec` (one short of some methods) under
    `root`."""
    stored = ResultStore(root, RESULT_VERSION, check=check_sound).load(spec)
    reuse = None if stored is None else CaseResult.from_json(stored)
    return run_case(spec.env, spec.seed, spec.config, progress, reuse=reuse).to_json()


def score_cases(
    cases: Sequence[CaseResult], config: EvalConfig, constraint: bool = True
) -> list[PlaceScore]:
    """PlaceScores per method and env (all seeds of it) and pooled. `constraint=False` scores
    the cost layer alone (the model's estimate), ignoring the constraint map's lethal cells."""
    from arte.experiments.data.scoring import POOLED, score  # matplotlib: only to score

    out = []
    for method in config.methods:
        for env in [*config.envs, POOLED]:
            sel = [c for c in cases if env == POOLED or c.env == env]
            if not sel:
                continue
            pred = np.concatenate([c.pred[method] for c in sel])
            lethal = np.concatenate([c.pred_lethal[method] for c in sel])
            if not constraint:
                lethal = np.zeros_like(lethal)
            truth = np.concatenate([c.truth_level for c in sel])
            groups = np.concatenate([[f"{c.env}/{c.seed}"] * len(c.places) for c in sel])
            measured = ~np.isnan(truth)  # unmeasured places: counted in the notes
            pred, lethal, truth, groups = (
                pred[measured],
                lethal[measured],
                truth[measured],
                groups[measured],
            )
            out.append(score(method, env, pred, lethal, truth, groups=groups, n_boot=config.n_boot))
    return out


class EvalOutput(TypedDict):
    """What `evaluate` returns: the scores as JSON and the report's paths by name (md, json,
    png)."""

    scores: list[JsonObject]
    paths: dict[str, str]


def _notes(cases: Sequence[CaseResult], config: EvalConfig, command: str) -> list[str]:
    unmeasured = sum(int(np.isnan(c.truth_level).sum()) for c in cases)
    notes = [
        f"{len(config.envs)} env(s) x {len(config.seeds)} seed(s); {config.places_per_env} places "
        "per env and seed, chosen from the seed before any model ran (five strata, half on and "
        "half off the routes); lethal places scored as the top cost, never dropped.",
        f"Off model on {config.offline_samples} offline samples; every method after the same "
        f"online stream of >= {min(c.samples_online for c in cases)} samples.",
        "Truth: the probe's C_r over the 0.5 m the wheels cross, online condition, on the class "
        "scale of the Off bins. Mean's cost is the C_n average: its MAE is not on that scale.",
        "95 % intervals: percentile bootstrap over places (pooled: stratified by env and seed).",
        f"Places the probe could not measure (too few IMU samples even over 1 m), left out of "
        f"every method's score alike: {unmeasured}.",
    ]
    if command:
        notes.insert(0, f"Command: `{command}`")
    return notes


def write_evaluation(
    cases: Sequence[CaseResult], config: EvalConfig, out: Path, command: str, standing: Standing
) -> EvalOutput:
    """The report over the finished `cases`: scores.md / .json / .png, the same of the cost
    layer alone in cost_only/, and cases.json (every place, its truth and every prediction,
    and where the runs stand); the cases `standing` lacks are listed at the end of scores.md.
    Before any case has finished: scores.md and scores.json say so, without a table."""
    from arte.experiments.data.scoring import write_report

    tail = standing.missing_lines()
    atomic_write_json(
        out / "cases.json",
        {"command": command, **standing.missing_doc(), "cases": [c.to_json() for c in cases]},
        indent=None,
    )
    if not cases:
        lines = [f"# {TITLE}", "", "No case has finished yet.", ""]
        if command:
            lines += [f"Command: `{command}`", ""]
        md = atomic_write_text(out / "scores.md", "\n".join([*lines, *tail]) + "\n")
        doc = {"title": TITLE, "notes": [], "scores": [], **standing.missing_doc()}
        js = atomic_write_json(out / "scores.json", doc, indent=2, newline=True)
        return {"scores": [], "paths": {"md": str(md), "json": str(js)}}
    notes = _notes(cases, config, command)
    scores = score_cases(cases, config)
    paths = write_report(scores, out, TITLE, notes, tail)
    # The cost layer alone: what the model estimates, without the constraint map's lethal cells
    # (the constraint map marks vegetation taller than 0.25 m too, which the robot drives through).
    write_report(score_cases(cases, config, constraint=False), out / "cost_only",
                 COST_ONLY_TITLE, notes, tail)  # fmt: skip
    return {"scores": [s.to_json() for s in scores], "paths": {k: str(v) for k, v in paths.items()}}


@dataclass(slots=True)
class EvalStudy:
    """The evaluation on the sweep engine (`arte.sweep.Study`): its cases stored in
    `<out>/runs/`, its report (`write_evaluation`) in `out`, rewritten after every case.

    Attributes:
        config: what it runs.
        out: the report's folder.
        command: the command line the report names.
        progress: hears of each case's stages (in this process only: `config.workers` 1) and of
            the finished cases (`"cases"`, done, total) at every report.
        written: what the last report wrote (None before the first).
    """

    config: EvalConfig
    out: Path
    command: str = ""
    progress: Progress | None = None
    written: EvalOutput | None = None

    def prepare(self, specs: Sequence[EvalSpec]) -> None:
        """Refuse an `out` that is a file or cannot be written (InputError); `EvalConfig`
        checked the envs, seeds, methods and sizes when it was made."""
        out = self.out
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out} is a file, not a folder")
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        try:
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise InputError(f"cannot write to --out {out}: {exc}") from exc

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`, a case short of a method partial (`check_case`)."""
        return ResultStore(self.out / "runs", RESULT_VERSION, check=check_case)

    def run_fn(self) -> Callable[[EvalSpec], Result]:
        """`run_spec` into this study's store, with `progress` when the cases run here."""
        progress = self.progress if self.config.workers == 1 else None
        return functools.partial(run_spec, str(self.out / "runs"), progress)

    def label(self, spec: EvalSpec, record: Result) -> str:
        """`<key>: <n> places, <methods>`."""
        case = CaseResult.from_json(record)
        return f"{spec.key()}: {len(case.places)} places, {', '.join(case.pred)}"

    def write_report(self, standing: Standing) -> None:
        """`write_evaluation` of the finished cases, in the specs' order."""
        cases = [CaseResult.from_json(standing.results[k]) for k in standing.keys
                 if k in standing.results]  # fmt: skip
        if self.progress is not None:
            self.progress("cases", len(cases), len(standing.keys))
        self.written = write_evaluation(cases, self.config, self.out, self.command, standing)


def evaluate(
    config: EvalConfig,
    out_dir: str | Path,
    progress: Progress | None = None,
    command: str = "",
    report: Callable[[str], None] | None = None,
) -> EvalOutput:
    """Run every (env, seed) case not stored in `<out>/runs/` (or the methods a stored case
    lacks) through `arte.sweep.run_study`, score, and write the report (`write_evaluation`).
    `report` gets the engine's messages (a damaged record recomputed, a case completed;
    default: stderr). SweepError when some case failed (the others stored, the report
    written)."""
    study = EvalStudy(config, Path(out_dir), command, progress)
    run_study(study, study_specs(config), workers=config.workers, progress=False, report=report)
    assert study.written is not None  # run_study writes the report before any run
    return study.written
