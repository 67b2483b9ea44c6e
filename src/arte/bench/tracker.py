"""`arte bench tracker`: latency of one MPPI command, ours against pytorch_mppi's `MPPI`.

The scene is the loop's: a 20 m costmap at 0.25 m (the ARTE costmap's default stride of 5 map
cells) with smooth random cost, unknown corners and lethal blobs, and a curved 15 m path of 61
points. Each controller drives its own simulated robot (unicycle kinematics, 0.1 s steps) along
the path from the same start, so the warm start is exercised as on a robot; the costmap is the
same object every call (cached), as between two costmap updates.

The reference, measured in the same run, is pytorch_mppi 0.9.1's `MPPI` with the same
kinematics and the same cost: its dynamics callable is one Euler step, its running cost reads
the same per-step field (`grid_sample`, built each call by the same code as ours) and adds the
same effort and smoothness terms (the previous control kept between its step calls). It rolls
out step by step, as its API does; ours integrates the whole horizon at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from arte.core.costmap import Costmap
from arte.core.robot import RobotGeometry
from arte.core.threads import set_threads, torch_threads
from arte.core.types import GridSpec
from arte.planning.mppi import MPPIConfig, MPPITracker


@dataclass(frozen=True, slots=True)
class TrackerBench:
    """Per-command latency of one configuration (milliseconds)."""

    samples: int
    horizon: int
    threads: int
    commands: int
    ours_p50_ms: float
    ours_p95_ms: float
    reference_p50_ms: float | None
    reference_p95_ms: float | None
    ratio_p50: float | None  # reference / ours
    ratio_p95: float | None
    costmap_setup_ms: float  # a new Costmap object: building its field (once per costmap)


def scene(seed: int = 0) -> tuple[Costmap, np.ndarray, tuple[float, float, float]]:
    """The benchmark's costmap, path (61, 2) and start state."""
    rng = np.random.default_rng(seed)
    spec = GridSpec(0.25, (80, 80), (-10.0, -10.0))
    gx, gy = spec.cell_centers()
    cost = 0.3 + 0.2 * np.sin(gx / 1.7 + rng.uniform(0, 6)) * np.cos(gy / 2.3 + rng.uniform(0, 6))
    cost32 = np.clip(cost + rng.uniform(0, 0.1, cost.shape), 0, 1).astype(np.float32)
    lethal = np.zeros(spec.shape, np.bool_)
    for cx, cy in rng.uniform(-8, 8, (6, 2)):
        lethal |= np.hypot(gx - cx, gy - cy) < 0.6
    xs = np.linspace(-7.0, 7.0, 61)
    path = np.stack([xs, 2.0 * np.sin(xs / 2.5)], axis=1)
    lethal &= np.min(np.hypot(gx[..., None] - xs, gy[..., None] - path[:, 1]), axis=-1) > 1.5
    unknown = (np.abs(gx) > 8.5) & (np.abs(gy) > 8.5)
    unc = unknown.astype(np.float32)
    heading = math.atan2(path[1, 1] - path[0, 1], path[1, 0] - path[0, 0])
    return Costmap(spec, cost32, unc, lethal, unknown), path, (-7.0, path[0, 1], heading)


def _step(state: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    x, y, yaw = state
    return np.array([x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + w * dt])


def _drive(
    command: Callable[[np.ndarray], tuple[float, float]],
    start: tuple[float, float, float],
    dt: float,
    commands: int,
    warmup: int,
) -> list[float]:
    state = np.asarray(start, np.float64)
    out = []
    for i in range(commands + warmup):
        t0 = time.perf_counter()
        v, w = command(state)
        if i >= warmup:
            out.append(time.perf_counter() - t0)
        state = _step(state, v, w, dt)
    return out


def _pytorch_mppi_command(
    tracker: MPPITracker, costmap: Costmap, path: np.ndarray, seed: int
) -> Callable[[np.ndarray], tuple[float, float]] | None:
    """A `command(state)` of pytorch_mppi's MPPI on our cost; None if it is not installed."""
    try:
        from pytorch_mppi import MPPI
    except ImportError:
        return None
    cfg = tracker.config
    dt = cfg.dt_s
    lo = torch.tensor([tracker.limits[0][0], tracker.limits[1][0]])
    hi = torch.tensor([tracker.limits[0][1], tracker.limits[1][1]])
    inv = tracker._inv_scale[:, 0]
    current: dict[str, Any] = {}

    def dynamics(s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        yaw = s[:, 2]
        nxt = torch.empty_like(s)
        nxt[:, 0] = s[:, 0] + u[:, 0] * torch.cos(yaw) * dt
        nxt[:, 1] = s[:, 1] + u[:, 0] * torch.sin(yaw) * dt
        nxt[:, 2] = yaw + u[:, 1] * dt
        return nxt

    def running_cost(s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        ax, bx, ay, by = current["affine"]
        grid = torch.stack([s[:, 0] * ax + bx, s[:, 1] * ay + by], dim=1)
        c = F.grid_sample(
            current["field"], grid[None, None], "bilinear", "border", align_corners=False
        )[0, 0, 0]
        un = u * inv
        du = un - current["prev_u"] * inv  # the calls come in step order
        current["prev_u"] = u
        return (
            c
            + cfg.effort_weight * (un * un).sum(dim=1)
            + cfg.smoothness_weight * (du * du).sum(dim=1)
        )

    torch.manual_seed(seed)
    ctrl = MPPI(
        dynamics,
        running_cost,
        3,
        torch.diag(torch.tensor([cfg.v_std_mps**2, cfg.omega_std_radps**2])),
        num_samples=cfg.samples,
        horizon=cfg.horizon,
        lambda_=cfg.temperature,
        u_min=lo,
        u_max=hi,
        U_init=torch.zeros((cfg.horizon, 2)),
    )
    last = torch.zeros(2)

    def command(state: np.ndarray) -> tuple[float, float]:
        nonlocal last
        with torch.inference_mode():
            if tracker._map_source is not costmap:
                tracker._set_costmap(costmap)
            field, affine = tracker._window_field(path, float(state[0]), float(state[1]))
            current["field"], current["affine"] = field, affine
            current["prev_u"] = last.expand(cfg.samples, 2)
            s = torch.tensor(state, dtype=torch.float32)
            u = ctrl.command(s)
        last = u.clone()
        return float(u[0]), float(u[1])

    return command


def run_one(
    samples: int, horizon: int, threads: int, commands: int, reference: bool, seed: int = 0
) -> TrackerBench:
    """Time `commands` commands of ours (and of pytorch_mppi with `reference`), torch on
    `threads` threads (left so: `run` puts the caller's count back)."""
    set_threads(torch_threads=threads)
    costmap, path, start = scene(seed)
    cfg = MPPIConfig(samples=samples, horizon=horizon, threads=threads)
    robot = RobotGeometry()
    ours = MPPITracker(cfg, robot, seed)
    t_ours = _drive(lambda s: ours.command(s, path, costmap), start, cfg.dt_s, commands, 5)
    setup = []
    for _ in range(5):
        fresh = replace(costmap)
        t0 = time.perf_counter()
        with torch.inference_mode():
            ours._set_costmap(fresh)
        setup.append(time.perf_counter() - t0)
    ref_ms: list[float] | None = None
    if reference:
        helper = MPPITracker(cfg, robot, seed)
        cmd = _pytorch_mppi_command(helper, costmap, path, seed)
        if cmd is not None:
            ref_ms = list(np.asarray(_drive(cmd, start, cfg.dt_s, commands, 5)) * 1e3)
    o = np.asarray(t_ours) * 1e3
    o50, o95 = float(np.percentile(o, 50)), float(np.percentile(o, 95))
    r50 = r95 = None
    if ref_ms is not None:
        r50, r95 = float(np.percentile(ref_ms, 50)), float(np.percentile(ref_ms, 95))
    return TrackerBench(
        samples=samples,
        horizon=horizon,
        threads=threads,
        commands=commands,
        ours_p50_ms=o50,
        ours_p95_ms=o95,
        reference_p50_ms=r50,
        reference_p95_ms=r95,
        ratio_p50=None if r50 is None else r50 / o50,
        ratio_p95=None if r95 is None else r95 / o95,
        costmap_setup_ms=float(np.median(setup) * 1e3),
    )


def reference_available() -> bool:
    """Whether pytorch_mppi imports (the `bench` extra)."""
    try:
        import pytorch_mppi  # noqa: F401
    except ImportError:
        return False
    return True


def run(commands: int = 100, one_thread: bool = True) -> dict[str, object]:
    """2000 x 56 on 2 threads (and 1 with `one_thread`), ours and pytorch_mppi; 1000 x 30 for
    the design doc's figure. Returns one JSON-able dict; its top level describes 2000 x 56 on 2
    threads."""
    with torch_threads(torch.get_num_threads()):  # the caller's count, back after the runs
        rows = [run_one(2000, 56, 2, commands, True)]
        if one_thread:
            rows.append(run_one(2000, 56, 1, commands, True))
        rows.append(run_one(1000, 30, 2, commands, True))
    main = rows[0]
    return {
        **asdict(main),
        "target_p95_ms": 20.0,
        "meets_target": main.ours_p95_ms <= 20.0,
        "reference": "pytorch_mppi.MPPI" if reference_available() else None,
        "rows": [asdict(r) for r in rows],
    }
