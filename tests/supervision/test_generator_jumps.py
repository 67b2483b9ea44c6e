"""SampleGenerator across a pose jump (an odometry reset, a glitch): the jump adds no travel,
so a poll forms the windows of the robot's travel only (not one per 0.25 m of the jump), the
window holding the jump is dropped ("pose_jump"), and samples come again after it. The
config's fields are checked with their names and values."""

from __future__ import annotations

import numpy as np
import pytest

from arte.core import ConfigError, GridSpec, ImuBatch, Pose
from arte.supervision import MapSnapshot, SampleGenerator, SupervisionConfig

SPEED = 0.8
IMU_HZ = 200.0


def _windows(gen: SampleGenerator) -> int:
    return gen.stats["samples"] + sum(v for k, v in gen.stats.items() if k.startswith("drop_"))


def _drive(gen: SampleGenerator, seconds: float, jump_at_s: float, jump_m: float) -> list:  # type: ignore[type-arg]
    """Along +x at SPEED; from `jump_at_s` the odometry's x is `jump_m` further. Snapshots of
    flat ground follow the robot (in the odometry's frame, as a map reset would)."""
    cn = np.full((3, 400, 400), 0.1, np.float32)
    known = np.ones((400, 400), bool)
    rng = np.random.default_rng(0)
    out = []
    for k in range(1, int(seconds * 50) + 1):  # 50 Hz poses, IMU batches between them
        t = k / 50.0
        x = SPEED * t + (jump_m if t >= jump_at_s else 0.0)
        ts = t - 0.02 + np.arange(1, 5) / IMU_HZ
        acc = np.zeros((4, 3), np.float32)
        acc[:, 2] = 9.81 + rng.normal(0, 0.3, 4)
        gen.add_imu(ImuBatch(ts, acc, np.zeros_like(acc)))
        gen.add_pose(Pose.from_xyz_rpy(x, 0.0, 0.0, stamp_s=t))
        if k % 5 == 0 and gen.wants_snapshot((x, 0.0)):
            spec = GridSpec(0.05, (400, 400), (x - 10.0, -10.0))
            gen.add_snapshot(MapSnapshot(cn, known, spec, (x, 0.0), t))
        out += gen.poll()
    return out


@pytest.mark.parametrize("jump_m", [1e5, -3e6, 50.0])
def test_a_pose_jump_costs_one_window_not_one_per_quarter_metre_of_it(jump_m: float) -> None:
    gen = SampleGenerator()
    samples = _drive(gen, 12.0, 6.0, jump_m)
    travel = SPEED * 12.0
    # the windows formed are those of the travelled distance, whatever the jump's size
    assert _windows(gen) <= travel / gen.config.spacing_m + 2
    assert gen.stats["drop_pose_jump"] >= 1
    before = [s for s in samples if s.stamp_s < 6.0]
    after = [s for s in samples if s.stamp_s > 6.0]
    assert len(before) > 5 and len(after) > 5  # it recovers after the jump
    assert all(abs(s.x - (SPEED * s.stamp_s + jump_m)) < 0.1 for s in after)
    assert all(abs(s.x - SPEED * s.stamp_s) < 0.1 for s in before)  # no sample straddles


def test_one_poll_after_a_1e5_m_jump_forms_no_window_inside_the_jump() -> None:
    gen = SampleGenerator()
    _drive(gen, 6.0, 100.0, 0.0)
    formed = _windows(gen)
    gen.add_pose(Pose.from_xyz_rpy(1e5, 0.0, 0.0, stamp_s=6.02))
    gen.add_pose(Pose.from_xyz_rpy(1e5 + 0.016, 0.0, 0.0, stamp_s=6.04))
    assert gen.poll() == []
    assert _windows(gen) - formed <= 3  # the windows waiting at the jump, not 400,000


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("patch_m", 0.0),
        ("spacing_m", float("nan")),
        ("window_m", -0.5),
        ("window_m", 1e9),
        ("min_speed_mps", -1.0),
        ("max_yaw_rate_radps", 0.0),
        ("min_imu_rate_hz", float("inf")),
        ("lookback_m", -1.0),
        ("min_known_fraction", 1.5),
        ("history_s", 0.0),
        ("history_s", 1e6),
        ("snapshots_kept", 0),
        ("snapshots_kept", 10**6),
        ("snapshots_kept", 2.5),
        ("max_pose_jump_m", 0.0),
        ("max_speed_mps", float("nan")),
        ("imu_timeout_s", True),
    ],
)
def test_supervision_config_refuses_values_that_make_no_sense(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"SupervisionConfig\.{field} .*{value!r}"):
        SupervisionConfig(**{field: value})  # type: ignore[arg-type]


def test_supervision_config_takes_its_edges() -> None:
    SupervisionConfig(
        min_speed_mps=0.0, min_known_fraction=1.0, lookback_m=0.0, snapshots_kept=1000
    )
