"""The method registry: what each costmap method needs, in one place."""

from __future__ import annotations

import pytest

from arte.core.errors import ConfigError
from arte.learning.learners import ONLINE_LEARNERS
from arte.pipeline.methods import LEARNING_METHODS, METHODS, REGISTRY, method


def test_the_registry_is_the_papers_table_one() -> None:
    assert METHODS[:2] == ("mean", "off")
    assert set(LEARNING_METHODS) == set(ONLINE_LEARNERS)
    assert not method("mean").needs_offline and not method("mean").learns
    assert method("off").needs_offline and not method("off").learns
    for name in LEARNING_METHODS:
        m = REGISTRY[name]
        assert m.needs_offline and m.learns and m.learner == name
    assert method("eru").label == "ARTE"
    assert [m for m in METHODS if method(m).replays] == ["er", "mir", "eru"]


@pytest.mark.parametrize("bad", ["oracle", "", "ERU", None])
def test_an_unknown_method_names_the_choices(bad: object) -> None:
    with pytest.raises(ConfigError, match="choose from mean, off"):
        method(bad)  # type: ignore[arg-type]
