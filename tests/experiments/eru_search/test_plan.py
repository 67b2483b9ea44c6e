"""The search's plan: its grid, seeds and arms, and every argument checked before a run."""

from __future__ import annotations

import pytest

from arte.core.errors import ConfigError
from arte.experiments.eru_search import OLD_DEFAULT, Arm, Cell, SearchPlan, Table3, Terrain
from arte.experiments.eru_search.plan import parse_floats, parse_ints, parse_words


def test_the_default_grid_and_seeds() -> None:
    plan = SearchPlan("table3")
    assert plan.lambdas == (1e-4, 1e-3, 1e-2, 1e-1) and plan.taus == (0.5, 2.0, 8.0)
    assert plan.selection_seeds == (0, 1) and plan.confirm_seeds == (10, 11, 12, 13, 14)
    arms = plan.selection_arms()
    assert [a.name for a in arms[:2]] == ["ER", "MIR"] and len(arms) == 2 + 12
    assert arms[2] == Arm("eru", 1e-4, 0.5) and arms[-1] == Arm("eru", 1e-1, 8.0)
    assert arms[2].name == "ERU λ=0.0001 τ=0.5"
    # the old default runs beside another selection, not twice beside itself
    assert [a.name for a in plan.confirm_arms((1e-2, 8.0))] == [
        "ER", "MIR", "ERU λ=0.01 τ=8", "ERU λ=0.0001 τ=2",
    ]  # fmt: skip
    assert len(plan.confirm_arms(OLD_DEFAULT)) == 3


def test_cells_of_the_benchmarks() -> None:
    t3 = Table3()
    assert [c.label for c in t3.selection_cells()] == ["noise 1000", "blur 1000", "occlusion 1000"]
    assert len(t3.confirm_cells()) == 6 and Cell("noise", 100) in t3.confirm_cells()
    terrain = Terrain()
    assert [c.label for c in terrain.selection_cells()] == ["off 500", "random 500"]
    assert terrain.confirm_cells() == terrain.selection_cells()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"benchmark": "table4"}, "unknown benchmark 'table4'"),
        ({"lambdas": ()}, "needs at least one value"),
        ({"lambdas": (1e-3, 1e-3)}, "repeats a value"),
        ({"lambdas": (-1e-3,)}, "must be >= 0"),
        ({"taus": (0.0,)}, "must be > 0"),
        ({"taus": (float("nan"),)}, "NaN"),
        ({"selection_seeds": (0, -1)}, "must lie in"),
        ({"confirm_seeds": (10, 7)}, "reserved"),
        ({"selection_seeds": (0, 1), "confirm_seeds": (1, 10)}, "both selection and"),
    ],
)
def test_a_bad_plan_is_refused(fields: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        SearchPlan(**{"benchmark": "table3", **fields})


def test_reserved_seeds_name_the_rule_and_may_be_allowed() -> None:
    with pytest.raises(ConfigError) as err:
        SearchPlan("terrain", selection_seeds=(5,))
    text = str(err.value)
    assert "[5] are reserved" in text and "never uses seeds 5-9" in text
    assert "--allow-reserved-seeds" in text
    plan = SearchPlan("terrain", selection_seeds=(5,), allow_reserved_seeds=True)
    assert plan.reserved_used == [5]


def test_benchmark_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="distinct memory"):
        Table3(selection_memory=())
    with pytest.raises(ConfigError, match="unknown 'fog'"):
        Table3(corruptions=("fog",))
    with pytest.raises(ConfigError, match="max_tasks"):
        Table3(max_tasks=11)
    with pytest.raises(ConfigError, match="lr"):
        Table3(lr=0.0)
    with pytest.raises(ConfigError, match="unknown 'warm'"):
        Terrain(inits=("warm",))
    with pytest.raises(ConfigError, match="λ and τ"):
        Arm("er", 1e-3, 2.0)


def test_parsers() -> None:
    assert parse_floats(" 1e-4, 0.5 ,", "--lambdas") == (1e-4, 0.5)
    assert parse_ints("0,1", "--selection-seeds") == (0, 1)
    assert parse_words("off", "--inits", ("off", "random")) == ("off",)
    for bad, message in (
        ("", "at least one"),
        ("1e-4,x", "'x' is not a number"),
        ("inf", "finite"),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_floats(bad, "--lambdas")
    with pytest.raises(ConfigError, match=r"'1\.5' is not an integer"):
        parse_ints("1.5", "--confirm-seeds")
    with pytest.raises(ConfigError, match="must lie in"):
        parse_ints("0", "--workers", lo=1)
    with pytest.raises(ConfigError, match="repeats"):
        parse_words("off,off", "--inits", ("off",))
