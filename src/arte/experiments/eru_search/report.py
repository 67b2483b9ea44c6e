"""The search's report: eru_search.md (protocol, the selection table, the confirmation's paired
differences and verdicts, the runs without a result, the command), eru_search.json (the same
numbers) and eru_search.png (the selection grid's scores as a heat map), from a `SearchState`.
Every λ and τ printed is an arm's, i.e. the one its runs were made with."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.eru_search.benchmarks import Benchmark
from arte.experiments.eru_search.plan import OLD_DEFAULT, RESERVED_SEEDS, SearchPlan
from arte.experiments.eru_search.selection import Paired, Score, SearchState, verdict
from arte.metrics.stats import summary
from arte.sweep import Standing, command_lines
from arte.sweep.records import JsonObject, dumps

TITLES = {"table3": "Table III (MNIST-5k)", "terrain": "the terrain stream"}


def _seeds(seeds: Sequence[int]) -> str:
    s = sorted(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}–{s[-1]}"
    return ", ".join(map(str, s))


def _pm(mean: float, se: float) -> str:
    if not math.isfinite(mean):
        return "—"
    return f"{mean:.2f} ± {se:.2f}" if math.isfinite(se) else f"{mean:.2f}"


def _diff(d: Sequence[float]) -> str:
    if not d:
        return "—"
    arr = np.asarray(d, dtype=np.float64)
    if arr.size < 2:
        return f"{arr.mean():+.2f} (n=1)"
    se = float(arr.std(ddof=1) / math.sqrt(arr.size))
    return f"{arr.mean():+.2f} ± {se:.2f} (n={arr.size})"


def _penalty(state: SearchState, s: Score) -> str:
    vals = [
        float(state.results[p.key()].get("mean_penalty", math.nan))
        for p in state.phase1
        if p.arm == s.arm and p.key() in state.results
    ]
    return f"{np.mean(vals):.3g}" if vals and s.arm.method == "eru" else ""


def _status(state: SearchState) -> list[str]:
    n1 = sum(p.key() in state.results for p in state.phase1)
    lines = [f"Phase 1 (selection): {n1} of {len(state.phase1)} runs finished."]
    if not state.phase1_complete:
        lines.append(
            "**Phase 1 is incomplete: the selection below is provisional** (among the settings "
            "whose runs all finished), and phase 2 starts only once phase 1 is complete."
        )
    elif state.phase2:
        n2 = sum(p.key() in state.results for p in state.phase2)
        done = "" if state.phase2_complete else " (incomplete: the verdicts are provisional)"
        lines.append(f"Phase 2 (confirmation): {n2} of {len(state.phase2)} runs finished{done}.")
    walls = [float(r["wall_s"]) for r in state.results.values() if "wall_s" in r]
    if walls:
        lines.append(
            f"Run time of the finished runs: {sum(walls) / 3600:.1f} h in all, "
            f"{np.mean(walls) / 60:.1f} min a run on average (one thread each)."
        )
    return [" ".join(lines), ""]


def _protocol(plan: SearchPlan, bench: Benchmark) -> list[str]:
    sel_cells = ", ".join(c.label for c in bench.selection_cells())
    conf_cells = ", ".join(c.label for c in bench.confirm_cells())
    lam = ", ".join(f"{v:g}" for v in plan.lambdas)
    tau = ", ".join(f"{v:g}" for v in plan.taus)
    lines = ["## Protocol", "", *bench.setting_lines(), ""]
    lines += [
        f"- Seeds: selection {_seeds(plan.selection_seeds)} (the setting is chosen on these); "
        f"confirmation {_seeds(plan.confirm_seeds)} (reported). Seeds "
        f"{RESERVED_SEEDS[0]}–{RESERVED_SEEDS[-1]} are not used (the project keeps them for an "
        "independent check).",
    ]
    if plan.reserved_used:
        lines.append(
            f"- **Reserved seeds {plan.reserved_used} used (`--allow-reserved-seeds`): against "
            "the project's seed rule; these seeds no longer give an independent check.**"
        )
    lines += [
        f"- Phase 1 (selection): ERU at every (λ, τ) of λ ∈ {{{lam}}} × τ ∈ {{{tau}}} "
        f"({len(plan.settings)} settings), and ER and MIR, on the selection seeds and the cells "
        f"{sel_cells}.",
        f"- Phase 2 (confirmation): the selected ERU, ER, MIR (and ERU at the old default "
        f"λ={OLD_DEFAULT[0]:g}, τ={OLD_DEFAULT[1]:g} when another setting is selected) on the "
        f"confirmation seeds and the cells {conf_cells}.",
    ]
    lines += [
        "- Score: the mean final accuracy (%) over the cells and selection seeds, ± its "
        "standard error over the seeds (the mean over the cells per seed). Selected: the best "
        "score among the settings whose runs all finished; a tie goes to the smaller λ (then τ).",
        "- Confirmation: differences paired by seed and cell (the same stream and initial "
        "weights), mean ± standard error over the pairs. *Beats* means the pooled mean "
        "difference exceeds twice its standard error.",
        "",
    ]
    return lines


def _selection(plan: SearchPlan, state: SearchState, cells: list[str]) -> list[str]:
    by = {s.arm: s for s in state.grid}
    sel = state.selected
    lines = [f"## Phase 1: selection (seeds {_seeds(plan.selection_seeds)})", ""]
    lines += ["Score (%, mean ± standard error over the seeds):", ""]
    lines += ["| λ \\ τ | " + " | ".join(f"{t:g}" for t in plan.taus) + " |"]
    lines += ["|---|" + "---|" * len(plan.taus)]
    for lam in plan.lambdas:
        row = []
        for arm in (a for a in plan.grid_arms if a.lam == lam):
            s = by[arm]
            txt = _pm(s.mean, s.se) + ("" if s.complete else f" ({s.finished}/{s.planned})")
            row.append(f"**{txt}**" if sel is not None and s.arm == sel.arm else txt)
        lines.append(f"| {lam:g} | " + " | ".join(row) + " |")
    lines += ["", "Per cell (%, mean over the selection seeds), beside ER and MIR:", ""]
    lines += ["| arm | " + " | ".join(cells) + " | score | runs | mean ERU term |"]
    lines += ["|---|" + "---|" * (len(cells) + 3)]
    for s in state.grid:
        vals = [f"{s.per_cell[c]:.2f}" if c in s.per_cell else "—" for c in cells]
        lines.append(
            f"| {s.arm.name} | " + " | ".join(vals)
            + f" | {_pm(s.mean, s.se)} | {s.finished}/{s.planned} | {_penalty(state, s)} |"
        )  # fmt: skip
    lines.append("")
    if sel is None:
        lines.append("Selected: none yet (no setting has all its runs).")
    else:
        er, mir = state.grid[0], state.grid[1]  # phase 1's arms: ER, MIR, then the grid
        tail = " (provisional: phase 1 is incomplete)" if not state.phase1_complete else ""
        lines.append(
            f"**Selected: λ = {sel.arm.lam:g}, τ = {sel.arm.tau:g}**, score "
            f"{_pm(sel.mean, sel.se)} % (ER {_pm(er.mean, er.se)}, MIR {_pm(mir.mean, mir.se)})"
            f"{tail}."
        )
    lines += ["", "Heat map of the scores: [eru_search.png](eru_search.png).", ""]
    return lines


def _comparison_rows(state: SearchState, cells: list[str]) -> list[str]:
    comps = state.comparisons
    lines = ["| cell | " + " | ".join(f"{c.new} − {c.other}" for c in comps) + " |"]
    lines.append("|---|" + "---|" * len(comps))
    for c in cells:
        lines.append(f"| {c} | " + " | ".join(_diff(p.per_cell.get(c, [])) for p in comps) + " |")
    lines.append("| **pooled** | " + " | ".join(f"**{_diff(p.diffs)}**" for p in comps) + " |")
    return lines


def _pooled(p: Paired) -> str:
    higher, lower, equal = p.counts()
    seeds = (
        f"; over the {len(p.per_seed)} seeds (mean over the cells per seed) "
        f"{_pm(p.mean, p.se_seeds)}"
        if len(p.per_seed) > 1
        else ""
    )
    return (
        f"- {p.new} − {p.other}: {_pm(p.mean, p.se)} points over {len(p.diffs)} pairs; "
        f"{p.new.split(' ')[0]} higher in {higher}, lower in {lower}, equal in {equal}{seeds}."
    )


def _confirmation(plan: SearchPlan, state: SearchState, cells: list[str]) -> list[str]:
    seeds = _seeds(plan.confirm_seeds)
    lines = [f"## Phase 2: confirmation (seeds {seeds})", ""]
    if not state.phase2:
        return [*lines, "Not started: phase 1 is incomplete.", ""]
    for p in state.comparisons[:2]:
        lines.append(f"**{verdict(p, seeds)}**")
        lines.append("")
    lines += ["Paired by seed and cell, points (mean ± standard error, n = pairs):", ""]
    lines += _comparison_rows(state, cells)
    lines += ["", *[_pooled(p) for p in state.comparisons], ""]
    lines += ["Final accuracy (%, mean (sample std) over the confirmation seeds):", ""]
    lines += ["| arm | " + " | ".join(cells) + " |", "|---|" + "---|" * len(cells)]
    for arm, per in _confirmed(state).items():
        row = []
        for c in cells:
            v = per[c]
            sd = f" ({v['std']:.2f})" if v["n"] > 1 else ""
            row.append(f"{v['mean']:.2f}{sd} n={v['n']}" if v["n"] else "—")
        lines.append(f"| {arm} | " + " | ".join(row) + " |")
    return [*lines, ""]


def _confirmed(state: SearchState) -> dict[str, dict[str, dict[str, Any]]]:
    """{arm name: {cell label: summary (mean, std, n) of the final accuracy in %}} of the
    phase-2 runs that finished."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for arm in dict.fromkeys(p.arm for p in state.phase2):
        out[arm.name] = {
            c: summary(
                [
                    state.results[p.key()]["final_accuracy"]
                    for p in state.phase2
                    if p.arm == arm and p.cell.label == c and p.key() in state.results
                ],
                100.0,
            )
            for c in dict.fromkeys(p.cell.label for p in state.phase2)
        }
    return out


def render(
    plan: SearchPlan, bench: Benchmark, state: SearchState, command: str, standing: Standing
) -> str:
    """eru_search.md."""
    lines = [f"# ERU's λ and τ searched on {TITLES[bench.name]}", "", *_status(state)]
    lines += _protocol(plan, bench)
    lines += _selection(plan, state, [c.label for c in bench.selection_cells()])
    lines += _confirmation(plan, state, [c.label for c in bench.confirm_cells()])
    lines += standing.missing_lines()
    lines += command_lines(command, "the search")
    return "\n".join(lines)


def heat_map(plan: SearchPlan, state: SearchState, path: str | Path) -> Path:
    """The selection scores as a λ × τ heat map (the selected setting framed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arte.viz import save_figure

    by = {s.arm: s for s in state.grid}
    grid = np.full((len(plan.lambdas), len(plan.taus)), np.nan)
    fig, ax = plt.subplots(figsize=(1.6 * len(plan.taus) + 2.4, 0.8 * len(plan.lambdas) + 1.8))
    for i, lam in enumerate(plan.lambdas):
        for j, tau in enumerate(plan.taus):
            s = next(v for a, v in by.items() if a.lam == lam and a.tau == tau)
            grid[i, j] = s.mean
            txt = _pm(s.mean, s.se).replace(" ± ", "\n± ")
            if not s.complete:
                txt += f"\n({s.finished}/{s.planned})"
            ax.text(j, i, txt, ha="center", va="center", fontsize=8)
            if state.selected is not None and state.selected.arm == s.arm:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=3))
    im = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(plan.taus)), [f"{t:g}" for t in plan.taus])
    ax.set_yticks(range(len(plan.lambdas)), [f"{v:g}" for v in plan.lambdas])
    ax.set_xlabel("τ")
    ax.set_ylabel("λ")
    er, mir = state.grid[0], state.grid[1]
    ax.set_title(
        f"ERU selection score (%), seeds {_seeds(plan.selection_seeds)}\n"
        f"ER {_pm(er.mean, er.se)}, MIR {_pm(mir.mean, mir.se)}",
        fontsize=9,
    )
    fig.colorbar(im, ax=ax, label="mean final accuracy (%)")
    return save_figure(fig, path)


def payload(
    plan: SearchPlan, bench: Benchmark, state: SearchState, command: str, standing: Standing
) -> JsonObject:
    """eru_search.json's content."""
    sel = state.selected
    seeds = _seeds(plan.confirm_seeds)
    return {
        "benchmark": bench.name,
        "command": command,
        "seeds": {
            "selection": list(plan.selection_seeds),
            "confirmation": list(plan.confirm_seeds),
            "reserved_used": plan.reserved_used,
        },
        "grid": {"lambdas": list(plan.lambdas), "taus": list(plan.taus)},
        "cells": {
            "selection": [c.label for c in bench.selection_cells()],
            "confirmation": [c.label for c in bench.confirm_cells()],
        },
        "phase1": {
            "complete": state.phase1_complete,
            "scores": [s.to_json() for s in state.grid],
            "selected": None if sel is None else {"lambda": sel.arm.lam, "tau": sel.arm.tau},
            "provisional": not state.phase1_complete,
        },
        "phase2": {
            "started": bool(state.phase2),
            "complete": state.phase2_complete,
            "comparisons": [p.to_json() for p in state.comparisons],
            "final_accuracy": _confirmed(state),
            "verdicts": [verdict(p, seeds) for p in state.comparisons[:2]],
        },
        **standing.missing_doc(),
    }


def write_report(
    plan: SearchPlan,
    bench: Benchmark,
    state: SearchState,
    out: str | os.PathLike[str],
    command: str = "",
    failures: dict[str, str] | None = None,
    figure: bool = True,
) -> Path:
    """Rewrite eru_search.md, .json and (with `figure`) .png in `out`; returns the Markdown
    path. `failures`: the error of each run that failed in this sweep (listed with the runs not
    run yet)."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    standing = Standing(state.keys, state.results, dict(failures or {}))
    md = folder / "eru_search.md"
    atomic_write_text(md, render(plan, bench, state, command, standing))
    atomic_write_text(
        folder / "eru_search.json", dumps(payload(plan, bench, state, command, standing))
    )
    if figure:
        heat_map(plan, state, folder / "eru_search.png")
    return md


def figure_key(state: SearchState) -> tuple[object, ...]:
    """What the heat map shows: equal keys draw the same picture."""
    sel = None if state.selected is None else state.selected.arm
    return (sel, *((s.arm, s.mean, s.se, s.finished) for s in state.grid))


__all__ = ["figure_key", "heat_map", "payload", "render", "write_report"]
