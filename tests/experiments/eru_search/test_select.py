"""The selection rule and the verdicts, on constructed records (no run)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from arte.experiments.eru_search import Arm, Cell, Planned, paired, scores, select, verdict

CELLS = (Cell("noise", 1000), Cell("blur", 1000))


@dataclass(frozen=True)
class _Spec:
    name: str

    def key(self) -> str:
        return self.name


def _runs(arms: list[Arm], seeds: tuple[int, ...], acc) -> tuple[list[Planned], dict]:
    """Planned runs of `arms` × CELLS × `seeds` and their records, final accuracy
    `acc(arm, cell, seed)` (a fraction; None: not finished)."""
    runs, results = [], {}
    for s in seeds:
        for c in CELLS:
            for a in arms:
                key = f"{a.name}-{c.label}-{s}".replace(" ", "_")
                runs.append(Planned(a, c, s, _Spec(key)))
                if (v := acc(a, c, s)) is not None:
                    results[key] = {"final_accuracy": v}
    return runs, results


def test_the_score_is_the_mean_over_cells_and_seeds_with_its_se_over_seeds() -> None:
    table = {("noise", 0): 0.90, ("blur", 0): 0.80, ("noise", 1): 0.70, ("blur", 1): 0.60}
    runs, results = _runs([Arm("er")], (0, 1), lambda a, c, s: table[(c.group, s)])
    (sc,) = scores(runs, results)
    assert sc.mean == pytest.approx(75.0) and sc.complete
    assert sc.per_seed == pytest.approx({0: 85.0, 1: 65.0})
    assert sc.se == pytest.approx(10.0)  # std of (85, 65) = 14.14, over √2
    assert sc.per_cell == pytest.approx({"noise 1000": 80.0, "blur 1000": 70.0})


def test_selection_takes_the_best_complete_setting_and_ties_go_to_the_smaller_lambda() -> None:
    arms = [Arm("er"), Arm("mir"), *(Arm("eru", lam, 2.0) for lam in (1e-4, 1e-3, 1e-2, 1e-1))]
    best = {1e-4: 0.80, 1e-3: 0.85, 1e-2: 0.85, 1e-1: 0.95}

    def acc(a: Arm, c: Cell, s: int) -> float | None:
        if a.method != "eru":
            return 0.9
        if a.lam == 1e-1 and s == 1:  # the best has a run missing: not selectable yet
            return None
        return best[a.lam]

    runs, results = _runs(arms, (0, 1), acc)
    grid = scores(runs, results)
    chosen = select(grid)
    assert chosen is not None and chosen.arm == Arm("eru", 1e-3, 2.0)  # tie with 1e-2
    assert not next(s for s in grid if s.arm.lam == 1e-1).complete
    # ER and MIR are shown beside the grid but never selected
    assert {s.arm.name for s in grid} >= {"ER", "MIR"}
    # once the missing run is in, the best setting wins
    results.update({p.key(): {"final_accuracy": 0.95} for p in runs if p.arm.lam == 1e-1})
    chosen = select(scores(runs, results))
    assert chosen is not None and chosen.arm.lam == 1e-1
    # within 1e-9 points is a tie; τ breaks a tie of λ
    arms = [Arm("eru", 1e-2, 8.0), Arm("eru", 1e-2, 0.5), Arm("eru", 1e-3, 2.0)]
    runs, results = _runs(arms, (0,), lambda a, c, s: 0.5 + (1e-13 if a.lam == 1e-3 else 0.0))
    chosen = select(scores(runs, results))
    assert chosen is not None and chosen.arm == Arm("eru", 1e-3, 2.0)
    runs, results = _runs(arms[:2], (0,), lambda a, c, s: 0.5)
    chosen = select(scores(runs, results))
    assert chosen is not None and chosen.arm.tau == 0.5
    assert select(scores(runs, {})) is None


def test_paired_differences_and_verdicts() -> None:
    eru, er = Arm("eru", 1e-3, 2.0), Arm("er")
    up = {(0, "noise"): 2.0, (0, "blur"): 3.0, (1, "noise"): 2.5, (1, "blur"): 3.5}
    runs, results = _runs(
        [er, eru], (10, 11), lambda a, c, s: 0.5 + (up[(s - 10, c.group)] / 100 if a == eru else 0)
    )
    p = paired(runs, results, eru, er)
    assert p.per_cell["noise 1000"] == pytest.approx([2.0, 2.5])
    assert p.mean == pytest.approx(2.75) and p.counts() == (4, 0, 0)
    assert p.per_seed == pytest.approx({10: 2.5, 11: 3.0}) and p.se_seeds == pytest.approx(0.25)
    text = verdict(p, "10, 11")
    assert text.startswith("ERU at λ=0.001, τ=2 beats ER on the confirmation seeds (10, 11;")
    assert f"by +2.75 ± {p.se:.2f} points." in text
    # a difference within two standard errors does not beat; one well below says so
    noisy = {(0, "noise"): 4.0, (0, "blur"): -3.0, (1, "noise"): 3.0, (1, "blur"): -2.0}
    runs, results = _runs(
        [er, eru],
        (10, 11),
        lambda a, c, s: 0.5 + (noisy[(s - 10, c.group)] / 100 if a == eru else 0),
    )
    text = verdict(paired(runs, results, eru, er), "10, 11")
    assert "does not beat ER" in text and "within two standard errors of zero" in text
    runs, results = _runs(
        [er, eru], (10, 11), lambda a, c, s: 0.5 - (up[(s - 10, c.group)] / 100 if a == eru else 0)
    )
    text = verdict(paired(runs, results, eru, er), "10, 11")
    assert "does not beat ER" in text and "-2.75 ±" in text and "below zero" in text
    # nothing paired yet
    empty = paired(runs, {}, eru, er)
    assert math.isnan(empty.mean) and "no paired runs yet" in verdict(empty, "10")
