"""Configuration of the ARTE loop."""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any, ClassVar

from arte.core.errors import ConfigError
from arte.core.limits import (
    MAX_DURATION_S,
    MAX_LENGTH_M,
    MAX_MEMORY_BYTES,
    MAX_SPEED_MPS,
    MAX_THREADS,
    check_int,
    check_memory,
    check_number,
    check_seed,
    check_threads,
)
from arte.core.robot import RobotGeometry
from arte.costmap.build import CostmapConfig
from arte.learning.config import ERU_LAMBDA, LOOP_ERU_TAU, ONLINE_LR, OCLConfig, OfflineConfig
from arte.learning.memory import memory_bytes
from arte.learning.wheelnet import WHEEL_EMBEDDINGS
from arte.mapping.config import GridMapConfig
from arte.pipeline.methods import LEARNING_METHODS, METHODS, method
from arte.supervision.generator import SupervisionConfig


@dataclass(frozen=True, slots=True)
class ArteConfig:
    """Everything the ARTE loop needs.

    Attributes:
        method: one of METHODS.
        num_classes: K, classes of C_r.
        model_width: channels of Π_θ (WheelPatchNet's `width` and, pooled, `cell_width`).
        model_wheel: how Π_θ embeds a wheel patch: "pooled" (per-cell features, their max and
            mean over the patch; the default, chosen held out by seed: docs/arte.md, "A model
            that learns what the reference learns") or "conv" (the first design: one
            convolution over the patch).
        max_online_batch: most new samples in one learning step (Mai et al.'s batch 10).
        min_online_batch: new samples that must be waiting before a learning step runs; 10
            (one step per 2.5 m of travel at the default spacing) gives steps of Mai et al.'s
            size; 1 steps on every sample, noisier under C_r's label noise.
        replay_steps: optimiser steps on the replay memory after each learned batch, one a
            cycle in the cycles in which no new batch is waiting: each on `replay_batch`
            examples drawn from the memory at random as the step's incoming batch, with a
            random memory batch (for MIR and ERU too: MIR's criterion needs a new batch) and
            the ERU loss (`OnlineLearner.rehearse`). The loop
            collects a batch every few seconds and is idle most of each cycle, so the model
            keeps learning what it has stored without a longer cycle (experience replay
            between arrivals). 0: one step a batch, as the paper. Default 20: driving, a
            batch of 10 samples arrives every 60 or so cycles (20 Hz, 0.8 m/s, a sample every
            0.25 m); held out by seed (seeds 0-4) 20 steps of 10 took the online Spearman
            from 0.59 (one step a batch, Adam) to 0.61-0.63 in env1, the ceiling of 30 epochs
            over the whole set (0.63; docs/arte.md, "Adaptation").
        replay_batch: examples of each of those steps (10: a step costs what a new batch's
            does; 40 adapted no better).
        self_filter_margin_m: LiDAR returns within the robot's box grown by this are dropped.
        max_scan_pose_gap_s: a scan is placed with the odometry interpolated at its stamp; with
            no odometry pose within this of the stamp it is dropped (counted).
        max_clock_jump_s: a pose stamped more than this before or after the latest one is a
            clock step (a restarted clock, a bad stamp, a bag looped); IMU samples that far from
            the latest pose are dropped (counted in `dropped`).
        max_pose_jump_m, max_speed_mps: a pose further from the latest one than
            `max_pose_jump_m + max_speed_mps * dt` is a pose jump (an odometry reset or
            relocalisation). A clock step or a pose jump resets the pairing and the map history
            (and, after a pose jump, the map) as one event, counted in `time_resets`; see
            `Arte.process`.
        torch_threads: torch intra-op threads of the loop (1: the loop is small-batch work;
            more threads cost more in synchronisation than they win).
        map_threads: numba threads of the map kernels (1: on a LiDAR map, most cells empty,
            a second thread mostly waits for the first; a dense map gains from 2. Measured:
            docs/arte.md, "Why the loop's defaults").
        costmap_threads: torch intra-op threads of the costmap's dense pass alone (one
            convolution pass over the whole map, large enough to share between cores; the loop
            goes back to `torch_threads` after it).
        cores: the cores the loop may use; 0 (the default): its share of the machine
            (`core.threads.loop_cores()`: the CPUs this process may run on, divided by the
            loops a study runs at once, `sharing_cores`). With 2 or more the loop runs its
            independent work on a helper thread: the map's ray walk and the evidence's
            copies beside its layers, the plane fit beside the erosion and the copies, C_n
            beside the constraint mask, and (`parallel_learning`) the learning step beside
            the costmap. Each kernel runs as
            before on the arrays it ran on: the results are the same to the bit, only the
            timing changes (docs/arte.md, "Why the loop's defaults").
        parallel_learning: run the learning step on the helper thread while the costmap is
            refreshed (the costmap is priced by its own copy of the model); None (the
            default) when the loop has 2 cores or more (`cores`).
        seed: seed of the model initialisation and of the learner's random draws.
        robot: the robot's geometry (wheels, LiDAR mount, body box), its one setting: the
            sample generator cuts patches with it, the costmap scores it and the self-filter
            removes it.
        map, supervision, costmap: the components' configs. The map's `resolution_m` is the
            one map resolution: the patch and stride lengths are whole cells of it. The
            model's patch side is one setting, `costmap.patch_m` (N = `patch_cells`): the
            generator cuts it and the costmap scores it.
        ocl: the online learners: Adam at `learning.config.ONLINE_LR`, memory 500, memory
            batch 10, MIR subsample 50, ERU lambda 1e-4, tau 8 (the search's pick on the loop's
            learner, `arte experiment adaptation --eru-lambda ... --eru-tau ...` on seeds 0-1
            of env1-3; docs/learning.md, "Searching λ and τ"), the ordinal loss (label_sigma
            1 class). Adam and its rate, with `replay_steps` and `replay_batch`, were chosen
            held out by seed on seeds 0-4 of env1-3 (`scripts/adapt_lab.py`, `arte experiment
            adaptation`; docs/arte.md, "Adaptation"): plain SGD at 0.03 (the rate before, and
            with one step a batch) moved the Off model too little in 500 samples; Mai et al.'s
            `SURVEY_LR` flattened its predictions. Both `ocl` and `offline` train on each
            patch or its left-right mirror at random (`mirror`; docs/arte.md, "The mirror").
        offline: the Off model: Adam lr 1e-3, 30 epochs, batch 32, the ordinal loss
            (label_sigma 1 class). Adam was chosen held out by seed within the offline
            condition of env1-3, the ordinal loss with the pooled wheel embedding
            (`scripts/off_model.py`; docs/arte.md, "What can be learned" and "Why the loop's
            defaults").

    One setting per fact (`SHARED_SETTINGS`): the components' copies of the robot and of the
    patch (`supervision.robot`, `costmap.robot`, `supervision.patch_m`) and the far views'
    least known share (`supervision.view_min_known_fraction`, the costmap's
    `min_known_fraction`: a view is kept where the costmap scores the place) are set from their one
    home when the config is built; a copy set while its home is the default is ambiguous and
    refused (set the home).

    Limits (docs/settings.md): num_classes in [2, 1000]; model_width in [1, 4096]; online
    batches in [1, 10**5]; replay_steps in [0, 10**4]; replay_batch in [1, 10**5];
    self_filter_margin_m in [0, 10 m]; the time limits in (0, 1 day];
    max_pose_jump_m in (0, 10 km]; max_speed_mps in (0, 100 m/s]; each thread count in
    [1, 256]; cores in [0, 256]; seed in [0, 2**63 - 1]. The replay memory of a method that
    keeps one (er, mir, eru: `ocl.memory_capacity` >= 1 patches of 3 x N x N float32) and the costmap's dense
    pass (`costmap_bytes`) must each fit in 4 GiB, as the map does (`GridMapConfig`).
    """

    method: str = "eru"
    num_classes: int = 10
    model_width: int = 32
    model_wheel: str = "pooled"
    max_online_batch: int = 10
    min_online_batch: int = 10
    replay_steps: int = 20
    replay_batch: int = 10
    self_filter_margin_m: float = 0.1
    max_scan_pose_gap_s: float = 0.2
    max_clock_jump_s: float = 5.0
    max_pose_jump_m: float = 2.0
    max_speed_mps: float = 5.0
    torch_threads: int = 1
    map_threads: int = 1
    costmap_threads: int = 1
    cores: int = 0
    parallel_learning: bool | None = None
    seed: int = 0
    robot: RobotGeometry = field(default_factory=RobotGeometry)
    map: GridMapConfig = field(default_factory=GridMapConfig)
    supervision: SupervisionConfig = field(default_factory=SupervisionConfig)
    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    ocl: OCLConfig = field(
        default_factory=lambda: OCLConfig(
            lr=ONLINE_LR,
            memory_capacity=500,
            channels_last=False,
            label_sigma=1.0,
            optimizer="adam",
            eru_lambda=ERU_LAMBDA,
            eru_tau=LOOP_ERU_TAU,
            mirror=True,
        )
    )
    offline: OfflineConfig = field(
        default_factory=lambda: OfflineConfig(
            lr=1e-3,
            epochs=30,
            batch_size=32,
            channels_last=False,
            optimizer="adam",
            label_sigma=1.0,
            mirror=True,
        )
    )

    SHARED_SETTINGS: ClassVar[tuple[tuple[str, str], ...]] = (
        ("supervision.robot", "robot"),
        ("costmap.robot", "robot"),
        ("supervision.patch_m", "costmap.patch_m"),
        ("supervision.view_min_known_fraction", "costmap.min_known_fraction"),
    )
    """(copy, home): component fields that hold a fact set once, on its home. The components
    keep the copy because each is built from its own config (and the sample-set cache keys on
    the supervision config as it is)."""

    def __post_init__(self) -> None:
        self._share_settings()
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}; choose one of {list(METHODS)}")
        if self.num_classes < 2:
            raise ConfigError(f"num_classes must be >= 2, got {self.num_classes}")
        if not 1 <= self.min_online_batch <= self.max_online_batch:
            raise ConfigError(
                f"need 1 <= min_online_batch <= max_online_batch, got "
                f"{self.min_online_batch}, {self.max_online_batch}"
            )
        res = self.map.resolution_m  # the lengths must be whole cells of this map
        self.costmap.patch_cells(res)
        self.costmap.stride_cells(res)
        if self.map_threads < 1:
            raise ConfigError(f"map_threads must be >= 1, got {self.map_threads}")
        if self.costmap_threads < 1:
            raise ConfigError(f"costmap_threads must be >= 1, got {self.costmap_threads}")
        for name in ("max_scan_pose_gap_s", "max_clock_jump_s", "max_pose_jump_m", "max_speed_mps"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"ArteConfig.{name} must be a finite number > 0, got {v!r}")
        if self.torch_threads < 1:
            raise ConfigError(f"torch_threads must be >= 1, got {self.torch_threads}")
        if self.model_wheel not in WHEEL_EMBEDDINGS:
            raise ConfigError(
                f"model_wheel must be one of {WHEEL_EMBEDDINGS}, got {self.model_wheel!r}"
            )
        self._check_bounds()

    def _share_settings(self) -> None:
        """Set each copy of `SHARED_SETTINGS` from its home (see the class docstring)."""
        for copy, home in self.SHARED_SETTINGS:
            value = _get(self, home)
            if _get(self, copy) == value:
                continue
            if value == _field_default(home):
                raise ConfigError(
                    f"ArteConfig.{copy} is set but ArteConfig.{home} is the default: the fact "
                    f"has one setting, set ArteConfig.{home}"
                )
            part, name = copy.split(".")
            object.__setattr__(self, part, replace(getattr(self, part), **{name: value}))

    def _check_bounds(self) -> None:
        """The Limits of the class docstring; memory estimated before anything is allocated."""
        owner = "ArteConfig"
        check_int(owner, "num_classes", self.num_classes, 2, 1000)
        check_int(owner, "model_width", self.model_width, 1, 4096)
        check_int(owner, "max_online_batch", self.max_online_batch, 1, 10**5)
        check_int(owner, "min_online_batch", self.min_online_batch, 1, 10**5)
        check_int(owner, "replay_steps", self.replay_steps, 0, 10**4)
        check_int(owner, "replay_batch", self.replay_batch, 1, 10**5)
        check_number(owner, "self_filter_margin_m", self.self_filter_margin_m, lo=0, hi=10.0)
        for name in ("max_scan_pose_gap_s", "max_clock_jump_s"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=MAX_DURATION_S)
        check_number(owner, "max_pose_jump_m", self.max_pose_jump_m, lo=0, lo_open=True,
                     hi=MAX_LENGTH_M)  # fmt: skip
        check_number(owner, "max_speed_mps", self.max_speed_mps, lo=0, lo_open=True,
                     hi=MAX_SPEED_MPS)  # fmt: skip
        for name in ("torch_threads", "map_threads", "costmap_threads"):
            check_threads(owner, name, getattr(self, name))
        check_int(owner, "cores", self.cores, 0, MAX_THREADS)
        check_seed(owner, "seed", self.seed)
        if self.max_online_batch > self.ocl.max_batch:
            raise ConfigError(
                f"ArteConfig.max_online_batch={self.max_online_batch} exceeds ocl.max_batch="
                f"{self.ocl.max_batch}, the largest batch a learner accepts"
            )
        n = self.patch_cells
        if method(self.method).replays:
            if self.ocl.memory_capacity < 1:
                raise ConfigError(
                    f"ArteConfig.ocl.memory_capacity={self.ocl.memory_capacity}: method "
                    f"{self.method!r} replays a memory and needs at least 1 slot (0 makes it "
                    f"'ft')"
                )
            shape = (3, n, n)
            check_memory(
                owner,
                "ocl.memory_capacity",
                self.ocl.memory_capacity,
                memory_bytes(self.ocl.memory_capacity, shape),
                f"the replay memory of {n} x {n} patches",
                hint=f"at most {MAX_MEMORY_BYTES // memory_bytes(1, shape)} patches",
            )
        check_memory(
            owner,
            "model_width",
            self.model_width,
            self.costmap_bytes,
            f"the costmap's dense pass over {self.map.cells} x {self.map.cells} map cells "
            f"({len(self.costmap.headings_rad)} heading(s), stride "
            f"{self.costmap.stride_cells(self.map.resolution_m)} cells)",
        )

    @property
    def costmap_bytes(self) -> int:
        """About the memory of the costmap's dense pass (`costmap.build.model_costmap`'s fast
        path): a float32 wheel embedding of the padded map per wheel phase (at most 4 per
        heading, at most stride² in all; `model_width` channels, twice that pooled), plus the
        padded 3-layer input and, pooled, the `model_width` per-cell features."""
        m, n = self.map.cells, self.patch_cells
        s = self.costmap.stride_cells(self.map.resolution_m)
        phases = min(s * s, 4 * len(self.costmap.headings_rad))
        side = m + n  # the map padded by a patch
        pooled = self.model_wheel == "pooled"
        channels = 2 * self.model_width if pooled else self.model_width
        embed = phases * channels * (side // s + 1) ** 2 * 4
        cells = self.model_width * side * side * 4 if pooled else 0
        return int(embed + 3 * side * side * 4 + cells)

    @property
    def patch_cells(self) -> int:
        """N, the model's patch side in map cells (`costmap.patch_m` at `map.resolution_m`)."""
        return self.costmap.patch_cells(self.map.resolution_m)


def _get(obj: object, path: str) -> object:
    """The value at a dotted path of fields ("costmap.patch_m")."""
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _field_default(path: str) -> object:
    """The default of `ArteConfig`'s field at a dotted path (its own default, not a built
    config's: no `__post_init__` runs)."""
    head, _, rest = path.partition(".")
    f = next(f for f in fields(ArteConfig) if f.name == head)
    value: object = f.default
    if value is MISSING:
        factory: Any = f.default_factory
        value = factory()
    return _get(value, rest) if rest else value


__all__ = ["LEARNING_METHODS", "METHODS", "ArteConfig"]
