"""What an adaptation run is: `AdaptSpec` (its key names every setting of its identity),
the study's specs, what a run measured (`AdaptRun`, its rows `AdaptRow`: typed records, whose
JSON is the records' codec's) and the check of a stored record's body."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from arte.core.errors import ConfigError
from arte.core.limits import MAX_SEED, check_int
from arte.sweep import check_key
from arte.sweep.records import JsonObject, Record, codec

if TYPE_CHECKING:
    from arte.pipeline.config import ArteConfig

RESULT_VERSION = 2
"""2: the loop's own learner (`Arte`, its replay between arrivals and the far views), the
band costs; 1: a bare learner, one step a batch."""
METHODS = ("ft", "er", "mir", "eru", "reference")
LABELS = {"ft": "FT", "er": "ER", "mir": "MIR", "eru": "ARTE (ERU)", "reference": "reference"}
DEFAULT_COUNTS = (0, 50, 100, 200, 500)
BANDS = (
    ("south", -math.inf, -7.0),
    ("beside_south", -7.0, -3.0),
    ("road", -3.0, 3.0),
    ("beside_north", 3.0, 7.0),
    ("north", 7.0, math.inf),
)
"""Route bands by world y (envs.py: the road |y| <= 3 m, the detour bands |y| >= 7 m around
y = +-10 m, and the ground beside the road between them)."""


@dataclass(frozen=True, slots=True)
class AdaptSpec:
    """One run: `method` adapting from seed `seed`'s Off model, scored on seed `seed + 1`.

    Attributes:
        env: environment.
        seed: data seed (Off on its offline tour, online samples from its online tour).
        method: one of METHODS.
        counts: online samples after which the learner is scored (ascending; 0 = Off).
        iterations: optimiser steps per incoming batch.
        lr: the online learner's rate (None: `ArteConfig().ocl.lr`).
        memory_batch: examples replayed per step (None: `ArteConfig().ocl.memory_batch`).
        label_sigma: the online loss's ordinal spread in classes (None: the loop's
            `ArteConfig().ocl.label_sigma`; 0: cross-entropy).
        optimizer: "sgd" or "adam" (None: the loop's).
        replay_steps, replay_batch: the loop's replay between arrivals (None: the loop's).
        eru_lambda, eru_tau: ERU's λ and τ (None: the loop's; the other methods ignore them).
        views: learn from the samples' far views too (the loop's default).
        samples: samples of each cached tour.
        cache: folder of the cached sample sets (not part of the identity).
        threads: torch threads (not part of the identity).
    """

    env: str
    seed: int
    method: str
    counts: tuple[int, ...] = DEFAULT_COUNTS
    iterations: int = 1
    lr: float | None = None
    memory_batch: int | None = None
    label_sigma: float | None = None
    optimizer: str | None = None
    replay_steps: int | None = None
    replay_batch: int | None = None
    eru_lambda: float | None = None
    eru_tau: float | None = None
    views: bool = True
    samples: int = 500
    cache: str = "runs/cache"
    threads: int = 1

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        c = tuple(int(n) for n in self.counts)
        if not c or list(c) != sorted(set(c)) or c[0] < 0 or c[-1] > self.samples:
            raise ConfigError(
                f"counts must be ascending, distinct, in [0, samples={self.samples}], got {c}"
            )
        if self.iterations < 1 or self.seed < 0:
            raise ConfigError(
                f"need iterations >= 1 and seed >= 0, got {self.iterations}, {self.seed}"
            )
        check_int("AdaptSpec", "seed", self.seed, 0, MAX_SEED - 1)  # seed + 1 is scored on
        from arte.sim.envs import get_env

        get_env(self.env)  # an unknown env: refused now, not after minutes of collecting
        if self.method != "reference":
            spec_config(self)  # every setting checked now, not after minutes of collecting

    def key(self) -> str:
        """Every identity field named: the defaults as before issue 31 (older stores keep
        their keys), `counts` when not `DEFAULT_COUNTS`, numbers exactly (`key_number`)."""
        lr = "d" if self.lr is None else key_number(self.lr)
        mb = "d" if self.memory_batch is None else str(self.memory_batch)
        sg = "" if self.label_sigma is None else f"-ls{key_number(self.label_sigma)}"
        counts = tuple(self.counts)
        extra = "".join(
            (
                "" if self.optimizer is None else f"-{self.optimizer}",
                "" if self.replay_steps is None else f"-rs{self.replay_steps}",
                "" if self.replay_batch is None else f"-rb{self.replay_batch}",
                "" if self.eru_lambda is None else f"-lam{key_number(self.eru_lambda)}",
                "" if self.eru_tau is None else f"-tau{key_number(self.eru_tau)}",
                "" if self.views else "-noviews",
                "" if counts == DEFAULT_COUNTS else "-c" + ".".join(map(str, counts)),
            )
        )
        return check_key(
            f"{self.env}-{self.method}-s{self.seed}-it{self.iterations}-lr{lr}-mb{mb}{sg}"
            f"{extra}-n{self.samples}"
        )

    def identity(self) -> JsonObject:
        d = dataclasses.asdict(self)
        d.pop("cache")
        d.pop("threads")
        d["counts"] = list(self.counts)
        return d


def key_number(value: float) -> str:
    """`value` in a run key: `:g` (what keys always used) where it names the number exactly,
    else its repr, so that two settings never share a key."""
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


@dataclass(frozen=True, slots=True)
class AdaptRow(Record):
    """A learner's scores after `n` online samples (`fed` of them: a tour that got stuck holds
    fewer): the held-out Spearmans on the online and offline tours, and, for an online learner,
    the median expected cost per route band of the online tour's samples (`bands`) and, where
    the tour has far views, their Spearman and band medians (`views`, `view_bands`); the
    reference's rows have none of those."""

    n: int
    fed: int
    online: float
    offline: float
    bands: dict[str, float] | None = field(default=None, metadata=codec(omit_none=True))
    views: float | None = field(default=None, metadata=codec(omit_none=True))
    view_bands: dict[str, float] | None = field(default=None, metadata=codec(omit_none=True))


@dataclass(frozen=True, slots=True)
class EruSetting(Record):
    """The λ and τ an ERU run learned with."""

    lam: float = field(metadata=codec(key="lambda"))
    tau: float


@dataclass(frozen=True, slots=True)
class AdaptRun(Record):
    """What one run measured (`run.run_one`): its env, data seed, the held-out seed it is
    scored on, its method (and ERU's setting, only on ERU's runs), a row per count, its wall
    time."""

    env: str
    seed: int
    test_seed: int
    method: str
    eru: EruSetting | None = field(metadata=codec(omit_none=True))
    rows: tuple[AdaptRow, ...]
    wall_s: float


def check_record(spec: AdaptSpec, record: JsonObject) -> None:
    """ValueError naming what is wrong when a stored record (right version, key and identity)
    is not a run of `spec`: not an `AdaptRun` (InputError naming the field), another env,
    seed or method, not one row per count, an ERU run without its setting."""
    run = AdaptRun.from_json(record)
    for name in ("env", "seed", "method"):
        if getattr(run, name) != getattr(spec, name):
            raise ValueError(f"{name} {getattr(run, name)!r}, the run's is {getattr(spec, name)!r}")
    if tuple(r.n for r in run.rows) != tuple(spec.counts):
        raise ValueError(f"rows: not a list of {len(spec.counts)} rows, one per count")
    if spec.method == "eru" and run.eru is None:
        raise ValueError("eru: no lambda and tau")


def spec_config(spec: AdaptSpec) -> ArteConfig:
    """The loop's `ArteConfig` for a learner run, with the spec's settings."""
    from arte.pipeline.config import ArteConfig

    base = ArteConfig(method=spec.method, seed=spec.seed)
    ocl = base.ocl
    mb = ocl.memory_batch if spec.memory_batch is None else spec.memory_batch
    ocl = dataclasses.replace(
        ocl,
        lr=ocl.lr if spec.lr is None else spec.lr,
        memory_batch=mb,
        mir_subsample=max(ocl.mir_subsample, mb),
        iterations=spec.iterations,
        label_sigma=ocl.label_sigma if spec.label_sigma is None else spec.label_sigma,
        optimizer=ocl.optimizer if spec.optimizer is None else spec.optimizer,
        eru_lambda=ocl.eru_lambda if spec.eru_lambda is None else spec.eru_lambda,
        eru_tau=ocl.eru_tau if spec.eru_tau is None else spec.eru_tau,
    )
    return dataclasses.replace(
        base,
        ocl=ocl,
        replay_steps=base.replay_steps if spec.replay_steps is None else spec.replay_steps,
        replay_batch=base.replay_batch if spec.replay_batch is None else spec.replay_batch,
    )


def adaptation_specs(
    envs: Sequence[str],
    seeds: Sequence[int],
    methods: Sequence[str] = METHODS,
    **kw: Any,
) -> list[AdaptSpec]:
    """Every env x seed x method (the reference once per env and seed: it has no settings;
    ERU's λ and τ only on ERU's runs)."""
    out = []
    for env in envs:
        for seed in seeds:
            for m in methods:
                if m == "reference":
                    ref_kw = {k: v for k, v in kw.items() if k in ("counts", "samples", "cache")}
                    out.append(AdaptSpec(env, int(seed), m, **ref_kw))
                elif m != "eru":
                    own = {k: v for k, v in kw.items() if k not in ("eru_lambda", "eru_tau")}
                    out.append(AdaptSpec(env, int(seed), m, **own))
                else:
                    out.append(AdaptSpec(env, int(seed), m, **kw))
    return out
