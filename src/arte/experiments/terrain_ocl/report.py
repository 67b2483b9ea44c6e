"""The terrain study's report: terrain_ocl.md (Table III's layout, paired differences by seed,
per-task accuracies beside the references), terrain_ocl.json (the summary and every run) and
terrain_ocl.png (the mean accuracy matrices), from the stored run records."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.io import atomic_write_text
from arte.experiments.ocl.report import metric_rows, paired_differences, paired_lines
from arte.experiments.terrain_ocl.records import OnlineScores, TerrainRun
from arte.experiments.terrain_ocl.spec import (
    INIT_LABELS,
    INITS,
    METHODS,
    REFERENCES,
    TASKS,
    task_name,
)
from arte.metrics.stats import paired_summary, summary
from arte.sweep import Result, Standing, command_lines
from arte.sweep.records import dumps

PERCENT = 100.0
"""The scale of the fractions the report shows in %."""


@dataclass(frozen=True, slots=True)
class _Entry:
    """A stored run as the report sees it: what the report helpers need of its spec (key(),
    method, seed, init) and its typed record."""

    key_: str
    method: str
    seed: int
    init: str
    run: TerrainRun

    def key(self) -> str:
        return self.key_

    @property
    def online(self) -> OnlineScores:
        """The scores of an online learner's run."""
        assert isinstance(self.run.scores, OnlineScores), self.key_
        return self.run.scores


def _entries(results: dict[str, Result]) -> list[_Entry]:
    """The stored runs in the report's order: init, method (online learners, then the
    references), seed."""
    order = {m: i for i, m in enumerate((*METHODS, *REFERENCES))}

    def entry(key: str, record: Result) -> _Entry:
        spec = record["spec"]
        run = TerrainRun.from_json(record)
        return _Entry(key, spec["method"], int(spec["seed"]), spec["init"], run)

    ents = [entry(k, r) for k, r in results.items()]
    return sorted(ents, key=lambda e: (INITS.index(e.init) if e.init in INITS else 9,
                                       order.get(e.method, 99), e.seed))  # fmt: skip


def _init_label(e: _Entry) -> str:
    return INIT_LABELS.get(e.init, e.init)


def _task_means(per_run: Sequence[Sequence[float]], scale: float = PERCENT) -> list[float]:
    """Per task, the mean over the runs of their per-task values × `scale`."""
    return [summary(v, scale)["mean"] for v in zip(*per_run, strict=True)]


def summarize(results: dict[str, Result]) -> dict[str, Any]:
    """The numbers of the report: per init and method the final accuracy, forgetting and
    within-one-class share (mean, sample std, n in %), the per-task final accuracy, the paired
    differences ERU − each other method by seed (mean, standard error), and the references."""
    ents = _entries(results)
    online = [e for e in ents if e.method in METHODS]
    out: dict[str, Any] = {"methods": {}, "paired": {}, "references": {}}
    for init in INITS:
        sub = [e for e in online if e.init == init]
        if not sub:
            continue
        per: dict[str, Any] = {}
        for m in dict.fromkeys(e.method for e in sub):
            sc = [e.online for e in sub if e.method == m]
            per[m] = {
                "final_accuracy": summary([s.final_accuracy for s in sc], PERCENT),
                "forgetting": summary([s.forgetting for s in sc], PERCENT),
                "final_within1": summary([s.final_within1 for s in sc], PERCENT),
                "task_accuracy": _task_means([s.task_accuracy for s in sc]),
                "task_spearman": _task_means([s.task_spearman for s in sc], 1.0),
                "final_spearman": summary([s.final_spearman for s in sc]),
                "samples_per_s": float(np.mean([s.samples_per_s for s in sc])),
                "mean_penalty": float(np.mean([s.mean_penalty for s in sc])),
                "mean_ce": float(np.mean([s.mean_ce for s in sc])),
                "seeds": sorted(e.seed for e in sub if e.method == m),
            }
        out["methods"][init] = per
        paired: dict[str, Any] = {}
        for metric in ("final_accuracy", "forgetting"):
            diffs = paired_differences(sub, results, _init_label, metric)
            paired[metric] = {}
            for other, by_cell in diffs.items():
                paired[metric][other] = paired_summary([v for vs in by_cell.values() for v in vs])
        out["paired"][init] = paired
    majority: dict[int, tuple[float, ...]] = {}  # the same for every run of a seed
    for e in ents:
        majority.setdefault(e.seed, e.run.majority_accuracy)
    for ref in (*REFERENCES, "majority"):
        refs = [e.run.scores for e in ents if e.method == ref]
        accs = list(majority.values()) if ref == "majority" else [r.task_accuracy for r in refs]
        if not accs:
            continue
        out["references"][ref] = {
            "final_accuracy": summary([float(np.mean(a)) for a in accs], PERCENT),
            "task_accuracy": _task_means(accs),
        }
        if ref != "majority":
            out["references"][ref]["final_spearman"] = summary([r.final_spearman for r in refs])
            out["references"][ref]["task_spearman"] = _task_means(
                [r.task_spearman for r in refs], 1.0
            )
    return out


def _task_short(name: str) -> str:
    env, cond = name.split("-")
    return f"{env[-1]}{'off' if cond == 'offline' else 'on'}"


def accuracy_figure(results: dict[str, Result], path: str | Path) -> Path | None:
    """Mean accuracy matrix over seeds (%, row: after task i, column: task j), one panel per
    method and init; None if there is no online run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arte.viz import save_figure

    ents = [e for e in _entries(results) if e.method in METHODS]
    if not ents:
        return None
    inits = [i for i in INITS if any(e.init == i for e in ents)]
    methods = [m for m in METHODS if any(e.method == m for e in ents)]
    names = ents[0].run.tasks
    short = [_task_short(n) for n in names]
    fig, axes = plt.subplots(
        len(inits), len(methods), figsize=(2.9 * len(methods), 2.9 * len(inits)), squeeze=False
    )
    mats = {
        (i, m): np.mean(
            [e.online.accuracy_matrix for e in ents if (e.init, e.method) == (i, m)], axis=0
        )
        * 100.0
        for i in inits
        for m in methods
        if any((e.init, e.method) == (i, m) for e in ents)
    }
    vmax = max(float(np.max(v)) for v in mats.values())
    im = None
    for r, init in enumerate(inits):
        for c, m in enumerate(methods):
            ax = axes[r, c]
            if (init, m) not in mats:
                ax.axis("off")
                continue
            a = mats[(init, m)]
            n_seeds = sum((e.init, e.method) == (init, m) for e in ents)
            im = ax.imshow(a, vmin=0, vmax=vmax, cmap="viridis")
            for (i, j), v in np.ndenumerate(a):
                ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=7,
                        color="white" if v < 0.6 * vmax else "black")  # fmt: skip
            ax.set_title(f"{m.upper()}, {INIT_LABELS[init]} (n={n_seeds})", fontsize=9)
            ax.set_xticks(range(len(short)), short, fontsize=7)
            ax.set_yticks(range(len(short)), short, fontsize=7)
            if c == 0:
                ax.set_ylabel("after training on", fontsize=8)
            if r == len(inits) - 1:
                ax.set_xlabel("test set of", fontsize=8)
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.8, label="accuracy (%), seed mean")
    return save_figure(fig, path)


def _task_table(
    summ: dict[str, Any], names: Sequence[str], per_task: str, final: str, fmt: str
) -> list[str]:
    """Markdown rows: every method × init and every reference, `per_task` values per task and
    the mean (std) over seeds of `final`."""
    lines = [
        "| method | " + " | ".join(names) + " | mean (std) |",
        "|---|" + "---|" * (len(names) + 1),
    ]
    rows = [
        (f"{m.upper()}, {INIT_LABELS[init]}", v)
        for init, per in summ["methods"].items()
        for m, v in per.items()
    ]
    rows += [(ref, v) for ref, v in summ["references"].items() if per_task in v]
    for label, v in rows:
        fa = v[final]
        std = fmt.format(fa["std"]) if fa["n"] > 1 else "—"
        cells = [fmt.format(a) for a in v[per_task]]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {fmt.format(fa['mean'])} ({std}) |")
    return lines


def _values(results: dict[str, Result], field: str, methods: Sequence[str]) -> str:
    """The distinct values of `field` in the specs of the stored runs of `methods`, ' / '
    between them ('—' for none)."""
    found = {
        float(r["spec"][field])
        for r in results.values()
        if r["spec"].get("method") in methods and field in r["spec"]
    }
    return " / ".join(f"{v:g}" for v in sorted(found)) or "—"


def settings_used(results: dict[str, Result]) -> str:
    """'SGD lr 0.1, memory 500, ERU λ 0.0001, τ 2': the settings the stored runs were made with,
    read from their specs (several values, ' / ' between them; '—' where no run has one)."""
    text = f"SGD lr {_values(results, 'lr', METHODS)}, memory {_values(results, 'memory', METHODS)}"
    if not any(r["spec"].get("method") == "eru" for r in results.values()):
        return text + ", no ERU run"
    lam, tau = _values(results, "eru_lambda", ("eru",)), _values(results, "eru_tau", ("eru",))
    return text + f", ERU λ {lam}, τ {tau}"


def render_report(
    results: dict[str, Result], command: str = "", standing: Standing | None = None
) -> str:
    """terrain_ocl.md: Table III's layout (methods × init, mean (std) over seeds), paired
    differences ERU − each method by seed, per-task accuracies beside the references, and the
    requested runs without a result (`standing`)."""
    ents = _entries(results)
    online = [e for e in ents if e.method in METHODS]
    summ = summarize(results)
    seeds = sorted({e.seed for e in ents})
    names = list(ents[0].run.tasks) if ents else [task_name(e, c) for e, c in TASKS]
    used = settings_used(results)
    lines = [
        "# ERU on its own ground: FT, ER, MIR, ERU on the self-supervised terrain stream",
        "",
        "Six domain-incremental tasks in driving order, "
        + ", ".join(f"`{n}`" for n in names)
        + "; labels = the 10 C_r classes, binned once on task 0's training costs. Each task's "
        "test set is one contiguous block of its route (20 %; training samples within 1 m of it "
        "dropped); seeds 0-2 read cache seeds 0-2 and hold out the last block, seeds 3-4 read "
        "cache seeds 0-1 and hold out the block before it. One pass per task in stream-order "
        f"batches of 10; {used}. *from Off*: the Off model "
        "trained on task 0's training block is the start (row 0 of its accuracy matrix), tasks "
        "1-5 are learned online; *random init*: all six online. Protocol and reading: "
        'docs/learning.md, "Table III on the terrain stream".',
        "",
        f"Runs finished: {len(results)} (seeds: {', '.join(map(str, seeds)) or 'none'}). "
        "Cells: mean (sample std) over the n seeds, in %.",
        "",
        "## Final average accuracy (%, over all six tasks' test blocks, after the last task)",
        "",
    ]
    lines += metric_rows(online, results, "final_accuracy", _init_label)
    lines += ["", "## Mean forgetting (%, lower is better)", ""]
    lines += metric_rows(online, results, "forgetting", _init_label)
    lines += ["", "## Predicted within one class of the label (%, after the last task)", ""]
    lines += metric_rows(online, results, "final_within1", _init_label)
    for init in INITS:
        sub = [e for e in online if e.init == init]
        if not sub:
            continue
        lines += ["", f"## Paired by seed, {INIT_LABELS[init]}"]
        lines += paired_lines(sub, results, _init_label)
        lines += paired_lines(
            sub, results, _init_label, "forgetting", "forgetting (lower is better)"
        )
    lines += [
        "",
        "## Accuracy per task after the last task (%, seed mean) and the references",
        "",
        "`joint`: the same model trained offline on all six training blocks together (30 "
        "epochs, Adam; the upper bound of the stream); `gbdt`: a HistGradientBoostingClassifier "
        "per task on its own flattened training patches; `majority`: each task's most frequent "
        "training class.",
        "",
    ]
    lines += _task_table(summ, names, "task_accuracy", "final_accuracy", "{:.1f}")
    lines += [
        "",
        "## Spearman of the expected class with C_r per task (after the last task, seed mean)",
        "",
        "The ranking the costmap uses (as `arte sim learnability` scores the reference); 100 "
        "test samples per task, so one task's value is uncertain by about ±0.1.",
        "",
    ]
    lines += _task_table(summ, names, "task_spearman", "final_spearman", "{:.2f}")
    if summ["methods"]:
        lines += [
            "",
            "Training speed (samples/s, 1 thread) and the mean ERU term next to the "
            "cross-entropy (new + memory batch) per step:",
            "",
        ]
        for init, per in summ["methods"].items():
            lines.append(
                f"- {INIT_LABELS[init]}: "
                + ", ".join(
                    f"{m.upper()} {v['samples_per_s']:.0f}/s"
                    + (f" (penalty {v['mean_penalty']:.2g}, CE {v['mean_ce']:.2f})"
                       if m == "eru" else "")
                    for m, v in per.items()
                )
            )  # fmt: skip
    if online:
        lines += [
            "",
            "Mean accuracy matrices (row: after training on task i; column: task j's test "
            "block): [terrain_ocl.png](terrain_ocl.png).",
        ]
    if standing is not None and standing.missing:
        lines += ["", *standing.missing_lines()]
    lines += ["", *command_lines(command)]
    return "\n".join(lines)


def write_terrain_report(
    results: dict[str, Result],
    out: str | os.PathLike[str],
    command: str = "",
    standing: Standing | None = None,
) -> Path:
    """Rewrite `terrain_ocl.md`, `terrain_ocl.json` (the summary and every run) and
    `terrain_ocl.png` (the accuracy matrices) in `out` from the stored results; returns the
    Markdown path. `standing` (default: just these results) adds the requested runs without a
    result, failed or not run yet, to both."""
    standing = standing or Standing(tuple(results), results, {})
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    md = folder / "terrain_ocl.md"
    atomic_write_text(md, render_report(results, command, standing))
    payload = {
        "command": command,
        "tasks": [task_name(e, c) for e, c in TASKS],
        **standing.missing_doc(),
        "summary": summarize(results),
        "runs": [results[e.key()] for e in _entries(results)],
    }
    atomic_write_text(folder / "terrain_ocl.json", dumps(payload))
    accuracy_figure(results, folder / "terrain_ocl.png")
    return md


__all__ = [
    "accuracy_figure",
    "render_report",
    "settings_used",
    "summarize",
    "write_terrain_report",
]
