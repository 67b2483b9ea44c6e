"""Soak: drive the loop for a long simulated time and watch memory and throughput.

`soak(env, minutes)` roams the online condition with ARTE learning (ERU by default), turning at
the tour's end and starting a new episode when one ends (stuck, flipped: the clock and the
odometry restart, which ARTE takes as one counted reset), and every `every_s` simulated
seconds records the process's resident memory (RSS), the samples and learning steps so far,
samples per simulated second over the last interval, the time resets and the cycle's p95. The
drive keeps no per-cycle log, so what grows is ARTE's.

The growth figure is the slope of a least-squares line through RSS against simulated hours
after `warmup_min` (the bounded buffers fill first: memory, recent samples, step and timing
rings, torch's allocator; 20 minutes by default, as a shorter warm-up cannot tell filling from
growth), with a 95 % interval from the fit's standard error (Student's t). The rows are not
independent (RSS moves in steps), so the interval is a lower bound on the uncertainty. The
verdict compares the slope with `max_growth_mb_per_h`; the report also says whether the
interval's upper end is within the bound.

With `out`, soak.json and soak.md are rewritten (atomically) after every row, with the fit so
far, so a run that is killed still leaves its table; soak.png is drawn at the end.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import resource
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_json, atomic_write_text
from arte.core.world import World
from arte.pipeline.arte import Arte, configure_threads
from arte.pipeline.config import ArteConfig
from arte.pipeline.methods import method as method_of
from arte.runners.samples import cached_offline_model
from arte.runners.tour import ROAM_GOAL_RADIUS_M, drive, roam_path, robot_geometry


def rss_mb() -> float:
    """Resident memory of this process now, MiB (Linux /proc; elsewhere the peak)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
            "fordblks", "keepcost",
        )
    ]  # fmt: skip


def _libc() -> Any:
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        lib.mallinfo2.restype = _MallInfo2
        return lib
    except (OSError, AttributeError):  # not glibc >= 2.33
        return None


_LIBC = _libc()


def heap_mb() -> tuple[float, float]:
    """(in use, held free) MiB of the C heap (glibc's mallinfo2; NaN elsewhere).

    The native allocations of the loop go through it: numpy's and torch's CPU buffers and
    MuJoCo's. Python's small objects live in its own mmap-ed arenas, outside it (their count is
    `sys.getallocatedblocks()`), and so do the shared libraries' pages. In-use that stays flat
    while RSS steps up is not a native leak.
    """
    if _LIBC is None:
        return float("nan"), float("nan")
    m = _LIBC.mallinfo2()
    return (m.uordblks + m.hblkhd) / 2**20, m.fordblks / 2**20


@dataclass(frozen=True, slots=True)
class SoakRow:
    """One report of the soak."""

    sim_min: float
    wall_s: float
    rss_mb: float
    heap_in_use_mb: float  # C heap in use (mallinfo2): live numpy, torch, MuJoCo buffers
    heap_free_mb: float  # C heap freed but kept by the allocator
    py_blocks: int  # live Python memory blocks (sys.getallocatedblocks)
    samples: int
    steps: int
    samples_per_s: float  # over the last interval, per simulated second
    resets: int
    episodes: int
    cycle_p95_ms: float


@dataclass(slots=True)
class SoakResult:
    """Rows, the growth after warm-up and the run's settings."""

    env: str
    method: str
    minutes: float
    warmup_min: float
    max_growth_mb_per_h: float = 1.0  # the bound of the verdict
    rows: list[SoakRow] = field(default_factory=list)
    growth_mb_per_h: float = float("nan")
    growth_ci95_mb_per_h: tuple[float, float] = (float("nan"), float("nan"))
    passed: bool | None = None  # growth <= bound; None before two rows after warm-up
    complete: bool = False  # False while running (or when the run was killed)
    heap_growth_mb_per_h: float = float("nan")  # the same slope for the heap in use
    samples_per_s_after_warmup: tuple[float, float] = (float("nan"), float("nan"))  # mean, std
    command: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["rows"] = [asdict(r) for r in self.rows]
        return d


def growth_per_hour(rows: list[SoakRow], warmup_min: float, what: str = "rss_mb") -> float:
    """Least-squares slope of RSS (or another MiB field of the rows: `what`) against simulated
    hours over the rows after warm-up."""
    pts = [(r.sim_min / 60.0, getattr(r, what)) for r in rows if r.sim_min >= warmup_min]
    if len(pts) < 2:
        return float("nan")
    h, m = np.array(pts).T
    return float(np.polyfit(h, m, 1)[0])


_T975_SMALL = (12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912)  # 1-6 d.o.f.


def t975(dof: int) -> float:
    """Student's t quantile at 97.5 % for `dof` >= 1 degrees of freedom, without scipy (the
    soak measures its own process: a scipy import mid-run is 40 MiB of RSS, and its code pages
    fault in row after row). Exact to 6 digits for 1-6, then the Cornish-Fisher expansion in
    1/dof of Abramowitz & Stegun 26.7.5 (error < 1e-4 from 7 on)."""
    if dof < 1:
        raise InputError(f"need dof >= 1, got {dof}")
    if dof <= len(_T975_SMALL):
        return _T975_SMALL[dof - 1]
    z, v = 1.959963984540054, float(dof)
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160
    return z + g1 / v + g2 / v**2 + g3 / v**3 + g4 / v**4


def growth_fit(
    rows: list[SoakRow], warmup_min: float, what: str = "rss_mb"
) -> tuple[float, float, float]:
    """(slope, low, high): `growth_per_hour` with its 95 % interval from the least-squares fit's
    standard error and Student's t with n - 2 degrees of freedom (NaN for the interval with
    fewer than three rows after warm-up, and for all three with fewer than two)."""
    pts = [(r.sim_min / 60.0, getattr(r, what)) for r in rows if r.sim_min >= warmup_min]
    if len(pts) < 2:
        return float("nan"), float("nan"), float("nan")
    h, m = np.array(pts, dtype=float).T
    slope, icpt = np.polyfit(h, m, 1)
    n = len(pts)
    if n < 3:
        return float(slope), float("nan"), float("nan")
    resid = m - (slope * h + icpt)
    sxx = float(np.sum((h - h.mean()) ** 2))
    se = float(np.sqrt(np.sum(resid**2) / (n - 2) / sxx)) if sxx > 0 else float("nan")
    half = t975(n - 2) * se
    return float(slope), float(slope - half), float(slope + half)


def update_fit(result: SoakResult) -> SoakResult:
    """Fill `result`'s growth figures, interval, verdict and rate from its rows (in place)."""
    slope, lo, hi = growth_fit(result.rows, result.warmup_min)
    result.growth_mb_per_h = slope
    result.growth_ci95_mb_per_h = (lo, hi)
    result.passed = None if np.isnan(slope) else bool(slope <= result.max_growth_mb_per_h)
    result.heap_growth_mb_per_h = growth_per_hour(result.rows, result.warmup_min, "heap_in_use_mb")
    after = [r.samples_per_s for r in result.rows if r.sim_min > result.warmup_min]
    if after:
        result.samples_per_s_after_warmup = (float(np.mean(after)), float(np.std(after)))
    return result


def soak(
    env: str = "env2",
    minutes: float = 60.0,
    method: str = "eru",
    seed: int = 0,
    every_s: float = 60.0,
    warmup_min: float = 20.0,
    offline_samples: int = 500,
    cache_dir: str | Path = "runs/cache",
    progress: Callable[[SoakRow], None] | None = None,
    max_growth_mb_per_h: float = 1.0,
    out: str | os.PathLike[str] | None = None,
    command: str = "",
) -> SoakResult:
    """Drive `minutes` of simulated time (see the module docstring); with `out`, rewrite the
    tables there after every row (`write_soak_tables`)."""
    from arte.sim import make_world  # the simulator (MuJoCo): only to build a world

    if not minutes > 0 or not every_s > 0:
        raise InputError(f"need minutes > 0 and every_s > 0, got {minutes}, {every_s}")
    if not warmup_min >= 0 or not max_growth_mb_per_h >= 0:
        raise InputError(
            f"need warmup_min >= 0 and max_growth_mb_per_h >= 0, got {warmup_min}, "
            f"{max_growth_mb_per_h}"
        )
    world: World = make_world(env, "online", seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    geo = robot_geometry(world)
    base = ArteConfig(method=method, seed=seed)
    cfg = replace(base, robot=geo)
    configure_threads(cfg)
    off = None
    if method_of(method).needs_offline:
        off = cached_offline_model(env, seed, cfg, offline_samples, cache_dir)
    arte = Arte(cfg, off)
    result = SoakResult(env, method, minutes, warmup_min, max_growth_mb_per_h, command=command)
    path = roam_path(world)
    total_s = minutes * 60.0
    elapsed_before = 0.0  # simulated time of the episodes that ended
    episodes = 1
    t0 = time.perf_counter()
    last_samples, last_sim = 0, 0.0
    next_report = every_s
    while True:
        sim_now = elapsed_before + world.time_s
        if sim_now >= total_s - 1e-9:
            break
        horizon = min(next_report, total_s) - elapsed_before
        log = drive(world, arte, path, max_time_s=horizon, max_samples=None, record=False)
        sim_now = elapsed_before + world.time_s
        if log.reason == "path_end":
            path = list(reversed(path))
        elif log.reason not in ("time", None):
            elapsed_before += world.time_s
            world.reset()
            episodes += 1
        if sim_now >= next_report - 1e-6 or sim_now >= total_s - 1e-6:
            dt = sim_now - last_sim
            in_use, free = heap_mb()
            row = SoakRow(
                sim_min=round(sim_now / 60.0, 3),
                wall_s=round(time.perf_counter() - t0, 1),
                rss_mb=round(rss_mb(), 2),
                heap_in_use_mb=round(in_use, 3),
                heap_free_mb=round(free, 3),
                py_blocks=sys.getallocatedblocks(),
                samples=arte.samples_seen,
                steps=arte.step_count,
                samples_per_s=round((arte.samples_seen - last_samples) / dt, 3) if dt > 0 else 0.0,
                resets=sum(arte.time_resets.values()),
                episodes=episodes,
                cycle_p95_ms=round(arte.stage_percentiles(95.0).get("cycle", float("nan")), 2),
            )
            result.rows.append(row)
            last_samples, last_sim = arte.samples_seen, sim_now
            next_report += every_s
            update_fit(result)
            if out is not None:
                write_soak_tables(result, out)
            if progress is not None:
                progress(row)
    arte.close()
    result.complete = True
    update_fit(result)
    if out is not None:
        write_soak_tables(result, out)
    return result


def verdict_line(result: SoakResult) -> str:
    """The pass/fail sentence of the report: the slope, its interval and the bound."""
    bound = result.max_growth_mb_per_h
    lo, hi = result.growth_ci95_mb_per_h
    if result.passed is None:
        return (
            f"Verdict: none yet (fewer than two rows after the {result.warmup_min:g} min "
            f"warm-up); bound {bound:g} MiB per simulated hour."
        )
    word = "PASS" if result.passed else "FAIL"
    within = "within" if hi <= bound else "not within"
    return (
        f"Verdict: **{word}**: {result.growth_mb_per_h:+.2f} MiB/h "
        f"{'<=' if result.passed else '>'} the bound {bound:g} MiB/h (95 % interval "
        f"[{lo:+.2f}, {hi:+.2f}] MiB/h; its upper end is {within} the bound)."
    )


def write_soak_tables(result: SoakResult, out: str | os.PathLike[str]) -> dict[str, Path]:
    """soak.json and soak.md, each written atomically (called after every row of a run)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    paths = {"json": d / "soak.json", "md": d / "soak.md"}
    # the fit is NaN until two rows after warm-up (and the heap where mallinfo2 is missing)
    atomic_write_json(paths["json"], result.to_dict(), nan_as_null=True)
    mean, std = result.samples_per_s_after_warmup
    lo, hi = result.growth_ci95_mb_per_h
    done = result.rows[-1].sim_min if result.rows else 0.0
    lines = [
        f"# Soak: {result.env}, {result.method}, {result.minutes:g} simulated minutes",
        "",
        *(
            []
            if result.complete
            else [
                f"**Partial**: {done:g} of {result.minutes:g} simulated minutes so far (the run "
                "is going on, or was stopped).",
                "",
            ]
        ),
        f"RSS growth after {result.warmup_min:g} min warm-up: **{result.growth_mb_per_h:+.2f} MiB "
        f"per simulated hour** (least squares; 95 % interval [{lo:+.2f}, {hi:+.2f}] from its "
        f"standard error); C heap in use {result.heap_growth_mb_per_h:+.2f} "
        f"MiB/h; samples/s after warm-up {mean:.2f} ± {std:.2f}.",
        "",
        verdict_line(result),
        "",
        "| sim min | wall s | RSS MiB | heap in use MiB | heap free MiB | Python blocks | samples "
        "| steps | samples/s | resets | episodes | cycle p95 ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *(
            f"| {r.sim_min:g} | {r.wall_s:g} | {r.rss_mb:.1f} | {r.heap_in_use_mb:.2f} | "
            f"{r.heap_free_mb:.2f} | {r.py_blocks} | {r.samples} | {r.steps} | "
            f"{r.samples_per_s:.2f} | {r.resets} | {r.episodes} | {r.cycle_p95_ms:.1f} |"
            for r in result.rows
        ),
        "",
        f"Command: `{result.command}`" if result.command else "",
    ]
    atomic_write_text(paths["md"], "\n".join(lines) + "\n")
    return paths


def write_soak(result: SoakResult, out: str | os.PathLike[str]) -> dict[str, Path]:
    """soak.json, soak.md and soak.png (RSS and samples/s against simulated minutes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: dict[str, Path] = dict(write_soak_tables(result, out))
    paths["png"] = Path(out) / "soak.png"
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.6))
    x = [r.sim_min for r in result.rows]
    a1.plot(x, [r.rss_mb for r in result.rows], "o-", label="RSS")
    a1.plot(x, [r.heap_in_use_mb for r in result.rows], "s-", label="C heap in use")
    a1.axvline(result.warmup_min, color="0.6", ls="--", label="end of warm-up")
    a1.set(xlabel="simulated minutes", ylabel="MiB", title="memory")
    a1.legend()
    a2.plot(x, [r.samples_per_s for r in result.rows], "o-")
    a2.set(xlabel="simulated minutes", ylabel="samples per simulated s", title="throughput")
    a2.set_ylim(bottom=0)
    fig.suptitle(f"arte soak: {result.env}, {result.method}")
    fig.tight_layout()
    fig.savefig(paths["png"], dpi=110)
    plt.close(fig)
    return paths
