"""The terrain study's runs: its tasks, methods and starting models, and `TerrainSpec`, the
sweep engine's spec of one run (what decides its result, and its file name)."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from arte.core.errors import ConfigError
from arte.core.limits import check_number, check_seed
from arte.learning.config import ERU_LAMBDA, ERU_TAU, SURVEY_LR
from arte.learning.learners import ONLINE_LEARNERS
from arte.runners.samples import cache_path
from arte.sweep.records import JsonObject

RESULT_VERSION = 1
TASKS: tuple[tuple[str, str], ...] = tuple(
    (env, cond) for env in ("env1", "env2", "env3") for cond in ("offline", "online")
)
"""The six tasks in stream order: (environment, condition)."""
METHODS = tuple(ONLINE_LEARNERS)  # ft, er, mir, eru
REFERENCES = ("joint", "gbdt")
INITS = ("off", "random")
INIT_LABELS = {"off": "from Off", "random": "random init"}
NUM_CLASSES = 10
GBDT_MAX_ITER = 200
"""Boosting rounds of the gbdt reference at most; it stops early on the last 20 % of the
task's training block (contiguous, in stream order), 10 rounds without gain."""


def task_name(env: str, condition: str) -> str:
    """'env1-offline' etc."""
    return f"{env}-{condition}"


@dataclass(frozen=True, slots=True)
class TerrainSpec:
    """One run of the terrain study.

    Attributes:
        method: 'ft', 'er', 'mir', 'eru', or a reference: 'joint', 'gbdt'.
        seed: learner, model-init and Off seed; also picks the data (module docstring).
        init: 'off' or 'random' for the online learners; 'random' for joint; 'none' for gbdt.
        lr, memory, eru_lambda, eru_tau: the online learners' SGD lr, reservoir size, ERU λ, τ.
        batch_size: samples per online step (the loop's 10).
        test_fraction: size of the held-out block (0.2: 5 blocks).
        guard_m: training samples this close to a test sample are dropped.
        samples: samples per cached set (names the cache files).
        data_seeds: the cache's sample-set seeds 0..data_seeds-1.
        cache: folder of the cached sample sets (not part of the identity: the files' names,
            which carry the simulator's parameters, are).
        threads: torch / sklearn threads of the run.
    """

    method: str
    seed: int
    init: str = "off"
    lr: float = SURVEY_LR
    memory: int = 500
    eru_lambda: float = ERU_LAMBDA
    eru_tau: float = ERU_TAU
    batch_size: int = 10
    test_fraction: float = 0.2
    guard_m: float = 1.0
    samples: int = 500
    data_seeds: int = 3
    cache: str = "runs/cache"
    threads: int = 1

    def __post_init__(self) -> None:
        allowed = {"joint": ("random",), "gbdt": ("none",)}.get(self.method, INITS)
        if self.method not in (*METHODS, *REFERENCES):
            raise ConfigError(f"unknown method {self.method!r}; choose from {METHODS + REFERENCES}")
        if self.init not in allowed:
            raise ConfigError(f"method {self.method} takes init {allowed}, got {self.init!r}")
        if self.seed < 0 or self.data_seeds < 1 or self.batch_size < 1 or self.memory < 0:
            raise ConfigError(
                f"need seed >= 0, data_seeds >= 1, batch_size >= 1, memory >= 0; got "
                f"{self.seed}, {self.data_seeds}, {self.batch_size}, {self.memory}"
            )
        check_seed("TerrainSpec", "seed", self.seed)
        check_number("TerrainSpec", "lr", self.lr, lo=0.0, lo_open=True)
        check_number("TerrainSpec", "eru_lambda", self.eru_lambda, lo=0.0)
        check_number("TerrainSpec", "eru_tau", self.eru_tau, lo=0.0, lo_open=True)
        if not 0.0 < self.test_fraction < 1.0 or self.guard_m < 0:
            raise ConfigError(
                f"need 0 < test_fraction < 1 and guard_m >= 0, got {self.test_fraction}, "
                f"{self.guard_m}"
            )

    @property
    def online(self) -> bool:
        """An online learner (not a reference)."""
        return self.method in METHODS

    @property
    def n_blocks(self) -> int:
        return max(2, round(1.0 / self.test_fraction))

    @property
    def data_seed(self) -> int:
        """The cache seed of the sample sets this run reads."""
        return self.seed % self.data_seeds

    @property
    def test_block(self) -> int:
        """The held-out block of every set (0-based from the start of the route)."""
        return self.n_blocks - 1 - (self.seed // self.data_seeds) % self.n_blocks

    def data_files(self) -> list[str]:
        """Names of the six cache files this run reads (they carry the environments'
        parameter hash: a changed simulator names other files and makes a stored run stale)."""
        return [_file_name(e, c, self.data_seed, self.samples) for e, c in TASKS]

    def identity(self) -> JsonObject:
        """The fields that decide the result (cache folder and threads do not)."""
        d = dataclasses.asdict(self)
        for k in ("cache", "threads"):
            d.pop(k)
        if not self.online:
            for k in ("lr", "memory", "eru_lambda", "eru_tau", "batch_size"):
                d.pop(k)
        elif self.method != "eru":
            d.pop("eru_lambda")
            d.pop("eru_tau")
        d["data"] = self.data_files()
        d["num_classes"] = NUM_CLASSES
        if self.init == "off" or self.method == "joint":
            from arte.pipeline.config import ArteConfig

            d["offline"] = dataclasses.asdict(ArteConfig().offline)
        return d

    def key(self) -> str:
        """File name stem of this run's result."""
        if not self.online:
            parts = ["terrain", self.method, f"s{self.seed}"]
        else:
            parts = ["terrain", self.method, self.init, f"s{self.seed}", f"lr{self.lr:g}"]
            parts.append(f"m{self.memory}")
            if self.method == "eru":
                parts += [f"lam{self.eru_lambda:g}", f"tau{self.eru_tau:g}"]
        if self.test_fraction != 0.2 or self.guard_m != 1.0:
            parts.append(f"tf{self.test_fraction:g}g{self.guard_m:g}")
        if self.batch_size != 10 and self.online:
            parts.append(f"b{self.batch_size}")
        return "-".join(parts)


@functools.lru_cache(maxsize=64)
def _file_name(env: str, condition: str, seed: int, samples: int) -> str:
    return cache_path("", env, condition, seed, samples).name


def terrain_specs(
    methods: Sequence[str],
    seeds: int | Sequence[int],
    inits: Sequence[str] = INITS,
    references: bool = True,
    **fields: Any,
) -> list[TerrainSpec]:
    """All runs of the study, seed-major (then init, method; the references after each seed's
    online runs). `fields` go to every spec (the online-only ones are ignored by references)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    for m in methods:
        if m not in METHODS:
            raise ConfigError(f"unknown method {m!r}; choose from {METHODS}")
    for i in inits:
        if i not in INITS:
            raise ConfigError(f"unknown init {i!r}; choose from {INITS}")
    out = []
    for s in seed_list:
        out += [TerrainSpec(m, s, i, **fields) for i in inits for m in methods]
        if references:
            out.append(TerrainSpec("joint", s, "random", **fields))
            out.append(TerrainSpec("gbdt", s, "none", **fields))
    return out


__all__ = [
    "GBDT_MAX_ITER",
    "INITS",
    "INIT_LABELS",
    "METHODS",
    "NUM_CLASSES",
    "REFERENCES",
    "RESULT_VERSION",
    "TASKS",
    "TerrainSpec",
    "task_name",
    "terrain_specs",
]
