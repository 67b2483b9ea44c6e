"""The costmap methods of the paper (its Table I), and what each one needs: the one place that
knows that Mean needs no Off model, that Off learns nothing, and which online learner each
learning method runs.

Callers ask the registry (`method("eru").needs_offline`) instead of comparing strings.
"""

from __future__ import annotations

from dataclasses import dataclass

from arte.core.errors import ConfigError
from arte.learning.learners import ONLINE_LEARNERS


@dataclass(frozen=True, slots=True)
class Method:
    """One costmap method.

    Attributes:
        name: its key in configs, CLI options and run records ("mean", "off", "ft", ...).
        label: its name in the paper's tables ("Mean", "Off", "FT", "ER", "MIR", "ARTE").
        needs_offline: its costmap comes from Π_θ, which starts from an Off model trained on
            the offline condition (every method but Mean).
        learns: Π_θ learns online while the robot drives (FT, ER, MIR, ERU).
        learner: the online learner's name in `arte.learning.learners.ONLINE_LEARNERS`, or
            None when the method does not learn.
        replays: its learner keeps a replay memory (ER, MIR, ERU; the learner's
            `uses_memory`), so `OCLConfig.memory_capacity` must be at least 1.
    """

    name: str
    label: str
    needs_offline: bool
    learns: bool
    learner: str | None = None
    replays: bool = False


def _registry() -> dict[str, Method]:
    labels = {"ft": "FT", "er": "ER", "mir": "MIR", "eru": "ARTE"}
    out = {
        "mean": Method("mean", "Mean", needs_offline=False, learns=False),
        "off": Method("off", "Off", needs_offline=True, learns=False),
    }
    for name, cls in ONLINE_LEARNERS.items():
        out[name] = Method(
            name, labels.get(name, name.upper()), True, True, learner=name,
            replays=cls.uses_memory,
        )  # fmt: skip
    return out


REGISTRY: dict[str, Method] = _registry()
"""Every method, in the paper's order: Mean, Off, FT, ER, MIR, ERU (= ARTE)."""

METHODS: tuple[str, ...] = tuple(REGISTRY)
LEARNING_METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY.values() if m.learns)


def method(name: str) -> Method:
    """The method called `name`; a ConfigError naming the choices when there is none."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown method {name!r}; choose from {', '.join(METHODS)}") from None


__all__ = ["LEARNING_METHODS", "METHODS", "REGISTRY", "Method", "method"]
