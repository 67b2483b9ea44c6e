"""Small seeded worlds for the simulator's tests (analytic terrains: a plane, one rock, one
vegetation patch)."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from arte.sim import (
    GroundType,
    OdomConfig,
    Patch,
    Rock,
    SimConfig,
    SimWorld,
    TerrainParams,
    VegetationType,
    generate_terrain,
)

FLAT_GROUND = GroundType("firm", friction=0.9, micro_roughness_m=0.0)


def flat_world(
    rocks: tuple[Rock, ...] = (),
    vegetation: tuple[VegetationType, ...] = (),
    patches: tuple[Patch, ...] = (),
    seed: int = 0,
    **config: object,
) -> SimWorld:
    """A flat 30 m x 20 m world (no micro-roughness), start (-10, 0) heading +x, exact odometry."""
    params = TerrainParams(
        size_m=(30.0, 20.0),
        grounds=(FLAT_GROUND,),
        vegetations=vegetation,
        patches=patches,
        rocks=rocks,
    )
    config.setdefault("odom", OdomConfig(0.0, 0.0, 0.0, 0.0))
    cfg = SimConfig(**config)  # type: ignore[arg-type]
    return SimWorld(generate_terrain(params, seed), (-10.0, 0.0, 0.0), (12.0, 0.0), cfg, seed)


@pytest.fixture(scope="module")
def flat() -> SimWorld:
    return flat_world()
