"""Terrain the LiDAR can partly see: cobbles, their fill, loose stones on trails, the roughness
field (generate_terrain only: no physics)."""

from __future__ import annotations

import numpy as np

from arte.sim.terrain import GroundType, Patch, RockField, TerrainParams, generate_terrain
from arte.sim.terrain import _distance_to_polyline as dist_to_line

TRAIL = ((-8.0, 0.0), (8.0, 0.0))


def _params(**ground: object) -> TerrainParams:
    g = GroundType("gravel", micro_roughness_m=0.0, **ground)  # type: ignore[arg-type]
    return TerrainParams(
        size_m=(20.0, 10.0), grounds=(GroundType("firm", micro_roughness_m=0.0), g),
        patches=(Patch((-10.0, -5.0, 0.0, 5.0), ground="gravel"),),
    )  # fmt: skip


def test_cobbles_are_visible_and_their_fill_is_not() -> None:
    bare = generate_terrain(_params(cobbles_per_m2=5.0, cobble_height_m=0.06), seed=1)
    filled = generate_terrain(
        _params(cobbles_per_m2=5.0, cobble_height_m=0.06, cobble_fill=0.7), seed=1
    )
    left = bare.spec.cell_centers()[0] < -0.5
    right = bare.spec.cell_centers()[0] > 0.5
    # the LiDAR's surface has the stones on the gravel half only, the same in both
    assert bare.smooth_height[left].max() > 0.04 and np.abs(bare.smooth_height[right]).max() < 1e-6
    np.testing.assert_array_equal(bare.smooth_height, filled.smooth_height)
    # the wheels meet 30 % of their height where fines fill them
    np.testing.assert_allclose(bare.height[left].max(), bare.smooth_height[left].max(), rtol=1e-6)
    np.testing.assert_allclose(filled.height[left].max(), 0.3 * bare.height[left].max(), rtol=0.02)


def test_loose_stones_lie_on_trails_and_rocks_keep_off() -> None:
    def params(on_trails: bool) -> TerrainParams:
        return TerrainParams(
            size_m=(20.0, 10.0), keep_clear=(TRAIL,), keep_clear_radius_m=1.2,
            rock_fields=(RockField((-9.0, -4.0, 9.0, 4.0), 60, (0.1, 0.15), (0.04, 0.06), on_trails),),
        )  # fmt: skip

    for on, near in ((True, True), (False, False)):
        t = generate_terrain(params(on), seed=2)
        d = np.array([float(dist_to_line(np.array(r.x), np.array(r.y), TRAIL)) for r in t.rocks])
        assert (d < 0.5).any() == near


def test_the_roughness_field_scales_what_is_seen_and_felt_alike() -> None:
    g = GroundType("firm", micro_roughness_m=0.01, meso_roughness_m=0.02)
    t = generate_terrain(
        TerrainParams(size_m=(40.0, 40.0), grounds=(g,), roughness_field_sigma=0.5), seed=3
    )
    seen = t.smooth_height
    felt = t.height - t.smooth_height
    # local std over 2 m blocks: where the ground looks rougher it feels rougher
    k = 20
    h, w = (s // k * k for s in seen.shape)
    blocks = [
        a[:h, :w].reshape(h // k, k, w // k, k).std(axis=(1, 3)).ravel() for a in (seen, felt)
    ]
    assert np.corrcoef(*blocks)[0, 1] > 0.7
    assert blocks[0].max() > 2 * blocks[0].min()
