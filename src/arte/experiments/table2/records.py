"""Table II's run records: what one run measured, typed, and its JSON.

`Table2Run` is what `run_table2` returns (as `to_json()`, the sweep engine's result); the
engine's store writes it with its envelope (`version`, `key`, `spec`) in front, which
`StoredRun` reads back. `to_json` gives the JSON the study has always written, key for key and
in the same order, through the data layer's codec (NaN -> null, ±inf -> "inf"/"-inf"); every
`from_json` reads every record the study has written (results/table2_v22; and the earlier ones
of results/table2, without the fields added since: `route` and `band_costs` (issue 22),
`pmi_interval`; those are None and written back absent) and refuses a record that is not one
(InputError naming the field).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from arte.core.errors import InputError
from arte.experiments.data.scoring import PlaceScore
from arte.experiments.table2.spec import Table2Spec
from arte.metrics.stats import Interval
from arte.sweep.records import number, to_json

T = TypeVar("T")


def _field(d: Mapping[str, Any], name: str, where: str) -> Any:
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: not a JSON object")
    if name not in d:
        raise InputError(f"{where}: no {name!r}")
    return d[name]


def _int(d: Mapping[str, Any], name: str, where: str) -> int:
    v = _field(d, name, where)
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"{where}.{name}: {v!r} is not an integer")
    return v


def _str(d: Mapping[str, Any], name: str, where: str) -> str:
    v = _field(d, name, where)
    if not isinstance(v, str):
        raise InputError(f"{where}.{name}: {v!r} is not a string")
    return v


def _num(d: Mapping[str, Any], name: str, where: str) -> float:
    try:
        return number(_field(d, name, where))
    except InputError as exc:
        raise InputError(f"{where}.{name}: {exc}") from None


def _required_num(v: Any, where: str) -> float:
    try:
        return number(v)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _opt_num(v: Any, where: str) -> float | None:
    """A number that may be absent by design (None stays None, not NaN)."""
    try:
        return None if v is None else number(v)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _nums(v: Any, where: str) -> tuple[float, ...]:
    if not isinstance(v, list):
        raise InputError(f"{where}: {v!r} is not a list")
    try:
        return tuple(number(x) for x in v)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _each(d: Any, where: str, read: Callable[[Any, str], T]) -> dict[str, T]:
    """{key: read(value)} of a JSON object, in its order."""
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: not a JSON object")
    return {str(k): read(v, f"{where}.{k}") for k, v in d.items()}


@dataclass(frozen=True, slots=True)
class Route:
    """Where a drive's middle stretch kept to (`routes.route_band`).

    Attributes:
        band: the `routes.ROUTE_BANDS` name ("none": it never reached the middle stretch).
        median_y_m: the median world y over the middle stretch (None with band "none").
    """

    band: str
    median_y_m: float | None

    def to_json(self) -> dict[str, Any]:
        """{"band", "median_y_m"}."""
        return {"band": self.band, "median_y_m": self.median_y_m}

    @classmethod
    def from_json(cls, d: Any, where: str = "route") -> Route:
        """The route `to_json` wrote."""
        return cls(_str(d, "band", where), _opt_num(_field(d, "median_y_m", where), where))


@dataclass(frozen=True, slots=True)
class ModelAccuracy:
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

    def to_json(self) -> dict[str, Any]:
        """{"accuracy", "mae", "spearman", "n"}."""
        return to_json(
            {"accuracy": self.accuracy, "mae": self.mae, "spearman": self.spearman, "n": self.n}
        )

    @classmethod
    def from_json(cls, d: Any, where: str = "accuracy") -> ModelAccuracy:
        """The accuracy `to_json` wrote."""
        return cls(
            _num(d, "accuracy", where), _num(d, "mae", where), _num(d, "spearman", where),
            _int(d, "n", where),
        )  # fmt: skip


@dataclass(frozen=True, slots=True)
class CostmapScore:
    """One costmap of a run against the probe's truth at the run's places.

    Attributes:
        score: Spearman and MAE with their intervals (`data.scoring.score`), over the
            measured places.
        pred: (N,) the costmap's cost at every place (NaN: unknown).
        pred_lethal: (N,) whether it marks the place lethal.
    """

    score: PlaceScore
    pred: tuple[float, ...]
    pred_lethal: tuple[bool, ...]

    def to_json(self) -> dict[str, Any]:
        """The score's fields, then "pred" and "pred_lethal"."""
        return to_json({**self.score.to_json(), "pred": self.pred, "pred_lethal": self.pred_lethal})

    @classmethod
    def from_json(cls, d: Any, where: str = "costmap score") -> CostmapScore:
        """The score `to_json` wrote."""

        def interval(name: str) -> Interval:
            iv = _field(d, name, where)
            w = f"{where}.{name}"
            return Interval(_num(iv, "estimate", w), _num(iv, "low", w), _num(iv, "high", w))

        score = PlaceScore(
            _str(d, "method", where), _str(d, "group", where), _int(d, "n", where),
            _int(d, "n_unknown", where), _int(d, "n_lethal_truth", where),
            _int(d, "n_lethal_pred", where), interval("spearman"), interval("mae"),
        )  # fmt: skip
        lethal = _field(d, "pred_lethal", where)
        if not isinstance(lethal, list) or not all(isinstance(v, bool) for v in lethal):
            raise InputError(f"{where}.pred_lethal: not a list of booleans")
        return cls(score, _nums(_field(d, "pred", where), f"{where}.pred"), tuple(lethal))


@dataclass(frozen=True, slots=True)
class CostmapRecord:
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

    def to_json(self) -> dict[str, Any]:
        """{"truth_raw", "truth_level", "strata", "unmeasured", "final", "planner"}."""
        return to_json({
            "truth_raw": self.truth_raw,
            "truth_level": self.truth_level,
            "strata": self.strata,
            "unmeasured": self.unmeasured,
            "final": self.final.to_json(),
            "planner": self.planner.to_json(),
        })  # fmt: skip

    @classmethod
    def from_json(cls, d: Any, where: str = "costmap") -> CostmapRecord:
        """The record `to_json` wrote."""
        strata = _field(d, "strata", where)
        if not isinstance(strata, list) or not all(isinstance(s, str) for s in strata):
            raise InputError(f"{where}.strata: not a list of strings")
        return cls(
            _nums(_field(d, "truth_raw", where), f"{where}.truth_raw"),
            _nums(_field(d, "truth_level", where), f"{where}.truth_level"),
            tuple(strata),
            _int(d, "unmeasured", where),
            CostmapScore.from_json(_field(d, "final", where), f"{where}.final"),
            CostmapScore.from_json(_field(d, "planner", where), f"{where}.planner"),
        )


@dataclass(frozen=True, slots=True)
class Timing:
    """A stage's wall time per cycle (ms): median, 95th percentile, cycles."""

    p50: float
    p95: float
    n: int

    def to_json(self) -> dict[str, Any]:
        """{"p50", "p95", "n"}."""
        return to_json({"p50": self.p50, "p95": self.p95, "n": self.n})

    @classmethod
    def from_json(cls, d: Any, where: str = "timing") -> Timing:
        """The timing `to_json` wrote."""
        return cls(_num(d, "p50", where), _num(d, "p95", where), _int(d, "n", where))


Accuracies = dict[str, ModelAccuracy]
"""A model's accuracy on each evaluation set, by name (online_heldout, offline_heldout,
online_learned, offline_learned)."""


def _accuracies(d: Any, where: str) -> Accuracies:
    return _each(d, where, ModelAccuracy.from_json)


def _band_costs(d: Any, where: str) -> dict[str, float | None]:
    return _each(d, where, _opt_num)


def _pmi(d: Any, where: str) -> dict[str, float]:
    return _each(d, where, _required_num)


@dataclass(frozen=True, slots=True)
class PmiInterval:
    """PMI-abs-Top5% z's block-bootstrap interval.

    Attributes:
        top5_z: (estimate, low, high) as `metrics.pmi.pmi_interval` gives it, or None (a drive
            too short to score).
    """

    top5_z: tuple[float, ...] | None


@dataclass(frozen=True, slots=True)
class Table2Run:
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
    route: Route | None
    band_costs: dict[str, dict[str, float | None]] | None
    pmi: dict[str, dict[str, float]]
    pmi_interval: PmiInterval | None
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

    def to_json(self) -> dict[str, Any]:
        """The record as the study writes it (the module docstring)."""
        d: dict[str, Any] = {
            "env": self.env,
            "method": self.method,
            "trial": self.trial,
            "holdout_seed": self.holdout_seed,
            "success": self.success,
            "reason": self.reason,
            "message": self.message,
            "time_s": self.time_s,
            "path_length_m": self.path_length_m,
            "goal_distance_m": self.goal_distance_m,
        }
        if self.route is not None:
            d["route"] = self.route.to_json()
        if self.band_costs is not None:
            d["band_costs"] = self.band_costs
        d["pmi"] = self.pmi
        if self.pmi_interval is not None:
            d["pmi_interval"] = {"top5_z": self.pmi_interval.top5_z}
        d.update({
            "learning_steps_before_drive": self.learning_steps_before_drive,
            "learning_steps": self.learning_steps,
            "samples_learned_driving": self.samples_learned_driving,
            "replans": self.replans,
            "no_path_cycles": self.no_path_cycles,
            "costmap": self.costmap.to_json(),
            "accuracy": {
                k: {s: a.to_json() for s, a in sets.items()} for k, sets in self.accuracy.items()
            },
            "maps": self.maps,
            "wall_s": self.wall_s,
            "timings_ms": {k: t.to_json() for k, t in self.timings_ms.items()},
            "host": self.host,
            "torch": self.torch,
        })  # fmt: skip
        return to_json(d)

    @classmethod
    def from_json(cls, d: Any, where: str = "run") -> Table2Run:
        """The record `to_json` wrote (or an earlier one: the module docstring)."""
        hold = _field(d, "holdout_seed", where)
        if hold is not None and (isinstance(hold, bool) or not isinstance(hold, int)):
            raise InputError(f"{where}.holdout_seed: {hold!r} is not an integer")
        success = _field(d, "success", where)
        if not isinstance(success, bool):
            raise InputError(f"{where}.success: {success!r} is not a boolean")
        maps = _field(d, "maps", where)
        if maps is not None and not isinstance(maps, str):
            raise InputError(f"{where}.maps: {maps!r} is not a path")
        interval = None
        if "pmi_interval" in d:
            top5 = _field(_field(d, "pmi_interval", where), "top5_z", f"{where}.pmi_interval")
            interval = PmiInterval(
                None if top5 is None else _nums(top5, f"{where}.pmi_interval.top5_z")
            )
        return cls(
            env=_str(d, "env", where),
            method=_str(d, "method", where),
            trial=_int(d, "trial", where),
            holdout_seed=hold,
            success=success,
            reason=_str(d, "reason", where),
            message=_str(d, "message", where),
            time_s=_num(d, "time_s", where),
            path_length_m=_num(d, "path_length_m", where),
            goal_distance_m=_num(d, "goal_distance_m", where),
            route=Route.from_json(d["route"], f"{where}.route") if "route" in d else None,
            band_costs=(
                _each(d["band_costs"], f"{where}.band_costs", _band_costs)
                if "band_costs" in d
                else None
            ),
            pmi=_each(_field(d, "pmi", where), f"{where}.pmi", _pmi),
            pmi_interval=interval,
            learning_steps_before_drive=_int(d, "learning_steps_before_drive", where),
            learning_steps=_int(d, "learning_steps", where),
            samples_learned_driving=_int(d, "samples_learned_driving", where),
            replans=_int(d, "replans", where),
            no_path_cycles=_int(d, "no_path_cycles", where),
            costmap=CostmapRecord.from_json(_field(d, "costmap", where), f"{where}.costmap"),
            accuracy=_each(_field(d, "accuracy", where), f"{where}.accuracy", _accuracies),
            maps=maps,
            wall_s=_each(_field(d, "wall_s", where), f"{where}.wall_s", _required_num),
            timings_ms=_each(
                _field(d, "timings_ms", where), f"{where}.timings_ms", Timing.from_json
            ),
            host=_str(d, "host", where),
            torch=_str(d, "torch", where),
        )


@dataclass(frozen=True, slots=True)
class StoredRun:
    """A run record as the study's store holds it: the engine's envelope and the run.

    Attributes:
        version: the record format's (`spec.RESULT_VERSION`).
        key: the spec's key (the file's name).
        spec: the run's spec (from its stored identity; no cache or output folder).
        run: what it measured.
    """

    version: int
    key: str
    spec: Table2Spec
    run: Table2Run

    def to_json(self) -> dict[str, Any]:
        """The stored file's JSON: `version`, `key`, `spec`, then the run's fields."""
        return {
            "version": self.version,
            "key": self.key,
            "spec": to_json(self.spec.identity()),
            **self.run.to_json(),
        }

    @classmethod
    def from_json(cls, d: Any, where: str | None = None) -> StoredRun:
        """A stored record (InputError naming the record and the field that is not one)."""
        if where is None:
            where = str(d.get("key", "record")) if isinstance(d, Mapping) else "record"
        spec = _field(d, "spec", where)
        if not isinstance(spec, Mapping):
            raise InputError(f"{where}.spec: not a JSON object")
        return cls(
            _int(d, "version", where),
            _str(d, "key", where),
            Table2Spec.from_identity(dict(spec)),
            Table2Run.from_json(d, where),
        )


def stored_runs(results: Mapping[str, Mapping[str, Any]]) -> dict[str, StoredRun]:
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
