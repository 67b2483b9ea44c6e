"""`arte sim check`: drive a scripted route and measure speed and sensor rates.

The reference, measured in the same process on the same compiled model, is bare `mj_step`
throughput without sensors, tyre model or Python around it; the ratio beside the absolute
figure is what stays comparable on a shared, noisy machine (docs/design.md, "Tests and
benchmarks").
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass

import mujoco

from arte.sim.config import LidarConfig
from arte.sim.envs import make_world


@dataclass(frozen=True, slots=True)
class CheckResult:
    """Figures of one check run (times in seconds)."""

    env: str
    condition: str
    seed: int
    caster: str
    sim_seconds: float
    wall_seconds: float
    cpu_seconds: float
    real_time_factor: float
    cpu_real_time_factor: float
    lidar_hz: float
    imu_hz: float
    lidar_points_per_scan: float
    rays_cast_per_scan: float
    episodes: int
    end_reasons: tuple[str, ...]
    clipped_commands: int
    reference_steps_per_s: float
    reference_real_time_factor: float
    ratio_to_reference: float
    build_seconds: float
    load_average_1min: float

    def as_dict(self) -> dict[str, object]:
        """The figures as a JSON-ready dict."""
        d = asdict(self)
        d["end_reasons"] = list(self.end_reasons)
        return d


def scripted_command(t_s: float) -> tuple[float, float]:
    """The check's route: 0.8 m/s with a slow weave (period 8 s, +-0.3 rad/s)."""
    return 0.8, 0.3 * math.sin(2 * math.pi * t_s / 8.0)


def run_check(
    env: str, condition: str = "online", seconds: float = 20.0, seed: int = 0, caster: str = "numba"
) -> CheckResult:
    """Build the world, drive `seconds` of simulated time, time it against bare mj_step.

    `caster`: the LiDAR's ray caster, "numba" (default) or "mujoco" (mj_multiRay).
    """
    t0 = time.perf_counter()
    world = make_world(env, condition, seed, lidar=LidarConfig(caster=caster))
    build = time.perf_counter() - t0
    world.step((0.0, 0.0))  # compile the numba kernels outside the timing
    world.reset()

    sim = 0.0
    scans = imu = points = rays = clipped = 0
    episodes = 1
    reasons: list[str] = []
    w0, c0 = time.perf_counter(), time.process_time()
    t_ep = 0.0
    while sim < seconds:
        out = world.step(scripted_command(t_ep))
        t_ep = out.time_s
        if out.done:
            reasons.append(out.reason or "")
            sim += out.time_s
            scans += world.stats.scans
            imu += world.stats.imu_samples
            points += world.stats.lidar_returns
            rays += world.stats.rays_cast
            clipped += world.stats.clipped_commands
            world.reset()
            episodes += 1
            t_ep = 0.0
            continue
        if sim + out.time_s >= seconds:
            break
    sim += world.stats.sim_time_s
    scans += world.stats.scans
    imu += world.stats.imu_samples
    points += world.stats.lidar_returns
    rays += world.stats.rays_cast
    clipped += world.stats.clipped_commands
    wall = time.perf_counter() - w0
    cpu = time.process_time() - c0

    # Reference: the same model, bare mj_step from the start pose, timed in two blocks (the
    # faster block is kept: the one least disturbed by other load).
    model = world.model
    data = mujoco.MjData(model)
    n_ref = max(2000, int(seconds / model.opt.timestep / 8))
    best = math.inf
    for _ in range(2):
        r0 = time.perf_counter()
        for _ in range(n_ref):
            mujoco.mj_step(model, data)
        best = min(best, time.perf_counter() - r0)
    ref_steps = n_ref / best
    ref_rtf = ref_steps * model.opt.timestep
    rtf = sim / wall
    return CheckResult(
        env=env,
        condition=condition,
        seed=seed,
        caster=caster,
        sim_seconds=sim,
        wall_seconds=wall,
        cpu_seconds=cpu,
        real_time_factor=rtf,
        cpu_real_time_factor=sim / cpu if cpu > 0 else math.inf,
        lidar_hz=scans / sim,
        imu_hz=imu / sim,
        lidar_points_per_scan=points / max(scans, 1),
        rays_cast_per_scan=rays / max(scans, 1),
        episodes=episodes,
        end_reasons=tuple(reasons),
        clipped_commands=clipped,
        reference_steps_per_s=ref_steps,
        reference_real_time_factor=ref_rtf,
        ratio_to_reference=rtf / ref_rtf,
        build_seconds=build,
        load_average_1min=os.getloadavg()[0],
    )
