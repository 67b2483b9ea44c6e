"""What one Table II run is: its spec (env, method, trial and the study's sizes), the methods'
names in the report, and the runs of a study."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from arte.core.errors import ConfigError
from arte.core.limits import MAX_DURATION_S, MAX_SEED, check_int, check_number, check_study_sizes
from arte.pipeline.methods import METHODS, REGISTRY
from arte.sweep.records import JsonObject, codec, decode, encode_object

RESULT_VERSION = 3
"""The run records' format (the sweep engine's store reuses only records of this version)."""
ENVS = ("env1", "env2", "env3")
SET_SIZE = 500
"""Samples of every cached tour (offline and online) the runs read their data from."""
PMI_METRICS = ("max", "top1", "top5")
PMI_LABELS = {"max": "PMI-Max", "top1": "PMI-abs-Top1%", "top5": "PMI-abs-Top5%"}
ORACLE = "oracle"
"""The bound: the same planner and tracker on the simulator's true felt cost
(`arte.experiments.oracle`), probed in the online world it drives; not a method of `Arte`."""
OFFLINE_ORACLE = "offline-oracle"
"""The Oracle with each class's true felt cost probed in the offline condition of the same env
and seed, driving the online world: the best a model that never learns online can do (Offline
Oracle − Oracle is what adapting can win); not a method of `Arte`."""
ORACLES = {ORACLE: "online", OFFLINE_ORACLE: "offline"}
"""The oracle methods, and the condition each one's class truth is probed in."""
STUDY_METHODS = (*METHODS, *ORACLES)
RESERVED_SEEDS = range(5, 10)
"""Seeds the project keeps for an independent check: `arte experiment table2` refuses them as
trials unless told otherwise (`--allow-reserved-seeds`). A trial's held-out world is seed + 1,
so trial 4 (in `--trials 5`, as always) holds out seed 5's tours."""
PRIORS = (None, "tour")
"""What a run's drive may start with besides its own scans (`Table2Spec.prior`)."""
NEW = "eru"
"""The method the paired differences put first (ARTE = ERU)."""


_ORACLE_LABELS = {ORACLE: "Oracle", OFFLINE_ORACLE: "Offline Oracle"}


def is_oracle(method: str) -> bool:
    """Whether `method` is one of `ORACLES`: it drives the loop in Mean mode with its cost
    replaced by a class truth, learns nothing and has no model to score."""
    return method in ORACLES


def label(method: str) -> str:
    """The method's name in the report (the registry's label; ERU is the paper's ARTE)."""
    if method in _ORACLE_LABELS:
        return _ORACLE_LABELS[method]
    found = REGISTRY.get(method)
    return found.label if found is not None else method


@dataclass(frozen=True, slots=True)
class Table2Spec:
    """One Table II run (the package docstring says what it does).

    Attributes:
        env: env1, env2 or env3.
        method: mean, off, ft, er, mir, eru, oracle (the true felt cost's costmap) or
            offline-oracle (the offline condition's true felt cost, driving the online world).
        trial: the seed of the run (worlds, sensors, models, planner, tracker).
        offline_samples: the Off model's samples (first of the cached offline tour, <= set_size).
        online_samples: samples learned before the drive (first of the cached online tour).
        set_size: samples of each cached tour (500, the paper's; a short test uses fewer, so
            that a fresh machine collects its tours in seconds).
        max_time_s: simulated seconds before the drive ends as a timeout.
        places: places scored against the probe (a multiple of 10).
        n_boot: bootstrap resamples of the intervals.
        heldout: score adaptation and forgetting on the held-out seed's tours (`holdout_seed`);
            False (the demo) skips them and their collection.
        prior: the map the drive starts with besides its own scans: None (the default), only
            what the drive sees; "tour", the map of the online tour the run learned from
            (`runners.prior_map`: every scan of the tour, from the same start, priced by the
            run's model as it learns; the Oracles price it from their truth). Absent from
            the identity when None, so the runs of before it keep theirs.
        cache_dir: the sample and truth cache (not part of the identity).
        out_dir: where `maps/<key>.npz` is written (not part of the identity; None: nowhere).
    """

    env: str
    method: str
    trial: int
    offline_samples: int = SET_SIZE
    online_samples: int = SET_SIZE
    set_size: int = SET_SIZE
    max_time_s: float = 180.0
    places: int = 60
    n_boot: int = 2000
    heldout: bool = True
    prior: str | None = field(default=None, metadata=codec(omit_none=True))
    cache_dir: str = field(default="runs/cache", metadata=codec(skip=True))
    out_dir: str | None = field(default=None, metadata=codec(skip=True))

    def __post_init__(self) -> None:
        from arte.sim.envs import get_env  # the simulator (MuJoCo) is optional for a report

        get_env(self.env)
        if self.method not in STUDY_METHODS:
            raise ConfigError(
                f"unknown method {self.method!r}; choose from {', '.join(STUDY_METHODS)}"
            )
        if self.trial < 0:
            raise ConfigError(f"trial must be >= 0, got {self.trial}")
        n = self.set_size
        if not 10 <= self.offline_samples <= n or not 10 <= self.online_samples <= n:
            raise ConfigError(
                f"offline_samples and online_samples must lie in [10, set_size {n}], got "
                f"{self.offline_samples}, {self.online_samples}"
            )
        if self.places < 10 or self.places % 10:
            raise ConfigError(f"places must be a multiple of 10, got {self.places}")
        if not (math.isfinite(self.max_time_s) and self.max_time_s > 0):
            raise ConfigError(f"max_time_s must be > 0, got {self.max_time_s}")
        if self.n_boot < 1:
            raise ConfigError(f"n_boot must be >= 1, got {self.n_boot}")
        if self.prior not in PRIORS:
            raise ConfigError(
                f"prior must be None or 'tour' (arte experiment table2 --prior none|tour), got "
                f"{self.prior!r}"
            )
        check_study_sizes("Table2Spec", self)
        check_int("Table2Spec", "trial", self.trial, 0, MAX_SEED - 1)  # the held-out seed: +1
        check_number("Table2Spec", "max_time_s", self.max_time_s, lo=0, lo_open=True,
                     hi=MAX_DURATION_S, unit="s")  # fmt: skip

    @property
    def holdout_seed(self) -> int:
        """The seed of the held-out world whose samples score adaptation and forgetting."""
        return self.trial + 1

    def identity(self) -> JsonObject:
        """The fields that decide the result (the cache and output folders do not: `skip`),
        as the records' codec writes them."""
        return encode_object(self)

    @classmethod
    def from_identity(cls, identity: JsonObject) -> Table2Spec:
        """The spec of a stored record's `spec` (its identity; fields no longer known are
        left out)."""
        return decode(cls, identity, "spec")

    def key(self) -> str:
        """`<env>-<method>-t<trial>`, and the settings that differ from the defaults."""
        parts = [self.env, self.method, f"t{self.trial}"]
        if self.offline_samples != SET_SIZE:
            parts.append(f"off{self.offline_samples}")
        if self.online_samples != SET_SIZE:
            parts.append(f"on{self.online_samples}")
        if self.set_size != SET_SIZE:
            parts.append(f"n{self.set_size}")
        if self.max_time_s != 180.0:
            parts.append(f"T{self.max_time_s:g}")
        if self.places != 60:
            parts.append(f"p{self.places}")
        if self.n_boot != 2000:
            parts.append(f"b{self.n_boot}")
        if not self.heldout:
            parts.append("noheld")
        if self.prior is not None:
            parts.append(f"prior-{self.prior}")
        return "-".join(parts)


def study_specs(
    trials: int | Sequence[int],
    envs: Sequence[str] = ENVS,
    methods: Sequence[str] = METHODS,
    **fields: Any,
) -> list[Table2Spec]:
    """Every run of a study, trial-major (every cell of the table gets trial 0 before any gets
    trial 1), then env, then method."""
    trial_list = list(range(trials)) if isinstance(trials, int) else list(trials)
    return [Table2Spec(e, m, t, **fields) for t in trial_list for e in envs for m in methods]


__all__ = [
    "ENVS",
    "NEW",
    "OFFLINE_ORACLE",
    "ORACLE",
    "ORACLES",
    "PMI_LABELS",
    "PMI_METRICS",
    "PRIORS",
    "RESERVED_SEEDS",
    "RESULT_VERSION",
    "SET_SIZE",
    "STUDY_METHODS",
    "Table2Spec",
    "is_oracle",
    "label",
    "study_specs",
]
