"""The registry of environments: env1, env2, env3 (paper Fig. 1), each offline and online.

All three share one layout (50 m x 40 m; start west, goal east, 36 m apart) with three reference
routes, so that a costmap that knows the true cost can choose a better one:

- "direct": straight along y = 0 through the centre band (the paper's "road part");
- "north" and "south": detours through bands at y = +10 and y = -10.

Random rock fields keep clear of these routes (trails). Between the offline and the online
condition only physical parameters change (the geometry from the same seed is the same, apart
from env3's trampled trail being lower); see docs/sim.md for the table of every parameter.

The worlds follow three rules (issue 30, checked by `arte sim benchmark`): the change re-ranks
the routes (offline one band is best by the planner's rule, online another); each band has a
look of its own that the LiDAR resolves (cobbles, a canopy of its own height and cover, bare
ground smooth to the eye); and the change is, wherever physics allows, what the LiDAR cannot
see.

- env1: mostly ground. After rain the graded gravel road, the mildest band dry, loses its
  fines and becomes the harshest; the field's crust breaks into clods; the soaked mud band
  rides softer.
- env2: ground and vegetation. After rain wet fines fill the coarse gravel road, the harshest
  band dry, and it becomes the mildest; the mud under the south bushes gets deeper ruts.
- env3: mostly vegetation. Traffic tramples the bramble-choked trail, the harshest band, into
  the mildest; the detours (a stony glade, leaf litter over roots) stay as they were.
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
RUSH = VegetationType("rush", height_m=0.8, density=0.6, drag_nspm3=35.0, vibration_npm2=70.0)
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
    # the graded gravel road: cobbles in view, its fines bedding them (smooth to ride); rain
    # washes the fines out (the stones stand bare, the gravel between them rough)
    gravel = dataclasses.replace(
        GRAVEL, meso_roughness_m=0.005, micro_roughness_m=0.03 if rain else 0.002,
        cobble_fill=0.1 if rain else 0.9,
    )  # fmt: skip
    # the open ground around the bands: firm soil, well drained, the same in both conditions
    firm = dataclasses.replace(FIRM, meso_roughness_m=0.01)
    # the field north of the road: ploughed-in soil under grass; rain softens its crust to clods
    field = dataclasses.replace(firm, name="field")
    field = dataclasses.replace(field, micro_roughness_m=0.012) if rain else field
    # the mud flat south of it, under rushes; between them the LiDAR sees its pocked surface
    # (crack-polygon rims, old footprints: 14 mm at 0.3 m, in both conditions: rain softens
    # the clay, it does not level it; docs/sim.md "A sixth try"); dry, it is baked hard and
    # cracked (15 mm, below the LiDAR's resolution); rain soaks it: soft (the wheels sink in
    # and the bumps are damped) and slippery, and the swelling clay closes the cracks
    mud = dataclasses.replace(
        SOFT, name="mud", meso_roughness_m=0.014, timeconst_s=0.03, micro_roughness_m=0.015
    )
    mud = (
        dataclasses.replace(mud, friction=0.5, timeconst_s=0.1, micro_roughness_m=0.01)
        if rain
        else mud
    )
    return _base(
        hill_amplitude_m=0.5,
        bump_amplitude_m=0.04,
        base_ground="firm",
        grounds=(firm, gravel, mud, field),
        vegetations=(GRASS, BUSH, RUSH),
        patches=(
            Patch(_WORLD, vegetation="grass", coverage=0.15, blob_radius_m=1.5),
            Patch(_WORLD, vegetation="bush", coverage=0.08, blob_radius_m=1.2),
            Patch(_CENTER, ground="gravel", vegetation=""),
            Patch(_SOUTH, ground="mud", vegetation=""),
            Patch(_SOUTH, vegetation="rush", coverage=0.6, blob_radius_m=0.8),
            Patch(_NORTH, ground="field"),
            Patch(_NORTH, vegetation="grass", coverage=0.5, blob_radius_m=1.0),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 70), _trail_stones(120)),
    )


def _env2(rain: bool) -> TerrainParams:
    if rain:
        # wet fines fill the coarse gravel between its stones and soften it
        coarse = dataclasses.replace(
            COARSE, timeconst_s=0.05, solimp_width_m=0.02, micro_roughness_m=0.003,
            cobble_fill=0.85, meso_roughness_m=0.006,
        )  # fmt: skip
        # the mud softens and the wheels dig ruts that the puddles hide (flat water to a LiDAR)
        soft = dataclasses.replace(SOFT, timeconst_s=0.07, micro_roughness_m=0.03)
    else:
        coarse = dataclasses.replace(COARSE, meso_roughness_m=0.006)
        soft = SOFT
    # the bushes, on the mud and around: stiff-stemmed, the same in both conditions
    bush = dataclasses.replace(BUSH, vibration_npm2=1600.0)
    # the north field: firm soil with clods under tussock grass, the same in both conditions
    firm = dataclasses.replace(FIRM, meso_roughness_m=0.01)
    tussock = dataclasses.replace(GRASS, name="tussock", vibration_npm2=120.0)
    return _base(
        hill_amplitude_m=0.4,
        bump_amplitude_m=0.03,
        base_ground="firm",
        grounds=(firm, coarse, soft),
        vegetations=(GRASS, bush, tussock),
        patches=(
            Patch(_WORLD, vegetation="bush", coverage=0.35, blob_radius_m=1.5),
            Patch(_WORLD, vegetation="grass", coverage=0.2, blob_radius_m=1.5),
            Patch(_CENTER, ground="coarse", vegetation=""),
            Patch(_NORTH, ground="firm", vegetation="tussock", coverage=0.6, blob_radius_m=1.0),
            Patch(_SOUTH, ground="soft", vegetation="bush", coverage=0.7),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 50), _trail_stones(80)),
    )


def _env3(trampled: bool) -> TerrainParams:
    # the trail through the thicket (the centre): brambles, taller and denser than the shrubs
    # around; traffic tramples the trail (not the thicket or the detours): the stems flattened
    # and broken, a third as high and as dense, barely shaking the robot, their hidden stones
    # pressed into the ground
    bramble = VegetationType(
        "bramble", height_m=1.0, density=0.95, drag_nspm3=300.0, vibration_npm2=1600.0,
        hidden_stones_per_m2=0.4, stone_height_m=0.06,
    )  # fmt: skip
    if trampled:
        bramble = dataclasses.replace(
            bramble, height_m=0.2, density=0.4, vibration_npm2=100.0, drag_nspm3=60.0,
            stone_height_m=0.02,
        )  # fmt: skip
    # the trail's own floor: an old track of packed earth under the brambles
    track = dataclasses.replace(FIRM, name="track", micro_roughness_m=0.003, meso_roughness_m=0.006)
    # the south detour: leaf litter over a mat of roots, which the litter hides from the
    # LiDAR (smooth to the eye, rough to the wheels)
    rooty = dataclasses.replace(
        LITTER, name="rooty", micro_roughness_m=0.012, meso_roughness_m=0.004, timeconst_s=0.03
    )
    # the north detour: a stony glade (firm ground, stones in view)
    stony = dataclasses.replace(
        FIRM, name="stony", micro_roughness_m=0.012, meso_roughness_m=0.01, cobbles_per_m2=4.0,
        cobble_height_m=0.04,
    )  # fmt: skip
    return _base(
        hill_amplitude_m=0.3,
        bump_amplitude_m=0.03,
        base_ground="litter",
        grounds=(dataclasses.replace(FIRM, micro_roughness_m=0.01), LITTER, stony, rooty, track),
        vegetations=(GRASS, BUSH, SHRUB, bramble),
        patches=(
            Patch(_WORLD, vegetation="shrub", coverage=0.6, blob_radius_m=2.0),
            Patch(_WORLD, vegetation="bush", coverage=0.2, blob_radius_m=1.5),
            Patch(_CENTER, ground="track", vegetation="bramble"),
            Patch(_NORTH, ground="stony", vegetation=""),
            # the south detour: an open floor of leaf litter over roots (smooth to the eye)
            Patch(_SOUTH, ground="rooty", vegetation=""),
            *_clear_pads(),
        ),
        rock_fields=(RockField(_WORLD, 40), _trail_stones(80)),
    )


ENVIRONMENTS: dict[str, EnvDefinition] = {
    "env1": EnvDefinition(
        "env1",
        "mostly ground (gravel road, firm field, mud flat), little vegetation; rain makes the road harsher",
        _env1(False),
        _env1(True),
    ),
    "env2": EnvDefinition(
        "env2",
        "ground and vegetation (coarse gravel road, grass, bushes on mud); rain makes the road milder",
        _env2(False),
        _env2(True),
    ),
    "env3": EnvDefinition(
        "env3",
        "mostly vegetation (a bramble trail, a stony glade, leaf litter over roots); trampling makes the trail much milder",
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
