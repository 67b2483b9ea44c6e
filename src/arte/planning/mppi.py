"""MPPI path tracker for a skid-steer robot: follows the planner's polyline over a `Costmap`.

Model Predictive Path Integral control (Williams et al., 2017), in the form of Nav2's MPPI
controller: sample `samples` control sequences of `horizon` steps around a nominal one, roll the
skid-steer (unicycle) kinematics forward, score each rollout, and replace the nominal by the
softmax-weighted mean of the samples (weights exp(-S / temperature)). The first control is the
command; the nominal, shifted by one step, warm-starts the next call.

The rollout is written here in torch rather than with pytorch_mppi (`docs/tracker.md`): the
kinematics x += v cos(yaw) dt, y += v sin(yaw) dt, yaw += omega dt are integrated for all steps at
once (cumulative sums over the horizon, no Python loop per step), and every per-step cost term
is read in one `grid_sample` per field for all samples and steps.

Cost of one rollout (controls u_t = (v_t, omega_t), positions p_t after step t, t = 1..T):

    sum_t [ path_weight * d(p_t)^2                       distance to the path (metres^2)
          + cost_weight * c(p_t) * |v_t| dt              costmap cost per metre driven, bilinear
          + lethal_weight * l(p_t)                       lethal cells (grown by lethal_margin_m), bilinear
          + effort_weight * |u_t / u_max|^2              control effort
          + smoothness_weight * |(u_t - u_{t-1}) / u_max|^2     change between steps (u_0: last command)
          + progress_weight / T * (L - s(p_t) + d(p_t)) ]  distance to go, averaged over the steps

The costmap term is per metre, as the planner's is: per step it would make standing still on
cheap ground better than crossing a costly strip, and the robot would stop in front of it.
d and s (the arc length of the nearest path point; L the path's length) are computed each call
on a window around the robot that every rollout stays inside; c and l are fields on the
costmap's grid, set when a new `Costmap` object comes (cached while the same one comes again).
Unknown cells cost `unknown_cost`, outside the map counts as unknown.

Given a `CostField` instead of a `Costmap` (the closed loop does this), the tracker reads the
planner's own objective: c is the field's cost (the unknown rule and the inflation around lethal
cells included) and l its invalid cells (lethal, inscribed, outside the mission boundary, off the
map), eroded by one cell so that a point in a valid cell, where the planner's path may run,
reads l = 0; `lethal_margin_m` and `unknown_cost` are then not used: the clearance is the
field's, one for planner and tracker. As bilinear interpolation is linear, the terms are summed into a two-channel field on the window (per step: lethal, path,
progress; per metre: cost), read once per step with one `grid_sample`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from scipy.ndimage import distance_transform_edt

from arte.core.costmap import Costmap
from arte.core.errors import ConfigError, InputError
from arte.core.limits import (
    MAX_SPEED_MPS,
    check_int,
    check_memory,
    check_number,
    check_threads,
)
from arte.core.robot import RobotGeometry
from arte.core.threads import torch_threads
from arte.planning.field import CostField


@dataclass(frozen=True, slots=True)
class MPPIConfig:
    """Settings of `MPPITracker` (units: metres, seconds, radians).

    Attributes:
        samples: rollouts per command. 2000: Nav2's `batch_size`, enough that the weighted mean
            is smooth without a filter.
        horizon: steps per rollout. 56: Nav2's `time_steps`; 5.6 s, about 5.6 m at full speed.
        dt_s: step of the rollout and period of the commands. 0.1 s: the 10 Hz command rate, so
            one command consumes one step and the warm start shifts by one.
        temperature: softmax temperature lambda of the update, in cost units. 1.0: a rollout
            that costs 1 more gets e^-1 the weight (costs of sampled rollouts differ by units to
            tens here; lower chases the single best sample, higher averages everything).
        v_std_mps: noise std of the forward speed. 0.2: Nav2's `vx_std`.
        omega_std_radps: noise std of the yaw rate. 0.4: Nav2's `wz_std`.
        noise_knot_steps: the noise is drawn every this many steps and linearly interpolated
            between (1: white noise, Nav2's). 8 (0.8 s): white noise averages out over the
            horizon (a sample's mean speed differs from the nominal's by std / sqrt(56)) and its
            step-to-step jumps swamp the smoothness term; correlated noise makes samples that
            go to different places, and draws 8x fewer random numbers.
        wide_fraction: share of the samples drawn with `wide_scale` times the noise std.
            0.1: near the nominal alone MPPI stalls in front of costly ground it could drive
            around (a stopped nominal's samples never reach the side); a tenth of wide samples
            find the detour and cost the update little when they do not.
        wide_scale: noise std factor of those samples. 4.0: reaches the full speed range from
            a standstill (4 x 0.2 m/s) and a 90 degree turn within a second.
        path_weight: per step and metre^2 of distance to the path. 0.2: the path is a guide and
            the costmap the truth; 1 m off the path for 3 s (6) weighs less than 2 m driven on
            cost-1 ground (10), so the robot leaves the path for cheaper ground nearby.
        cost_weight: per metre driven and unit of costmap cost. 5.0: below the worth of a metre
            of progress early in the horizon (about progress_weight), so costly ground slows
            the robot and bends its course but never stops it.
        lethal_weight: per step on a lethal cell. 1000: larger than any sum of the other terms,
            so a rollout that touches lethal ground wins only if every rollout does.
        lethal_margin_m: lethal cells of a `Costmap` are grown by this radius. 0.35: about
            half the robot's width (0.67 m), so the body, not only its centre, keeps off them.
            Not used for a `CostField`, whose inflation is the clearance.
        effort_weight: per step on |u / u_max|^2. 0.05: a light preference for gentle
            commands that never outweighs progress.
        smoothness_weight: per step on |(u_t - u_{t-1}) / u_max|^2. 2.0: damps chatter
            between commands; sampled noise alone costs about 0.1 per step at the default stds.
        progress_weight: per metre to go (to the path, then along it to its end), averaged over
            the horizon's steps. 10.0: going 10 % slower for the whole horizon costs about 2.8,
            so the robot drives rather than waits; at the path's end it is the distance to the
            last point, a pull that stops the robot there.
        unknown_cost: cost of unobserved cells and of outside the map. 0.5: unknown ground is
            neither free nor the worst; the planner's path may cross it.
        min_speed_mps: lowest forward speed. 0.0: a skid-steer robot turns in place, and the
            costmap knows nothing behind it to reverse into.
        max_speed_mps: highest forward speed; None takes the robot's (`RobotGeometry`).
        max_yaw_rate_radps: highest |yaw rate|; None takes the robot's.
        path_field_resolution_m: cell of the distance and progress fields. 0.1 m: twice the map
            cell, bilinear error far below the path weight's scale; 15k cells at the defaults.
        threads: torch intra-op threads while the tracker computes a command (put back after
            each: building it changes nothing); None leaves torch's setting. 1: on the 2-core
            machine shared with the loop's other stages, 2 threads ran 10x slower than 1
            (BENCHMARKS.md, Tracker).
    """

    samples: int = 2000
    horizon: int = 56
    dt_s: float = 0.1
    temperature: float = 1.0
    v_std_mps: float = 0.2
    omega_std_radps: float = 0.4
    noise_knot_steps: int = 8
    wide_fraction: float = 0.1
    wide_scale: float = 4.0
    path_weight: float = 0.2
    cost_weight: float = 5.0
    lethal_weight: float = 1000.0
    lethal_margin_m: float = 0.35
    effort_weight: float = 0.05
    smoothness_weight: float = 2.0
    progress_weight: float = 10.0
    unknown_cost: float = 0.5
    min_speed_mps: float = 0.0
    max_speed_mps: float | None = None
    max_yaw_rate_radps: float | None = None
    path_field_resolution_m: float = 0.1
    threads: int | None = 1

    def __post_init__(self) -> None:
        for name in ("samples", "horizon", "noise_knot_steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"MPPIConfig.{name} must be an int >= 1, got {v!r}")
        if self.samples < 2:
            raise ConfigError(f"MPPIConfig.samples must be >= 2, got {self.samples}")
        positive = ("dt_s", "temperature", "v_std_mps", "omega_std_radps")
        for name in (*positive, "path_field_resolution_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MPPIConfig.{name} must be > 0, got {v!r}")
        non_negative = (
            "path_weight",
            "cost_weight",
            "lethal_weight",
            "lethal_margin_m",
            "effort_weight",
            "smoothness_weight",
            "progress_weight",
        )
        for name in non_negative:
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"MPPIConfig.{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.wide_fraction) and 0 <= self.wide_fraction < 1):
            raise ConfigError(
                f"MPPIConfig.wide_fraction must lie in [0, 1), got {self.wide_fraction!r}"
            )
        if not (math.isfinite(self.wide_scale) and self.wide_scale > 0):
            raise ConfigError(f"MPPIConfig.wide_scale must be > 0, got {self.wide_scale!r}")
        if not (math.isfinite(self.unknown_cost) and 0 <= self.unknown_cost <= 1):
            raise ConfigError(
                f"MPPIConfig.unknown_cost must lie in [0, 1], got {self.unknown_cost!r}"
            )
        for name in ("max_speed_mps", "max_yaw_rate_radps"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MPPIConfig.{name} must be > 0 or None, got {v!r}")
        if not math.isfinite(self.min_speed_mps):
            raise ConfigError(
                f"MPPIConfig.min_speed_mps must be finite, got {self.min_speed_mps!r}"
            )
        if self.max_speed_mps is not None and self.min_speed_mps >= self.max_speed_mps:
            raise ConfigError(
                f"MPPIConfig.min_speed_mps ({self.min_speed_mps}) must be below "
                f"max_speed_mps ({self.max_speed_mps})"
            )
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ConfigError(
                f"MPPIConfig.threads must be an int >= 1 or None, got {self.threads!r}"
            )
        self._check_bounds()

    def _check_bounds(self) -> None:
        """Limits (docs/settings.md): samples in [2, 10**6], horizon and noise_knot_steps in
        [1, 10**4], the rollout buffers (`rollout_bytes`) within 4 GiB, dt_s at most 10 s,
        stds, scales, weights and lengths at most 1e6 (lethal_margin_m, the field's
        resolution at most 100 m), speeds at most 100 m/s, threads in [1, 256]."""
        owner = "MPPIConfig"
        check_int(owner, "samples", self.samples, 2, 10**6)
        check_int(owner, "horizon", self.horizon, 1, 10**4)
        check_int(owner, "noise_knot_steps", self.noise_knot_steps, 1, 10**4)
        check_memory(
            owner,
            "samples",
            self.samples,
            self.rollout_bytes,
            f"the rollouts ({self.samples} samples x {self.horizon} steps)",
        )
        check_number(owner, "dt_s", self.dt_s, lo=0, lo_open=True, hi=10.0)
        for name in ("temperature", "v_std_mps", "omega_std_radps", "wide_scale"):
            check_number(owner, name, getattr(self, name), lo=0, lo_open=True, hi=1e6)
        for name in ("path_weight", "cost_weight", "lethal_weight", "effort_weight",
                     "smoothness_weight", "progress_weight"):  # fmt: skip
            check_number(owner, name, getattr(self, name), lo=0, hi=1e6)
        check_number(owner, "lethal_margin_m", self.lethal_margin_m, lo=0, hi=100.0)
        check_number(owner, "path_field_resolution_m", self.path_field_resolution_m, lo=0,
                     lo_open=True, hi=100.0)  # fmt: skip
        check_number(owner, "min_speed_mps", self.min_speed_mps, lo=-MAX_SPEED_MPS,
                     hi=MAX_SPEED_MPS)  # fmt: skip
        for name in ("max_speed_mps", "max_yaw_rate_radps"):
            v = getattr(self, name)
            if v is not None:
                check_number(owner, name, v, lo=0, lo_open=True, hi=MAX_SPEED_MPS)
        if self.threads is not None:
            check_threads(owner, "threads", self.threads)

    @property
    def rollout_bytes(self) -> int:
        """About the memory of one command's rollouts: per sample and step the noisy and the
        clipped command, their difference, the pose and the costs (16 float32)."""
        return int(self.samples) * (int(self.horizon) + 1) * 16 * 4


_WINDOW_MARGIN_M = 0.5  # the path window reaches this far past the farthest rollout point
_FIELD_REACH_M = 2.0  # path points this far outside the window still count as nearest (see below)


class MPPITracker:
    """MPPI tracking of a planned path on a costmap, for a skid-steer robot.

    Call `command` once per `config.dt_s` with the robot's state, the path and the latest
    costmap; it returns (v, omega) within the robot's limits. Deterministic given `seed` (and
    the thread count). Not thread-safe.

    Attributes:
        config: the settings.
        limits: ((v_min, v_max), (omega_min, omega_max)) the commands respect.
    """

    def __init__(self, config: MPPIConfig, robot: RobotGeometry, seed: int = 0) -> None:
        if not isinstance(config, MPPIConfig):
            raise ConfigError(f"config must be an MPPIConfig, got {type(config).__name__}")
        if not isinstance(robot, RobotGeometry):
            raise ConfigError(f"robot must be a RobotGeometry, got {type(robot).__name__}")
        self.config = config
        v_max = config.max_speed_mps if config.max_speed_mps is not None else robot.max_speed_mps
        w_max = (
            config.max_yaw_rate_radps
            if config.max_yaw_rate_radps is not None
            else robot.max_yaw_rate_radps
        )
        if not (math.isfinite(w_max) and w_max > 0):
            raise ConfigError(f"the yaw rate limit must be > 0, got {w_max!r}")
        if config.min_speed_mps >= v_max:
            raise ConfigError(
                f"MPPIConfig.min_speed_mps ({config.min_speed_mps}) must be below the speed "
                f"limit ({v_max})"
            )
        self.limits = ((float(config.min_speed_mps), float(v_max)), (-float(w_max), float(w_max)))
        self._seed = int(seed)
        self._gen = torch.Generator().manual_seed(self._seed)
        k, t = config.samples, config.horizon
        f32 = torch.float32
        self._lo = torch.tensor([self.limits[0][0], self.limits[1][0]], dtype=f32)[:, None]
        self._hi = torch.tensor([self.limits[0][1], self.limits[1][1]], dtype=f32)[:, None]
        std = torch.tensor([config.v_std_mps, config.omega_std_radps], dtype=f32)
        self._std = std[None, :, None].repeat(k, 1, 1)  # (K, 2, 1): the wide samples last
        n_wide = int(round(config.wide_fraction * k))
        if n_wide:
            self._std[k - n_wide :] *= config.wide_scale
        v_scale = max(abs(self.limits[0][0]), v_max)
        self._inv_scale = 1.0 / torch.tensor([v_scale, w_max], dtype=f32)[:, None]  # (2, 1)
        # Correlated noise: knots every `noise_knot_steps` steps, linear in between:
        # noise (K * 2, T) = knots (K * 2, J) @ interp (J, T). Controls are laid out (K, 2, T).
        step = config.noise_knot_steps
        j = math.ceil(t / step) + 1 if step > 1 else t
        self._knots = torch.empty((k * 2, j), dtype=f32)
        pos = torch.arange(1, t + 1, dtype=torch.float64) / step if step > 1 else None
        interp = torch.zeros((t, j), dtype=torch.float64)
        if pos is None:
            interp = torch.eye(t, dtype=torch.float64)
        else:
            left = pos.floor().long().clamp_(max=j - 2)
            frac = pos - left
            interp[torch.arange(t), left] = 1.0 - frac
            interp[torch.arange(t), left + 1] = frac
        self._interp_t = interp.T.contiguous().to(f32)  # (J, T)
        # Preallocated buffers of the hot loop.
        self._u = torch.empty((k * 2, t), dtype=f32)
        self._du = torch.empty((k, 2, t), dtype=f32)
        self._xy = torch.empty((k, t, 2), dtype=f32)
        self._yaw = torch.empty((k, t + 1), dtype=f32)
        # The window: a square of n x n cells of side 2 * half around the robot that holds every
        # rollout point; the per-step field and the progress field live on it.
        reach = v_scale * config.horizon * config.dt_s
        res = config.path_field_resolution_m
        n = math.ceil(2 * (reach + _WINDOW_MARGIN_M) / res)
        self._win_n = n
        self._win_half = n * res / 2
        offs = (torch.arange(n, dtype=f32) + 0.5) * res - self._win_half
        gy, gx = torch.meshgrid(offs, offs, indexing="ij")
        self._win_offsets = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1)  # (n*n, 2)
        self._win_offsets_np = self._win_offsets.numpy().astype(np.float64)
        self._ext_pad = math.ceil(_FIELD_REACH_M / res)
        self._inflate = config.lethal_margin_m > 0
        self._map_source: Costmap | CostField | None = None
        self._map_field = torch.zeros((1, 1, 1, 1), dtype=f32)
        self._map_affine = (1.0, 0.0, 1.0, 0.0)
        self.reset()

    # -- public -----------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the nominal controls and the last command; restart the noise from the seed."""
        self._gen.manual_seed(self._seed)
        self._nominal = torch.zeros((2, self.config.horizon), dtype=torch.float32)
        self._nominal.clamp_(self._lo, self._hi)
        self._last_u = self._nominal[:, :1].clone()  # (2, 1)
        self._rollout: npt.NDArray[np.float32] | None = None

    @property
    def last_rollout(self) -> npt.NDArray[np.float32] | None:
        """(horizon + 1, 3) float32 (x, y, yaw) of the optimal nominal rollout of the last
        command, from the state it was given; None before the first command."""
        return None if self._rollout is None else self._rollout.copy()

    @property
    def nominal_controls(self) -> npt.NDArray[np.float32]:
        """(horizon, 2) float32 (v, omega) the next command starts from (already shifted)."""
        return self._nominal.T.numpy().copy()

    def command(
        self, state: npt.ArrayLike, path: npt.ArrayLike, costmap: Costmap | CostField
    ) -> tuple[float, float]:
        """One MPPI iteration: the (v m/s, omega rad/s) to apply for the next `dt_s`.

        Args:
            state: (x, y, yaw) of the robot in the costmap's frame (metres, radians); (x, y)
                must lie on the costmap.
            path: (N, 2) polyline to follow, N >= 2, in the same frame (the planner's path,
                from near the robot to the goal).
            costmap: the latest costmap, or the planner's `CostField` of it (the module
                docstring); the same object again reuses its tensor.
        """
        if not isinstance(costmap, Costmap | CostField):
            raise InputError(
                f"costmap must be a Costmap or a CostField, got {type(costmap).__name__}"
            )
        x0, y0, yaw0 = self._check_state(state, costmap)
        pts = self._check_path(path)
        # the one thread policy (`arte.core.threads`): its count only while it computes, put
        # back after, never set for the process as a side effect of building the tracker
        with torch_threads(self.config.threads), torch.inference_mode():
            if costmap is not self._map_source:
                self._set_costmap(costmap)
            field, affine = self._window_field(pts, x0, y0)
            u = self._sample()
            xy, _ = self._rollout_xy(u, x0, y0, yaw0)
            costs = self._costs(u, xy, field, affine)
            weights = torch.softmax(costs * (-1.0 / self.config.temperature), dim=0)
            nominal = (weights @ u.reshape(u.shape[0], -1)).reshape(2, -1)
            self._finish(nominal, x0, y0, yaw0)
        v, w = self._last_u[:, 0].tolist()
        return float(v), float(w)

    # -- validation ---------------------------------------------------------------------------

    @staticmethod
    def _check_state(
        state: npt.ArrayLike, costmap: Costmap | CostField
    ) -> tuple[float, float, float]:
        try:
            s = np.asarray(state, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as e:
            raise InputError(f"state must be three numbers (x, y, yaw), got {state!r}") from e
        if s.shape != (3,):
            raise InputError(f"state must be (x, y, yaw), got {s.shape[0]} values")
        if not np.isfinite(s).all():
            raise InputError(f"state must be finite, got (x, y, yaw) = {tuple(s.tolist())}")
        spec = costmap.spec
        w, h = spec.size_m
        ox, oy = spec.origin_xy
        if not (ox <= s[0] < ox + w and oy <= s[1] < oy + h):
            raise InputError(
                f"state (x, y) = ({s[0]:.3f}, {s[1]:.3f}) lies outside the costmap "
                f"[{ox:.3f}, {ox + w:.3f}) x [{oy:.3f}, {oy + h:.3f})"
            )
        return float(s[0]), float(s[1]), float(s[2])

    @staticmethod
    def _check_path(path: npt.ArrayLike) -> npt.NDArray[np.float64]:
        try:
            p = np.asarray(path, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InputError(f"path must be an (N, 2) array of numbers, got {path!r}") from e
        if p.ndim != 2 or p.shape[1] != 2:
            raise InputError(f"path must have shape (N, 2), got {p.shape}")
        if p.shape[0] < 2:
            raise InputError(f"path must have at least 2 points, got {p.shape[0]}")
        if not np.isfinite(p).all():
            raise InputError(
                f"path must be finite, got {int((~np.isfinite(p)).any(axis=1).sum())} "
                "non-finite points"
            )
        return p

    # -- the fields -----------------------------------------------------------------------

    def _set_costmap(self, costmap: Costmap | CostField) -> None:
        """(1, 2, H + 2, W + 2) field: lethal_weight * lethal and cost_weight * cost, with a
        one-cell border that border padding repeats. A `Costmap`: lethal grown by the margin,
        unknown cells and the border at `unknown_cost`. A `CostField`: its invalid cells eroded
        by one cell (the border invalid), its cost (1 on invalid cells)."""
        cfg = self.config
        spec = costmap.spec
        h0, w0 = spec.shape
        field = np.zeros((2, h0 + 2, w0 + 2), np.float32)
        if isinstance(costmap, CostField):
            invalid = np.ones((h0 + 2, w0 + 2), np.bool_)
            invalid[1:-1, 1:-1] = ~np.isfinite(costmap.cost)
            core = invalid.copy()  # invalid with all 8 neighbours invalid
            core[1:-1, 1:-1] = invalid[1:-1, 1:-1]
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    core[1:-1, 1:-1] &= invalid[1 + dr : h0 + 1 + dr, 1 + dc : w0 + 1 + dc]
            field[0] = np.float32(cfg.lethal_weight) * core
            field[1] = np.float32(cfg.cost_weight)
            field[1, 1:-1, 1:-1] = cfg.cost_weight * np.where(
                invalid[1:-1, 1:-1], 1.0, costmap.cost
            ).astype(np.float32)
        else:
            cost = np.where(costmap.unknown, np.float32(cfg.unknown_cost), costmap.cost)
            lethal = costmap.lethal
            if self._inflate and lethal.any():
                dist = distance_transform_edt(~lethal) * spec.resolution_m
                lethal = dist <= cfg.lethal_margin_m + 1e-6
            field[0, 1:-1, 1:-1] = np.float32(cfg.lethal_weight) * lethal
            field[1] = np.float32(cfg.cost_weight * cfg.unknown_cost)
            field[1, 1:-1, 1:-1] = cfg.cost_weight * cost.astype(np.float32)
        self._map_field = torch.from_numpy(field)[None]
        h, w = field.shape[1:]
        res = spec.resolution_m
        ox, oy = spec.origin_xy[0] - res, spec.origin_xy[1] - res
        # normalised = world * a + b (align_corners=False: -1 and 1 are the outer cell edges)
        ax, ay = 2.0 / (w * res), 2.0 / (h * res)
        self._map_affine = (ax, -1.0 - ox * ax, ay, -1.0 - oy * ay)
        self._map_source = costmap

    def _window_field(
        self, path: npt.NDArray[np.float64], x0: float, y0: float
    ) -> tuple[torch.Tensor, tuple[float, float, float, float]]:
        """The field (1, 2, n, n) on the window around (x0, y0) and its affine to normalised
        coordinates: per step the lethal field plus path_weight * d^2 plus progress_weight / T
        * (L - s + d), s the arc length of the nearest path point; per metre the cost field."""
        cfg = self.config
        rel = path - np.array([x0, y0])
        seg = np.diff(rel, axis=0)
        seg_len = np.sqrt((seg * seg).sum(axis=1))
        length = float(seg_len.sum())
        # Dense samples of the path, at most `res / 2` apart, with their arc lengths.
        res = cfg.path_field_resolution_m
        per = np.maximum(np.ceil(seg_len / (0.5 * res)).astype(np.int64), 1)
        seg_of = np.repeat(np.arange(seg.shape[0]), per)
        frac = (np.arange(seg_of.size) - np.repeat(np.cumsum(per) - per, per)) / per[seg_of]
        dense = np.concatenate([rel[seg_of] + frac[:, None] * seg[seg_of], rel[-1:]])
        arc = np.concatenate(
            [(np.cumsum(seg_len) - seg_len)[seg_of] + frac * seg_len[seg_of], [length]]
        )
        # The nearest sample of each window cell: an exact Euclidean distance transform (with
        # indices) of the sample cells on the window grown by `_FIELD_REACH_M`, then the exact
        # distance to that sample. Exact to within a cell where the path is within the reach
        # of the window's edge; farther, where the cost is flat anyway, it may overestimate.
        g, n = self._ext_pad, self._win_n
        ne = n + 2 * g
        origin = -self._win_half - g * res
        cr = np.floor((dense - origin) / res).astype(np.int64)
        inside = ((cr >= 0) & (cr < ne)).all(axis=1)
        if inside.any():
            idx = np.flatnonzero(inside)
            owner = np.full((ne, ne), -1, np.int64)
            owner[cr[idx, 1], cr[idx, 0]] = idx
            near = distance_transform_edt(owner < 0, return_distances=False, return_indices=True)
            rows = near[0, g : g + n, g : g + n].reshape(-1)
            cols = near[1, g : g + n, g : g + n].reshape(-1)
            nearest = owner[rows, cols]
        else:  # the path is far from the robot: every cell looks at the sample nearest it
            nearest = np.full(n * n, int(np.argmin((dense * dense).sum(axis=1))), np.int64)
        diff = self._win_offsets_np - dense[nearest]
        d2_best = torch.from_numpy((diff * diff).sum(axis=1).astype(np.float32))
        s_best = torch.from_numpy(arc[nearest].astype(np.float32))
        centres = (self._win_offsets + torch.tensor([x0, y0], dtype=torch.float32)).reshape(n, n, 2)
        field = _sample_field(self._map_field, centres, self._map_affine)  # (2, n, n)
        to_go = s_best.neg_().add_(length).add_(d2_best.sqrt())  # (L - s) + d
        d2_best.mul_(cfg.path_weight).add_(to_go, alpha=cfg.progress_weight / cfg.horizon)
        field[0] += d2_best.reshape(n, n)
        ax = 1.0 / self._win_half
        affine = (ax, -x0 * ax, ax, -y0 * ax)
        return field[None], affine

    # -- the hot loop -----------------------------------------------------------------------

    def _sample(self) -> torch.Tensor:
        """(K, 2, T) clipped controls (v, omega): the nominal plus correlated noise; sample 0
        is the nominal."""
        knots = torch.randn(self._knots.shape, generator=self._gen, out=self._knots)
        k = knots.shape[0] // 2
        knots.view(k, 2, -1).mul_(self._std)
        knots[:2].zero_()
        u = torch.mm(knots, self._interp_t, out=self._u).view(k, 2, -1)
        u += self._nominal
        return u.clamp_(self._lo, self._hi)

    def _rollout_xy(
        self, u: torch.Tensor, x0: float, y0: float, yaw0: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Positions (K, T, 2) after each step and headings (K, T + 1) before each, by Euler
        steps of the unicycle: x += v cos(yaw) dt, y += v sin(yaw) dt, yaw += omega dt."""
        dt = self.config.dt_s
        k, _, t = u.shape
        full = k == self._xy.shape[0]
        yaw = self._yaw if full else torch.empty((k, t + 1), dtype=u.dtype)
        xy = self._xy if full else torch.empty((k, t, 2), dtype=u.dtype)
        yaw[:, 0] = yaw0
        torch.cumsum(u[:, 1], dim=1, out=yaw[:, 1:])
        yaw[:, 1:].mul_(dt).add_(yaw0)
        vdt = u[:, 0] * dt
        heading = yaw[:, :-1]
        torch.cumsum(vdt * torch.cos(heading), dim=1, out=xy[..., 0])
        torch.cumsum(vdt.mul_(torch.sin(heading)), dim=1, out=xy[..., 1])
        xy[..., 0].add_(x0)
        xy[..., 1].add_(y0)
        return xy, yaw

    def _costs(
        self,
        u: torch.Tensor,
        xy: torch.Tensor,
        field: torch.Tensor,
        affine: tuple[float, float, float, float],
    ) -> torch.Tensor:
        """(K,) total cost of each rollout (the module docstring's sum)."""
        cfg = self.config
        per = _sample_field(field, xy, affine)  # (2, K, T)
        total = per[0].sum(dim=1)
        total += (per[1] * u[:, 0].abs()).sum(dim=1) * cfg.dt_s
        un = u * self._inv_scale
        du = self._du if self._du.shape == u.shape else torch.empty_like(u)
        torch.sub(un[:, :, :1], self._last_u * self._inv_scale, out=du[:, :, :1])
        torch.sub(un[:, :, 1:], un[:, :, :-1], out=du[:, :, 1:])
        total += cfg.effort_weight * un.mul_(un).sum(dim=(1, 2))
        total += cfg.smoothness_weight * du.mul_(du).sum(dim=(1, 2))
        return total

    def _finish(self, nominal: torch.Tensor, x0: float, y0: float, yaw0: float) -> None:
        """Keep the optimal rollout, the command, and the shifted nominal (the warm start)."""
        nominal.clamp_(self._lo, self._hi)
        xy, yaw = self._rollout_xy(nominal[None], x0, y0, yaw0)
        rollout = np.empty((nominal.shape[1] + 1, 3), np.float32)
        rollout[0] = (x0, y0, yaw0)
        rollout[1:, :2] = xy[0].numpy()
        rollout[:, 2] = yaw[0].numpy()
        self._rollout = rollout
        self._last_u = nominal[:, :1].clone()
        shifted = torch.empty_like(nominal)
        shifted[:, :-1] = nominal[:, 1:]
        shifted[:, -1] = nominal[:, -1]
        self._nominal = shifted


def _sample_field(
    field: torch.Tensor, xy: torch.Tensor, affine: tuple[float, float, float, float]
) -> torch.Tensor:
    """Bilinear values (C, K, T) of a (1, C, H, W) field at world points xy (K, T, 2);
    `affine` = (ax, bx, ay, by) maps world to grid_sample's normalised coordinates."""
    ax, bx, ay, by = affine
    grid = torch.empty_like(xy)
    torch.mul(xy[..., 0], ax, out=grid[..., 0]).add_(bx)
    torch.mul(xy[..., 1], ay, out=grid[..., 1]).add_(by)
    out = F.grid_sample(
        field, grid[None], mode="bilinear", padding_mode="border", align_corners=False
    )
    return out[0]
