"""What the search runs: the grid of ERU's (λ, τ), the seeds of each phase, the arms (a method
and, for ERU, its setting) and the cells of a benchmark, all checked before any run.

Nothing here imports torch: the command checks its arguments with this module and prints its
first line before the benchmark's specs (which import the learners) are built.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from arte.core.errors import ConfigError
from arte.core.limits import check_number, check_seed
from arte.sweep.records import codec

BENCHMARKS = ("table3", "terrain")
"""Table III (MNIST-5k, `arte bench ocl`) and the terrain stream (`arte experiment terrain-ocl`)."""
DEFAULT_LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1)
DEFAULT_TAUS = (0.5, 2.0, 8.0)
SELECTION_SEEDS = (0, 1)
CONFIRM_SEEDS = (10, 11, 12, 13, 14)
RESERVED_SEEDS = tuple(range(5, 10))
"""The project's rule: settings are chosen on seeds 0-4 and reported on seeds 10-14; seeds 5-9
are never used, kept for an independent check."""
OLD_DEFAULT = (1e-4, 2.0)
"""ERU's (λ, τ) before the search (chosen on two tasks of one seed; docs/learning.md)."""
MAX_WEIGHT = 1e6
"""The largest λ or τ a run takes (`RunSpec`'s bound)."""


def seed_rule() -> str:
    """The project's seed rule in one sentence (the refusal names it)."""
    return (
        "the project chooses settings on seeds 0-4, reports on seeds 10-14 and never uses "
        "seeds 5-9 (kept for an independent check)"
    )


@dataclass(frozen=True, slots=True)
class Arm:
    """One method of the comparison: ER, MIR, or ERU at (λ, τ).

    Attributes:
        method: 'er', 'mir' or 'eru'.
        lam, tau: ERU's λ and τ (None for ER and MIR).

    Its JSON (in a report's score): `method`, `lambda`, `tau` and `arm`, its name.
    """

    JSON_DERIVED: ClassVar[dict[str, str]] = {"arm": "name"}

    method: str
    lam: float | None = field(default=None, metadata=codec(key="lambda"))
    tau: float | None = None

    def __post_init__(self) -> None:
        if self.method not in ("er", "mir", "eru"):
            raise ConfigError(f"Arm.method={self.method!r}: expected er, mir or eru")
        if (self.method == "eru") != (self.lam is not None and self.tau is not None):
            raise ConfigError(f"Arm {self.method}: λ and τ are given for ERU and only for ERU")

    @property
    def name(self) -> str:
        """'ER', 'MIR' or 'ERU λ=0.001 τ=2'."""
        if self.method != "eru":
            return self.method.upper()
        return f"ERU λ={self.lam:g} τ={self.tau:g}"

    @property
    def setting(self) -> tuple[float, float] | None:
        """(λ, τ) of an ERU arm, None otherwise."""
        if self.lam is None or self.tau is None:
            return None
        return (self.lam, self.tau)


BASELINES = (Arm("er"), Arm("mir"))


@dataclass(frozen=True, slots=True)
class Cell:
    """A column of the tables: a corruption (Table III) or a starting model (terrain) and a
    memory size."""

    group: str
    memory: int

    @property
    def label(self) -> str:
        """'noise 1000', 'off 500'."""
        return f"{self.group} {self.memory}"


def _unique(values: Sequence[Hashable], what: str) -> None:
    if not values:
        raise ConfigError(f"{what}: needs at least one value")
    if len(set(values)) != len(values):
        raise ConfigError(f"{what}: {list(values)} repeats a value")


@dataclass(frozen=True, slots=True)
class SearchPlan:
    """The search's grid and seeds (the benchmark's cells are the benchmark's).

    Attributes:
        benchmark: 'table3' or 'terrain'.
        lambdas, taus: the grid of ERU's λ (>= 0) and τ (> 0).
        selection_seeds: the seeds the setting is chosen on (phase 1).
        confirm_seeds: the seeds it is confirmed on (phase 2), none of the selection seeds.
        allow_reserved_seeds: accept seeds 5-9 (the project's rule keeps them unused).
    """

    benchmark: str
    lambdas: tuple[float, ...] = DEFAULT_LAMBDAS
    taus: tuple[float, ...] = DEFAULT_TAUS
    selection_seeds: tuple[int, ...] = SELECTION_SEEDS
    confirm_seeds: tuple[int, ...] = CONFIRM_SEEDS
    allow_reserved_seeds: bool = False

    def __post_init__(self) -> None:
        o = "SearchPlan"
        if self.benchmark not in BENCHMARKS:
            raise ConfigError(
                f"unknown benchmark {self.benchmark!r}; choose one of {', '.join(BENCHMARKS)}"
            )
        for name, lo_open in (("lambdas", False), ("taus", True)):
            values = getattr(self, name)
            _unique(values, f"{o}.{name}")
            for v in values:
                check_number(o, name, v, lo=0.0, lo_open=lo_open, hi=MAX_WEIGHT)
        for name in ("selection_seeds", "confirm_seeds"):
            seeds = getattr(self, name)
            _unique(seeds, f"{o}.{name}")
            for s in seeds:
                check_seed(o, name, s)
            reserved = sorted(set(seeds) & set(RESERVED_SEEDS))
            if reserved and not self.allow_reserved_seeds:
                raise ConfigError(
                    f"{name.replace('_', ' ')} {reserved} are reserved: {seed_rule()} "
                    "(--allow-reserved-seeds overrides)"
                )
        both = sorted(set(self.selection_seeds) & set(self.confirm_seeds))
        if both:
            raise ConfigError(
                f"seeds {both} are both selection and confirmation seeds: confirm on others"
            )

    @property
    def settings(self) -> list[tuple[float, float]]:
        """Every (λ, τ) of the grid, λ-major."""
        return [(lam, tau) for lam in self.lambdas for tau in self.taus]

    @property
    def grid_arms(self) -> list[Arm]:
        """ERU at every setting of the grid."""
        return [Arm("eru", lam, tau) for lam, tau in self.settings]

    def selection_arms(self) -> list[Arm]:
        """Phase 1: ER, MIR and ERU at every setting."""
        return [*BASELINES, *self.grid_arms]

    @staticmethod
    def confirm_arms(selected: tuple[float, float]) -> list[Arm]:
        """Phase 2: ER, MIR, the selected ERU and, when the selection picked another, ERU at
        the old default."""
        arms = [*BASELINES, Arm("eru", *selected)]
        if not _same(selected, OLD_DEFAULT):
            arms.append(Arm("eru", *OLD_DEFAULT))
        return arms

    @property
    def reserved_used(self) -> list[int]:
        """The reserved seeds this plan uses (only with `allow_reserved_seeds`)."""
        return sorted(set(self.selection_seeds + self.confirm_seeds) & set(RESERVED_SEEDS))


def _same(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return all(math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0) for x, y in zip(a, b, strict=True))


def parse_floats(text: str, name: str) -> tuple[float, ...]:
    """'1e-4, 1e-3' -> (1e-4, 1e-3); ConfigError naming `name` for an empty list or a word that
    is not a finite number."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise ConfigError(f"{name}: needs at least one number, got {text!r}")
    out = []
    for w in words:
        try:
            v = float(w)
        except ValueError:
            raise ConfigError(f"{name}: {w!r} is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{name}: {w!r} is not a finite number")
        out.append(v)
    return tuple(out)


def parse_ints(text: str, name: str, lo: int = 0, hi: int = 2**63 - 1) -> tuple[int, ...]:
    """'0,1' -> (0, 1); ConfigError naming `name` for an empty list, a word that is not an
    integer, or one outside [lo, hi]."""
    words = [w.strip() for w in text.split(",") if w.strip()]
    if not words:
        raise ConfigError(f"{name}: needs at least one integer, got {text!r}")
    out = []
    for w in words:
        try:
            v = int(w)
        except ValueError:
            raise ConfigError(f"{name}: {w!r} is not an integer") from None
        if not lo <= v <= hi:
            raise ConfigError(f"{name}: {v} must lie in [{lo}, {hi}]")
        out.append(v)
    return tuple(out)


def parse_words(text: str, name: str, allowed: Sequence[str]) -> tuple[str, ...]:
    """'off,random' -> ('off', 'random'); ConfigError for an empty list, a repeat, or a word
    not in `allowed`."""
    words = tuple(w.strip() for w in text.split(",") if w.strip())
    _unique(words, name)
    for w in words:
        if w not in allowed:
            raise ConfigError(f"{name}: unknown {w!r}; choose from {', '.join(allowed)}")
    return words


__all__ = [
    "BASELINES",
    "BENCHMARKS",
    "CONFIRM_SEEDS",
    "DEFAULT_LAMBDAS",
    "DEFAULT_TAUS",
    "OLD_DEFAULT",
    "RESERVED_SEEDS",
    "SELECTION_SEEDS",
    "Arm",
    "Cell",
    "SearchPlan",
    "parse_floats",
    "parse_ints",
    "parse_words",
    "seed_rule",
]
