"""Table II's run records: what one run measured, typed.

`Table2Run` is what `run_table2` returns (as `to_json()`, the sweep engine's result); the
engine's store writes it with its envelope (`version`, `key`, `spec`) in front, which
`StoredRun` reads back. Their JSON is the records' codec's (`arte.sweep.records`: the fields in
their order, NaN -> null, ±inf -> "inf"/"-inf"), the JSON the study has always written, key for
key and in the same order; every record the study has written reads back (results/table2_v22;
and the earlier ones of results/table2, without the fields added since: `route` and
`band_costs` (issue 22), `pmi_interval`; those are `omit_none`: None, and written back absent),
and a record that is not one is refused (InputError naming the field).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from arte.experiments.data.scoring import PlaceScore
from arte.experiments.table2.spec import Table2Spec
from arte.sweep.records import JsonValue, Record, codec


@dataclass(frozen=True, slots=True)
class Route(Record):
    """Where a drive's middle stretch kept to (`routes.route_band`).

    Attributes:
        band: the `routes.ROUTE_BANDS` name ("none": it never reached the middle stretch).
        median_y_m: the median world y over the middle stretch (None with band "none").
    """

    band: str
    median_y_m: float | None


@dataclass(frozen=True, slots=True)
class ModelAccuracy(Record):
    """A model's accuracy on one sample set (`run.model_accuracy`).

    Attributes:
        accuracy: the fraction of samples whose C_r class the model's most probable class is.
        mae: mean absolute error of the expected cost (class / (K - 1)) against the class level.
        spearman: rank correlation of the expected cost with the felt cost (NaN: undefined).
        n: the samples.
    """

    accuracy: float
    mae: float
    spearman: float
    n: int


@dataclass(frozen=True, slots=True)
class CostmapScore(Record):
    """One costmap of a run against the probe's truth at the run's places.

    Attributes:
        score: Spearman and MAE with their intervals (`data.scoring.score`), over the
            measured places (its fields written first, in this object).
        pred: (N,) the costmap's cost at every place (NaN: unknown).
        pred_lethal: (N,) whether it marks the place lethal.
    """

    score: PlaceScore = field(metadata=codec(inline=True))
    pred: tuple[float, ...]
    pred_lethal: tuple[bool, ...]


@dataclass(frozen=True, slots=True)
class CostmapRecord(Record):
    """A run's costmaps against the probe (the package docstring's step 4).

    Attributes:
        truth_raw: (N,) the probe's felt cost at the places (+inf: not crossable; NaN:
            unmeasured).
        truth_level: (N,) the felt cost on the trial's class scale (NaN: unmeasured).
        strata: (N,) the route stratum each place was chosen from.
        unmeasured: places the probe did not measure (left out of the scores).
        final, planner: the final model's costmap over everything seen, and the planner's
            fused global costmap at the end.
    """

    truth_raw: tuple[float, ...]
    truth_level: tuple[float, ...]
    strata: tuple[str, ...]
    unmeasured: int
    final: CostmapScore
    planner: CostmapScore


@dataclass(frozen=True, slots=True)
class Timing(Record):
    """A stage's wall time per cycle (ms): median, 95th percentile, cycles."""

    p50: float
    p95: float
    n: int


Accuracies = dict[str, ModelAccuracy]
"""A model's accuracy on each evaluation set, by name (online_heldout, offline_heldout,
online_learned, offline_learned)."""


@dataclass(frozen=True, slots=True)
class PmiInterval(Record):
    """PMI-abs-Top5% z's block-bootstrap interval.

    Attributes:
        top5_z: (estimate, low, high) as `metrics.pmi.pmi_interval` gives it, or None (a drive
            too short to score).
    """

    top5_z: tuple[float, ...] | None


@dataclass(frozen=True, slots=True)
class Table2Run(Record):
    """What one Table II run measured (the package docstring's steps 1-6).

    Attributes:
        env, method, trial: the run's.
        holdout_seed: the held-out world's seed (None: the spec scored no held-out sets).
        success, reason, message: how the drive ended (`navigate.NavigationResult`).
        time_s, path_length_m, goal_distance_m: the drive's simulated time, driven length
            (truth) and distance left to the goal.
        route: where the drive's middle stretch kept to (None: a record from before routes).
        band_costs: by costmap ("final", "planner"), the mean cost over each band of
            `routes.BAND_RECTS` (a band's None: it knew none of the band; a band absent: a
            record from before it, the strips beside the road before issue 29; None: a record
            from before band costs).
        pmi: by PMI metric (max, top1, top5), by component (z, roll, pitch, yaw): the drive's
            PMI ({}: a drive too short to score).
        pmi_interval: the block-bootstrap interval of PMI-abs-Top5% z (None: a record from
            before it was recorded).
        learning_steps_before_drive, learning_steps: the learner's steps after the online
            replay and at the end.
        samples_learned_driving, replans, no_path_cycles: the drive's counts.
        costmap: the costmaps against the probe.
        accuracy: {"before_drive", "after_run"}: the model's accuracy on each set (empty for
            the oracle methods, `spec.ORACLES`: they have no model).
        maps: `maps/<key>.npz` relative to the study's folder, or None (not written).
        wall_s: wall seconds of each stage of the run and "total".
        timings_ms: the drive's per-cycle stage timings.
        host, torch: the machine and the torch version that ran it.
    """

    env: str
    method: str
    trial: int
    holdout_seed: int | None
    success: bool
    reason: str
    message: str
    time_s: float
    path_length_m: float
    goal_distance_m: float
    route: Route | None = field(metadata=codec(omit_none=True))
    band_costs: dict[str, dict[str, float | None]] | None = field(metadata=codec(omit_none=True))
    pmi: dict[str, dict[str, float]]
    pmi_interval: PmiInterval | None = field(metadata=codec(omit_none=True))
    learning_steps_before_drive: int
    learning_steps: int
    samples_learned_driving: int
    replans: int
    no_path_cycles: int
    costmap: CostmapRecord
    accuracy: dict[str, Accuracies]
    maps: str | None
    wall_s: dict[str, float]
    timings_ms: dict[str, Timing]
    host: str
    torch: str


@dataclass(frozen=True, slots=True)
class StoredRun(Record):
    """A run record as the study's store holds it: the engine's envelope and the run.

    Attributes:
        version: the record format's (`spec.RESULT_VERSION`).
        key: the spec's key (the file's name).
        spec: the run's spec (written as its identity: no cache or output folder).
        run: what it measured (its fields written after the envelope, in this object).
    """

    version: int
    key: str
    spec: Table2Spec
    run: Table2Run = field(metadata=codec(inline=True))


def stored_runs(results: Mapping[str, Mapping[str, JsonValue]]) -> dict[str, StoredRun]:
    """The engine's results (key -> stored record) as typed records, by key."""
    return {k: StoredRun.from_json(r, k) for k, r in results.items()}


__all__ = [
    "Accuracies",
    "CostmapRecord",
    "CostmapScore",
    "ModelAccuracy",
    "PmiInterval",
    "Route",
    "StoredRun",
    "Table2Run",
    "Timing",
    "stored_runs",
]
