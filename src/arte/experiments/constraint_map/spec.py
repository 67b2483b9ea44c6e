"""What a constraint-map run is (`CMSpec`, every setting of its identity), what it measured
(`RunResult`) and the study's specs."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from arte.core.errors import ConfigError, InputError
from arte.core.limits import check_number, check_seed
from arte.mapping.config import GridMapConfig
from arte.pipeline.config import ArteConfig
from arte.sweep.records import JsonObject, Record

RESULT_VERSION = 1

ROCK_NODE_M = 0.03
"""A terrain node belongs to a rock where the rock stands this far above the ground."""


@dataclass(slots=True)
class RunResult(Record):
    """One drive's figures (see the module docstring). Its JSON is the records' codec's, with
    the precisions and the recall after the fields (read back from the fields, not the JSON)."""

    JSON_DERIVED: ClassVar[Mapping[str, str]] = {
        "precision": "precision",
        "precision_tall": "precision_tall",
        "recall": "recall",
    }

    env: str
    seed: int
    route: str
    constraint: str
    reason: str | None
    sim_time_s: float
    wall_s: float
    scans: int
    snapshots: int
    lethal_m2: float
    """Lethal area summed over the snapshots."""
    near_obstacle_m2: float
    near_tall_m2: float
    on_vegetation_m2: float
    obstacles_near_path: int
    obstacles_detected: int
    obstacles_detected_strict: int
    missed: list[dict[str, float]] = field(default_factory=list)
    map_insert_ms: float = math.nan
    map_layers_ms: float = math.nan

    @property
    def precision(self) -> float:
        return self.near_obstacle_m2 / self.lethal_m2 if self.lethal_m2 > 0 else math.nan

    @property
    def precision_tall(self) -> float:
        return self.near_tall_m2 / self.lethal_m2 if self.lethal_m2 > 0 else math.nan

    @property
    def recall(self) -> float:
        n = self.obstacles_near_path
        return self.obstacles_detected / n if n else math.nan


SCORING_DEFAULTS: dict[str, str | float] = {
    "condition": "online",
    "snapshot_every": 5,
    "obstacle_height_m": 0.2,
    "recall_height_m": 0.25,
    "margin_m": 0.3,
    "near_path_m": 5.0,
    "recall_window_m": 1.0,
    "max_time_s": 150.0,
}
"""`measure_run`'s settings besides the env, seed, route and map, at their defaults."""


@dataclass(frozen=True, slots=True)
class CMSpec:
    """One run of the study on the sweep engine: `route` of `env`, seed `seed`, the map
    `map_config` (None: ArteConfig's), `measure_run`'s other settings in `scoring` (those
    given: the rest at `SCORING_DEFAULTS`). Checked when made: an unknown env or route, a
    seed out of range, an unknown setting."""

    env: str
    seed: int
    route: str = "direct"
    map_config: GridMapConfig | None = None
    scoring: tuple[tuple[str, str | float], ...] = ()

    def __post_init__(self) -> None:
        from arte.sim.envs import get_env

        definition = get_env(self.env)
        check_seed("CMSpec", "seed", self.seed)
        routes = dict(definition.routes)
        if self.route not in routes:
            raise InputError(
                f"unknown route {self.route!r} of {self.env}; routes: {', '.join(routes)}"
            )
        for name, value in self.scoring:
            if name not in SCORING_DEFAULTS:
                raise ConfigError(f"CMSpec: unknown setting {name!r}")
            if name == "condition":
                if value not in ("offline", "online"):
                    raise ConfigError(f"CMSpec.condition={value!r}: offline or online")
            elif name == "snapshot_every":
                if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                    raise ConfigError(f"CMSpec.snapshot_every={value!r}: an integer >= 1")
            else:
                check_number("CMSpec", name, value, lo=0.0, lo_open=True)

    @property
    def settings(self) -> dict[str, Any]:
        """`measure_run`'s keyword settings besides env, seed, route and the map."""
        return {**SCORING_DEFAULTS, **dict(self.scoring)}

    @property
    def map(self) -> GridMapConfig:
        return self.map_config or ArteConfig().map

    def identity(self) -> JsonObject:
        """Everything that decides the result: the run, every setting, the whole map config,
        and the environment's parameters (a changed world is another run)."""
        from arte.sim.envs import get_env

        definition = get_env(self.env)
        params = repr(definition.terrain_params(self.settings["condition"]))
        return {
            "env": self.env,
            "seed": self.seed,
            "route": self.route,
            "map": dataclasses.asdict(self.map),
            **self.settings,
            "path": [list(p) for p in dict(definition.routes)[self.route]],
            "world": hashlib.sha256(params.encode()).hexdigest()[:16],
        }

    def key(self) -> str:
        """`cm-<env>-s<seed>-<route>-<rule>`, with a digest of the other settings when any is
        not its default (so two settings never share a file)."""
        base = f"cm-{self.env}-s{self.seed}-{self.route}-{self.map.constraint}"
        rest = {"map": dataclasses.asdict(self.map), **self.settings}
        default = {"map": dataclasses.asdict(replace(ArteConfig().map,
                                                      constraint=self.map.constraint)),
                   **SCORING_DEFAULTS}  # fmt: skip
        if rest == default:
            return base
        digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=repr).encode())
        return f"{base}-{digest.hexdigest()[:10]}"


def check_record(spec: CMSpec, record: JsonObject) -> None:
    """ValueError (InputError: not a run at all) when a stored record is not a run of `spec`
    (the engine recomputes it)."""
    r = RunResult.from_json(record)
    if (r.env, r.seed, r.route) != (spec.env, spec.seed, spec.route):
        raise ValueError(f"a run of {r.env} seed {r.seed} {r.route}")


def study_specs(
    envs: Sequence[str],
    seeds: Sequence[int],
    routes: Sequence[str] = ("direct",),
    map_config: GridMapConfig | None = None,
    **kw: Any,
) -> list[CMSpec]:
    """Every env x seed x route, each checked (ConfigError, InputError) before any runs."""
    scoring = tuple(sorted(kw.items()))
    return [
        CMSpec(env, int(seed), route, map_config, scoring)
        for env in envs
        for seed in seeds
        for route in routes
    ]


def stored_runs(done: Mapping[str, JsonObject], specs: Sequence[CMSpec]) -> list[RunResult]:
    """The runs of `specs` that `done` (what `arte.sweep.run_study` returned) holds, in the
    specs' order."""
    return [RunResult.from_json(done[s.key()]) for s in specs if s.key() in done]
