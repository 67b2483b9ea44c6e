"""Clock steps, bad stamps and pose jumps: one counted reset each, no straddling sample, and
the loop goes on as before."""

from __future__ import annotations

import numpy as np
import pytest

from arte.core import ImuBatch, Pose
from arte.mapping import GridMapConfig
from arte.pipeline import Arte, ArteConfig
from arte.supervision.generator import Sample
from tests.pipeline.stream import SPEED, rough, stream

CFG = ArteConfig(method="mean", map=GridMapConfig(size_m=6.0))


def _run(
    seconds: float, inject: dict[int, Pose] | None = None, **kw: object
) -> tuple[Arte, list[Sample]]:
    arte = Arte(CFG)
    for k, c in enumerate(stream(seconds, **kw)):  # type: ignore[arg-type]
        poses = list(c.poses)
        if inject and k in inject:
            poses.append(inject[k])
        arte.process(pose=poses, imu=c.imu, scan=c.scan)
    return arte, arte.recent_samples()


def _honest(samples: list[Sample], x_offset: float = 0.0) -> float:
    """Correlation of the samples' C_r with the stripes under them (1 = all honest)."""
    x = np.array([s.x for s in samples]) - x_offset
    return float(np.corrcoef([s.cost for s in samples], rough(x))[0, 1])


@pytest.fixture(scope="module")
def clean() -> tuple[Arte, list[Sample]]:
    return _run(24.0)


def test_a_clean_stream_has_no_reset(clean) -> None:  # type: ignore[no-untyped-def]
    arte, samples = clean
    assert not arte.time_resets and not arte.dropped
    assert len(samples) > 70 and _honest(samples) > 0.85


def test_one_pose_stamped_1e9_costs_two_resets_and_nothing_else(clean) -> None:  # type: ignore[no-untyped-def]
    bad = Pose.from_xyz_rpy(12.0, 0.0, 0.0, stamp_s=1e9)
    arte, samples = _run(24.0, inject={120: bad})
    assert arte.time_resets == {"clock": 2}
    late = [s for s in samples if s.stamp_s > 13.0]
    clean_late = [s for s in clean[1] if s.stamp_s > 13.0]
    assert len(late) >= 0.7 * len(clean_late) and _honest(late) > 0.85
    # the map follows the robot again
    assert arte.map is not None
    cx = arte.map.spec.origin_xy[0] + arte.map.spec.shape[1] * arte.map.spec.resolution_m / 2
    assert abs(cx - 24.0 * SPEED) < 0.5


@pytest.mark.parametrize(
    ("name", "clock"),
    [
        ("back 300 s", lambda t: 1000.0 + t if t < 10.0 else 700.0 + t),
        ("reset to 0", lambda t: 500.0 + t if t < 10.0 else t - 10.0),
        ("forward 1e6 s", lambda t: t if t < 10.0 else 1e6 + t),
    ],
)
def test_clock_steps_reset_once_and_no_sample_straddles(name, clock) -> None:  # type: ignore[no-untyped-def]
    arte, samples = _run(24.0, clock=clock)
    assert arte.time_resets == {"clock": 1}, name
    before, after = clock(9.99), clock(10.0)
    old = [s for s in samples if abs(s.stamp_s - before) < 10.0]
    new = [s for s in samples if abs(s.stamp_s - after - 7.0) < 7.1]
    assert len(old) + len(new) == len(samples)  # every sample lies in one clock's span
    assert len(new) > 35 and _honest(new) > 0.85
    # the IMU of the other clock was never paired: no window took samples across the step
    assert all(s.stamp_s - after > 0.25 for s in new)


@pytest.mark.parametrize("jump_m", [1e3, 1e6])
def test_a_pose_jump_resets_once_in_time_independent_of_its_size(jump_m: float) -> None:
    arte, samples = _run(24.0, offset=lambda t: 0.0 if t < 10.0 else jump_m)
    assert arte.time_resets == {"pose": 1}
    stats = arte.generator.stats
    windows = stats["samples"] + sum(v for k, v in stats.items() if k.startswith("drop_"))
    # the windows formed are those of the travelled distance (24 m / 0.25 m), not of the jump
    assert windows < 24.0 * SPEED / 0.25 + 5
    new = [s for s in samples if s.x > jump_m / 2]
    assert len(new) > 35 and _honest(new, x_offset=jump_m) > 0.85
    assert arte.map is not None and arte.map.spec.origin_xy[0] > jump_m - 10


def test_imu_far_from_the_odometry_clock_is_dropped_and_counted() -> None:
    arte = Arte(CFG)
    for k, c in enumerate(stream(6.0)):
        imu = c.imu
        if k == 30:
            imu = ImuBatch(imu.stamps_s + 1e9, imu.linear_acceleration, imu.angular_velocity)
        arte.process(pose=c.poses, imu=imu, scan=c.scan)
    assert arte.dropped == {"imu_off_clock": 40}
    assert not arte.time_resets


def test_jump_bounds_are_validated() -> None:
    from arte.core import ConfigError

    for name in ("max_clock_jump_s", "max_pose_jump_m", "max_speed_mps"):
        with pytest.raises(ConfigError, match=name):
            ArteConfig(**{name: 0.0})  # type: ignore[arg-type]


def test_the_loop_at_10_cm_cells_cuts_patches_of_the_same_metres() -> None:
    """patch_m and stride_m are lengths: at 0.1 m cells the loop cuts 4-cell (0.4 m) patches
    and its costmap has 0.2 m cells, where the same lengths are 8 and 4 cells at 0.05 m."""
    from arte.costmap import CostmapConfig
    from arte.supervision.generator import SupervisionConfig

    for res, cells in ((0.1, 4), (0.05, 8)):
        cfg = ArteConfig(
            method="mean",
            map=GridMapConfig(size_m=6.0, resolution_m=res),
            supervision=SupervisionConfig(patch_m=0.4),
            costmap=CostmapConfig(stride_m=0.2, patch_m=0.4),
        )
        arte = Arte(cfg)
        for c in stream(12.0):
            arte.process(pose=c.poses, imu=c.imu, scan=c.scan)
        samples = arte.recent_samples()
        assert len(samples) > 10
        assert {s.patch.shape for s in samples} == {(3, cells, cells)}
        assert arte.costmap is not None and arte.costmap.spec.resolution_m == pytest.approx(0.2)
        assert _honest(samples) > 0.5
