"""The tyre model's inner loop, compiled with numba (it runs before every physics step)."""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def tyre_wrench(
    geoms: np.ndarray,
    efc_address: np.ndarray,
    efc_force: np.ndarray,
    pos: np.ndarray,
    frame: np.ndarray,
    cvel: np.ndarray,
    subtree_com: np.ndarray,
    xipos: np.ndarray,
    forward: np.ndarray,
    wheel_of: np.ndarray,
    mu_of: np.ndarray,
    wheel_bodies: np.ndarray,
    root_of: np.ndarray,
    lateral_ratio: float,
    slip_speed: float,
    out: np.ndarray,
) -> None:
    """Regularised Coulomb tyre forces of every wheel contact, summed per wheel.

    Inputs are MuJoCo's contact arrays (geoms (nc, 2), efc_address (nc,), pos (nc, 3),
    frame (nc, 9)), efc_force, body arrays cvel, subtree_com, xipos, the base's forward axis
    (3,), lookup tables geom -> wheel index (-1: none) and geom -> friction (0: not ground), the
    wheel body ids (4,) and body -> root body. Writes `out` (4, 6): force and torque about each
    wheel's centre of mass, world frame (MuJoCo's xfrc_applied layout).
    """
    out[:] = 0.0
    eps2 = slip_speed * slip_speed
    for i in range(geoms.shape[0]):
        g1, g2 = geoms[i, 0], geoms[i, 1]
        w = wheel_of[g1]
        other = g2
        if w < 0:
            w = wheel_of[g2]
            other = g1
        if w < 0:
            continue
        mu = mu_of[other]
        if mu <= 0.0:
            continue
        fn = efc_force[efc_address[i]]
        if fn <= 0.0:
            continue
        nx, ny, nz = frame[i, 0], frame[i, 1], frame[i, 2]
        if nz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        body = wheel_bodies[w]
        root = root_of[body]
        rx = pos[i, 0] - subtree_com[root, 0]
        ry = pos[i, 1] - subtree_com[root, 1]
        rz = pos[i, 2] - subtree_com[root, 2]
        wx, wy, wz = cvel[body, 0], cvel[body, 1], cvel[body, 2]
        vx = cvel[body, 3] + wy * rz - wz * ry
        vy = cvel[body, 4] + wz * rx - wx * rz
        vz = cvel[body, 5] + wx * ry - wy * rx
        vn = vx * nx + vy * ny + vz * nz
        sx, sy, sz = vx - vn * nx, vy - vn * ny, vz - vn * nz
        fd = forward[0] * nx + forward[1] * ny + forward[2] * nz
        fx, fy, fz = forward[0] - fd * nx, forward[1] - fd * ny, forward[2] - fd * nz
        fl = math.sqrt(fx * fx + fy * fy + fz * fz) + 1e-12
        fx, fy, fz = fx / fl, fy / fl, fz / fl
        lx, ly, lz = ny * fz - nz * fy, nz * fx - nx * fz, nx * fy - ny * fx
        s_f = sx * fx + sy * fy + sz * fz
        s_l = sx * lx + sy * ly + sz * lz
        limit = mu * fn
        f_f = -limit * s_f / math.sqrt(s_f * s_f + eps2)
        f_l = -lateral_ratio * limit * s_l / math.sqrt(s_l * s_l + eps2)
        mag = math.sqrt(f_f * f_f + f_l * f_l)
        if mag > limit:
            f_f *= limit / mag
            f_l *= limit / mag
        px, py, pz = f_f * fx + f_l * lx, f_f * fy + f_l * ly, f_f * fz + f_l * lz
        ax = pos[i, 0] - xipos[body, 0]
        ay = pos[i, 1] - xipos[body, 1]
        az = pos[i, 2] - xipos[body, 2]
        out[w, 0] += px
        out[w, 1] += py
        out[w, 2] += pz
        out[w, 3] += ay * pz - az * py
        out[w, 4] += az * px - ax * pz
        out[w, 5] += ax * py - ay * px


@numba.njit(cache=True)
def vegetation_engagement(
    pts: np.ndarray,
    kind_grid: np.ndarray,
    ground_grid: np.ndarray,
    canopy_grid: np.ndarray,
    half_w: float,
    half_h: float,
    res: float,
    drag_of: np.ndarray,
    vib_of: np.ndarray,
    col_width: float,
    chassis_height: float,
    clearance: float,
) -> tuple[float, float, float]:
    """Drag and vibration coefficients of the chassis footprint inside vegetation.

    `pts` (K, 3): world points on the chassis bottom; grids (rows, cols) of vegetation kind
    (-1: none), visible ground height and canopy height. For each point the engaged height is
    the canopy inside the chassis' vertical extent plus half the canopy under the chassis (stems
    against wheels and belly); area = engaged height * col_width. Returns (sum of drag * area,
    sum of vibration * area, engaged area), each divided by 3 (3 columns across the width).
    """
    rows, cols = kind_grid.shape
    drag = 0.0
    vib = 0.0
    area_sum = 0.0
    for i in range(pts.shape[0]):
        c = int(round((pts[i, 0] + half_w) / res))
        r = int(round((pts[i, 1] + half_h) / res))
        c = min(max(c, 0), cols - 1)
        r = min(max(r, 0), rows - 1)
        k = kind_grid[r, c]
        if k < 0:
            continue
        canopy = canopy_grid[r, c]
        top = ground_grid[r, c] + canopy
        bottom = pts[i, 2]
        inside = min(top, bottom + chassis_height) - bottom
        if inside < 0.0:
            inside = 0.0
        under = 0.5 * min(canopy, clearance)
        area = col_width * (inside + under)
        drag += drag_of[k] * area
        vib += vib_of[k] * area
        area_sum += area
    return drag / 3.0, vib / 3.0, area_sum / 3.0
