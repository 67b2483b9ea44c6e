"""The registry of environments: env1, env2, env3 (paper Fig. 1), each offline and online.

All three share one layout (50 m x 40 m; start west, goal east, 36 m apart) with three reference
routes, so that a costmap that knows the true cost can choose a better one:

- "direct": straight along y = 0 through the centre band (the paper's "road part");
- "north" and "south": detours through bands at y = +10 and y = -10.

Random rock fields keep clear of these routes (trails). Between the offline and the online
condition only physical parameters change (the geometry from the same seed is the same, apart
from trampled vegetation being lower); see docs/sim.md for the table of every parameter.

- env1: mostly ground. After rain the ground gets harsher: the gravel road's fines are washed
  out (micro-roughness below the LiDAR's resolution grows) and the mud gets slippery.
- env2: ground and vegetation. After rain it gets milder: wet fines fill the coarse gravel and
  soften it, the mud gets softer, and wet, bent bushes shake the robot less.
- env3: mostly vegetation. Trampled vegetation makes it much milder: lower, broken shrubs with
  far less drag and vibration, and their hidden stones pressed into the ground.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from arte.core.errors import ConfigError, InputError
from arte.sim.config import SimConfig
from arte.sim.tasks import Task, task_by_name
from arte.sim.terrain import (
    GroundType,
    Patch,
    RockField,
    TerrainParams,
    VegetationType,
    generate_terrain,
)
from arte.sim.world import SimWorld

XY = tuple[float, float]
CONDITIONS = ("offline", "online")

_SIZE = (50.0, 40.0)
_WORLD = (-25.0, -20.0, 25.0, 20.0)
_START = (-18.0, 0.0, 0.0)
_GOAL = (18.0, 0.0)
_ROUTES: dict[str, tuple[XY, ...]] = {
    "direct": ((-18.0, 0.0), (18.0, 0.0)),
    "north": ((-18.0, 0.0), (-13.0, 10.0), (13.0, 10.0), (18.0, 0.0)),
    "south": ((-18.0, 0.0), (-13.0, -10.0), (13.0, -10.0), (18.0, 0.0)),
}
_CENTER = (-14.0, -3.0, 14.0, 3.0)
_NORTH = (-14.0, 7.0, 14.0, 13.0)
_SOUTH = (-14.0, -13.0, 14.0, -7.0)
_START_PAD = (-20.5, -2.0, -15.5, 2.0)
_GOAL_PAD = (15.5, -2.0, 20.5, 2.0)

FIRM = GroundType(
    "firm", friction=0.9, timeconst_s=0.02, micro_roughness_m=0.004, meso_roughness_m=0.01
)
GRAVEL = GroundType(
    "gravel", friction=0.75, timeconst_s=0.02, micro_roughness_m=0.005, meso_roughness_m=0.012,
    cobbles_per_m2=5.0, cobble_height_m=0.035,
)  # fmt: skip
COARSE = GroundType(
    "coarse", friction=0.75, timeconst_s=0.02, micro_roughness_m=0.02, meso_roughness_m=0.015,
    cobbles_per_m2=6.0, cobble_height_m=0.04,
)  # fmt: skip
SOFT = GroundType(
    "soft", friction=0.6, timeconst_s=0.05, solimp_width_m=0.02, micro_roughness_m=0.012,
    meso_roughness_m=0.006,
)  # fmt: skip
LITTER = GroundType(
    "litter", friction=0.7, timeconst_s=0.04, solimp_width_m=0.01, micro_roughness_m=0.005,
    meso_roughness_m=0.01,
)  # fmt: skip
GRASS = VegetationType("grass", height_m=0.25, density=0.4, drag_nspm3=80.0, vibration_npm2=150.0)
BUSH = VegetationType(
    "bush", height_m=0.6, density=0.6, drag_nspm3=200.0, vibration_npm2=700.0,
    hidden_stones_per_m2=0.08, stone_height_m=0.05,
)  # fmt: skip
SHRUB = VegetationType(
    "shrub", height_m=0.8, density=0.85, drag_nspm3=350.0, vibration_npm2=1400.0,
    hidden_stones_per_m2=0.08, stone_height_m=0.06,
)  # fmt: skip


def _trail_stones(count: int) -> RockField:
    """Loose stones everywhere, trails included: low enough to drive over (4-10 cm, under the
    0.25 m constraint height), seen by the LiDAR and felt by the wheels."""
    return RockField(_WORLD, count, radius_m=(0.08, 0.2), height_m=(0.03, 0.07), on_trails=True)


@dataclass(frozen=True, slots=True)
class EnvDefinition:
    """One registered environment: its layout and its terrain in each condition."""

    name: str
    description: str
    offline: TerrainParams
    online: TerrainParams
    start: tuple[float, float, float] = _START
    goal: XY = _GOAL
    routes: tuple[tuple[str, tuple[XY, ...]], ...] = tuple(_ROUTES.items())

    def terrain_params(self, condition: str) -> TerrainParams:
        """The terrain parameters of `condition` ("offline" or "online")."""
        if condition not in CONDITIONS:
            raise InputError(
                f"unknown condition {condition!r}; registered: {', '.join(CONDITIONS)}"
            )
        return self.offline if condition == "offline" else self.online


def _base(**kw: object) -> TerrainParams:
    common: dict[str, object] = dict(
        size_m=_SIZE,
        resolution_m=0.1,
        ray_resolution_m=0.1,
        hill_wavelength_m=14.0,
        bump_wavelength_m=1.5,
        micro_wavelength_m=0.25,
        keep_clear=tuple(_ROUTES.values()),
        keep_clear_radius_m=1.2,
        roughness_field_sigma=0.4,
    )
    common.update(kw)
    return TerrainParams(**common)  # type: ignore[arg-type]


def _clear_pads() -> tuple[Patch, ...]:
    return (Patch(_START_PAD, vegetation=""), Patch(_GOAL_PAD, vegetation=""))


def _env1(rain: bool) -> TerrainParams:
    # rain washes the fines out of the road: the stones are bare, the gravel rough
    gravel = dataclasses.replace(
        GRAVEL, micro_roughness_m=0.03 if rain else 0.003, cobble_fill=0.1 if rain else 0.8
    )
    firm = dataclasses.replace(FIRM, micro_roughness_m=0.008) if rain else FIRM
    soft = dataclasses.replace(SOFT, friction=0.45) if rain else SOFT
    return _base(
        hill_amplitude_m=0.5,
        bump_amplitude_m=0.04,
        base_ground="firm",
        grounds=(firm, gravel, soft),
        vegetations=(GRASS, BUSH),
        patches=(
            Patch(_WORLD, vegetation="grass", coverage=0.15, blob_radius_m=1.5),
            Patch(_WORLD, vegetation="bush", coverage=0.08, blob_radius_m=1.2),
            Patch(_CENTER, ground="gravel", vegetation=""),
            Patch(_SOUTH, ground="soft"),
            Patch(_NORTH, vegetation="grass", coverage=0.3, blob_radius_m=1.0),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 70), _trail_stones(120)),
    )


def _env2(rain: bool) -> TerrainParams:
    if rain:
        # wet fines fill the coarse gravel between its stones and soften it
        coarse = dataclasses.replace(
            COARSE, timeconst_s=0.05, solimp_width_m=0.02, micro_roughness_m=0.004,
            cobble_fill=0.75,
        )  # fmt: skip
        # the mud softens and the wheels dig ruts that the puddles hide (flat water to a LiDAR)
        soft = dataclasses.replace(SOFT, timeconst_s=0.07, micro_roughness_m=0.025)
        bush = dataclasses.replace(BUSH, vibration_npm2=300.0, drag_nspm3=140.0)
    else:
        coarse, soft = COARSE, SOFT
        bush = dataclasses.replace(BUSH, vibration_npm2=900.0)
    return _base(
        hill_amplitude_m=0.4,
        bump_amplitude_m=0.03,
        base_ground="firm",
        grounds=(FIRM, coarse, soft),
        vegetations=(GRASS, bush),
        patches=(
            Patch(_WORLD, vegetation="bush", coverage=0.35, blob_radius_m=1.5),
            Patch(_WORLD, vegetation="grass", coverage=0.2, blob_radius_m=1.5),
            Patch(_CENTER, ground="coarse", vegetation=""),
            Patch(_NORTH, ground="firm", vegetation="grass", coverage=0.5),
            Patch(_SOUTH, ground="soft", vegetation="grass", coverage=0.7),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 50), _trail_stones(80)),
    )


def _env3(trampled: bool) -> TerrainParams:
    if trampled:
        shrub = dataclasses.replace(
            SHRUB, height_m=0.55, vibration_npm2=250.0, drag_nspm3=120.0, stone_height_m=0.035
        )
        bush = dataclasses.replace(BUSH, height_m=0.45, vibration_npm2=200.0, drag_nspm3=100.0)
    else:
        shrub, bush = SHRUB, BUSH
    return _base(
        hill_amplitude_m=0.3,
        bump_amplitude_m=0.03,
        base_ground="litter",
        grounds=(dataclasses.replace(FIRM, micro_roughness_m=0.01), LITTER),
        vegetations=(GRASS, bush, shrub),
        patches=(
            Patch(_WORLD, vegetation="shrub", coverage=0.6, blob_radius_m=2.0),
            Patch(_WORLD, vegetation="bush", coverage=0.2, blob_radius_m=1.5),
            Patch(_CENTER, vegetation="shrub"),
            Patch(_NORTH, vegetation="bush", coverage=0.8),
            Patch(_SOUTH, ground="firm", vegetation="grass", coverage=0.8),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 40), _trail_stones(80)),
    )


ENVIRONMENTS: dict[str, EnvDefinition] = {
    "env1": EnvDefinition(
        "env1",
        "mostly ground (gravel road, firm soil, mud band), little vegetation; rain makes it harsher",
        _env1(False),
        _env1(True),
    ),
    "env2": EnvDefinition(
        "env2",
        "ground and vegetation in between; rain makes it milder",
        _env2(False),
        _env2(True),
    ),
    "env3": EnvDefinition(
        "env3",
        "mostly vegetation (shrubs, bushes, grass); trampling makes it much milder",
        _env3(False),
        _env3(True),
    ),
}


def get_env(env: str) -> EnvDefinition:
    """The registered environment `env`; InputError listing the names otherwise."""
    if env not in ENVIRONMENTS:
        raise InputError(
            f"unknown environment {env!r}; registered: {', '.join(sorted(ENVIRONMENTS))}"
        )
    return ENVIRONMENTS[env]


def make_world(
    env: str,
    condition: str = "online",
    seed: int = 0,
    task: str | Task = "goal",
    **overrides: object,
) -> SimWorld:
    """Build the world of a registered environment and condition.

    `seed` drives the terrain's random details and every sensor's noise. `task` says when an
    episode ends: "goal" (default: `GoToGoal` to the environment's goal), "roam" (`Roam`: no
    goal) or a `Task`. `overrides` replace SimConfig fields (for example
    `control_period_s=0.1`, `lidar=LidarConfig(enabled=False)`, `odom=OdomConfig(0, 0, 0, 0)`);
    an unknown name raises ConfigError.
    """
    definition = get_env(env)
    params = definition.terrain_params(condition)
    fields = {f.name for f in dataclasses.fields(SimConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ConfigError(f"unknown SimConfig fields {unknown}; known: {', '.join(sorted(fields))}")
    config = dataclasses.replace(SimConfig(), **overrides)  # type: ignore[arg-type]
    chosen = task_by_name(task) if isinstance(task, str) else task
    terrain = generate_terrain(params, seed)
    return SimWorld(
        terrain,
        definition.start,
        definition.goal,
        config,
        seed,
        name=f"{env}/{condition}",
        routes=dict(definition.routes),
        task=chosen,
    )
