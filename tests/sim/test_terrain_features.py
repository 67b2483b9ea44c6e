"""Terrain the LiDAR can partly see: cobbles, their fill, loose stones on trails, the roughness
field (generate_terrain only: no physics)."""

from __future__ import annotations

import numpy as np

from arte.sim.terrain import (
    TUFT_FULL_HEIGHT_M,
    TUFT_HALF_SIZE_M,
    TUFTS_PER_M2,
    GroundType,
    Patch,
    RockField,
    TerrainParams,
    VegetationType,
    generate_terrain,
    tuft_shape,
)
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


def test_a_low_canopy_is_many_small_tufts_keeping_its_cover() -> None:
    assert tuft_shape(0.8) == (TUFTS_PER_M2, TUFT_HALF_SIZE_M)
    per, (lo, hi) = tuft_shape(0.2)
    k = 0.2 / TUFT_FULL_HEIGHT_M
    assert np.isclose(lo, TUFT_HALF_SIZE_M[0] * k) and np.isclose(hi, TUFT_HALF_SIZE_M[1] * k)
    assert np.isclose(per * lo * hi, TUFTS_PER_M2 * TUFT_HALF_SIZE_M[0] * TUFT_HALF_SIZE_M[1])
    assert tuft_shape(0.0) == tuft_shape(0.05)  # floored: a lawn is not a million tufts

    def tufts(height: float) -> np.ndarray:
        v = VegetationType("v", height_m=height, density=0.5)
        p = TerrainParams(
            size_m=(20.0, 10.0), vegetations=(v,),
            patches=(Patch((-10.0, -5.0, 10.0, 5.0), vegetation="v"),),
        )  # fmt: skip
        return generate_terrain(p, seed=3).tufts

    area = 20.0 * 10.0
    for height in (0.8, 0.2):
        t = tufts(height)
        per, (lo, hi) = tuft_shape(height)
        mean = per * 0.5 * area  # Poisson: within 5 sigma
        assert abs(t.shape[0] - mean) < 5 * np.sqrt(mean), (height, t.shape[0], mean)
        assert t[:, 3].min() >= lo and t[:, 3].max() <= hi
        # no tuft's top far above its canopy (the canopy varies +-25 %)
        assert (t[:, 2] + t[:, 3]).max() <= 1.25 * height + hi + 1e-9
    assert (tufts(0.2)[:, 2] + tufts(0.2)[:, 3]).max() < 0.4  # was up to 0.53 m with large tufts
