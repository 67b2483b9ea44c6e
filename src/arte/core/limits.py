"""Bounds shared by the config dataclasses, and the checks that apply them.

Every setting that sizes something (a map, a buffer, a thread pool, a queue) has an upper
bound, and a setting that sizes an allocation has its memory estimated before anything is
allocated: a typo (`size_m: 1.0e+6`, metres for millimetres) is one ConfigError naming the
field, the value and the figure, not a MemoryError deep in numpy. The bounds are far above
anything ARTE runs with (docs/settings.md lists them); they catch mistakes, they do not tune.

Every check raises ConfigError with `Owner.field=value` in its message and accepts ints and
floats alike for a float field (never bools: `True` is not a length).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

from arte.core.errors import ConfigError, short_repr

MAX_THREADS = 256
"""Most threads (torch, numba) a setting may ask for: far above any machine ARTE runs on."""

MAX_SEED = 2**63 - 1
"""Seeds lie in [0, 2**63 - 1]: what numpy's generators and `torch.manual_seed` both take."""

MAX_MEMORY_BYTES = 4 * 2**30
"""Most memory one map or buffer sized by a setting may need (4 GiB): the grid map's layers,
the replay memory, the costmap's dense pass, the global map, MPPI's rollouts."""

MAX_LENGTH_M = 10_000.0
"""Longest length a map-scale setting may name (10 km): beyond it a value is a unit slip."""

MAX_ROBOT_M = 20.0
"""Largest robot dimension or sensor offset (20 m): ARTE's robots are ground robots."""

MAX_SPEED_MPS = 100.0
"""Highest speed a setting may name (m/s)."""

MAX_DURATION_S = 86_400.0
"""Longest period or timeout a setting may name (one day)."""

MAX_RATE_HZ = 100_000.0
"""Highest sensor or control rate (Hz)."""


def format_bytes(n: float) -> str:
    """`n` bytes as a short figure in binary units ("1.2 TiB", "512 MiB", "64 B")."""
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    if n >= 2**10:
        return f"{n / 2**10:.3g} KiB"
    return f"{int(n)} B"


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_number(
    owner: str,
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    inf_ok: bool = False,
    unit: str = "",
) -> float:
    """`value` as a float if it is a real number in the range; ConfigError naming it otherwise.

    `lo` is inclusive unless `lo_open`; `hi` is inclusive. NaN is always refused, infinity
    unless `inf_ok` (then +inf passes any `hi`)."""
    where = f"{owner}.{name}={short_repr(value)}"
    if not _is_number(value):
        raise ConfigError(f"{where}: expected a number")
    v = float(value)
    if math.isnan(v):
        raise ConfigError(f"{where}: NaN is not a setting")
    if math.isinf(v) and not (inf_ok and v > 0):
        raise ConfigError(f"{where}: must be finite")
    u = f" {unit}" if unit else ""
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"{where}: must be {'>' if lo_open else '>='} {lo:g}{u}")
    if hi is not None and v > hi and not (inf_ok and math.isinf(v)):
        raise ConfigError(f"{where}: must be <= {hi:g}{u}")
    return v


def check_int(owner: str, name: str, value: Any, lo: int, hi: int) -> int:
    """`value` if it is an integer in [lo, hi]; ConfigError naming it otherwise."""
    where = f"{owner}.{name}={short_repr(value)}"
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise ConfigError(f"{where}: expected an integer in [{lo}, {hi}]")
    if not lo <= int(value) <= hi:
        raise ConfigError(f"{where}: must lie in [{lo}, {hi}]")
    return int(value)


def check_threads(owner: str, name: str, value: Any) -> int:
    """A thread count in [1, MAX_THREADS]."""
    return check_int(owner, name, value, 1, MAX_THREADS)


def check_seed(owner: str, name: str, value: Any) -> int:
    """A seed in [0, MAX_SEED]."""
    return check_int(owner, name, value, 0, MAX_SEED)


def check_vector(
    owner: str, name: str, value: Any, size: int, bound: float, unit: str = "m"
) -> tuple[float, ...]:
    """`size` finite numbers each within [-bound, bound] (an offset, a mount point)."""
    where = f"{owner}.{name}={short_repr(value)}"
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != size:
        raise ConfigError(f"{where}: expected {size} numbers")
    for v in value:
        if not _is_number(v) or not math.isfinite(float(v)):
            raise ConfigError(f"{where}: every coordinate must be a finite number")
        if abs(float(v)) > bound:
            raise ConfigError(f"{where}: every coordinate must lie within ±{bound:g} {unit}")
    return tuple(float(v) for v in value)


def check_memory(
    owner: str,
    name: str,
    value: Any,
    need_bytes: float,
    what: str,
    hint: str = "",
    limit_bytes: int = MAX_MEMORY_BYTES,
) -> None:
    """ConfigError if `need_bytes` (what `owner.name=value` makes `what` need) exceeds the
    limit; `hint` says what would fit (e.g. "max 225 m at 0.05 m")."""
    if need_bytes <= limit_bytes:
        return
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        shown = str(int(value))
    else:
        shown = f"{value:g}" if _is_number(value) else repr(value)
    extra = f" ({hint})" if hint else ""
    raise ConfigError(
        f"{owner}.{name}={shown} would need {format_bytes(need_bytes)} for {what}; "
        f"at most {format_bytes(limit_bytes)}{extra}"
    )


__all__ = [
    "MAX_DURATION_S",
    "MAX_LENGTH_M",
    "MAX_MEMORY_BYTES",
    "MAX_RATE_HZ",
    "MAX_ROBOT_M",
    "MAX_SEED",
    "MAX_SPEED_MPS",
    "MAX_THREADS",
    "check_int",
    "check_memory",
    "check_number",
    "check_seed",
    "check_threads",
    "check_vector",
    "format_bytes",
]


MAX_SAMPLES = 100_000
"""Most samples a study's tour may collect (a 500-sample tour takes minutes; 1e5, days)."""
MAX_PLACES = 10_000
"""Most places a study scores against the probe (each one is a short drive)."""
MAX_BOOT = 1_000_000
"""Most bootstrap resamples of an interval."""


def check_study_sizes(owner: str, cfg: Any) -> None:
    """The sizes a study's config may have (tours, places, bootstrap resamples), each in
    [1, its bound]; ConfigError naming the field otherwise."""
    for name, hi in (
        ("offline_samples", MAX_SAMPLES),
        ("online_samples", MAX_SAMPLES),
        ("set_size", MAX_SAMPLES),
        ("places", MAX_PLACES),
        ("places_per_env", MAX_PLACES),
        ("n_boot", MAX_BOOT),
    ):
        if hasattr(cfg, name):
            check_int(owner, name, getattr(cfg, name), 1, hi)
