"""Adaptation that re-ranks: does online learning re-order the places after the world changed?

Per environment and data seed s (docs/arte.md, "Adaptation"):

- the Off model (and its cost bins) is trained on seed s's offline tour (`train_offline`);
- each online learner (FT, ER, MIR, ERU) starts from it and learns seed s's online tour in
  stream order, in the loop's batches (`ArteConfig.max_online_batch`, 10), `iterations`
  optimiser steps per batch (Mai et al.'s repeated iterations);
- after each count of samples in `counts` (0, 50, 100, 200, 500; 0 is the Off model; a tour
  that got stuck holds fewer, and a count above its size feeds it whole: `fed`) it is
  scored on seed s + 1's tours, places it never saw: the Spearman of its expected cost with C_r
  on the online tour (*adaptation*) and on the offline tour (*forgetting*);
- the reference (`method="reference"`, the gradient-boosted regressor of
  `arte.experiments.reference`) is trained on the same first n online samples (n >= 20) and
  scored the same way: what those samples allow.

Runs are specs on the sweep engine (`run_study`): resumable, one JSON record per run under
`<out>/runs/`, and adaptation.md / adaptation.json / adaptation.png rewritten after each run.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import ConfigError
from arte.core.io import atomic_write_text
from arte.core.threads import set_threads
from arte.experiments.data.records import dumps
from arte.experiments.data.stats import summary
from arte.experiments.sweep import Result, ResultStore, Standing, check_key
from arte.experiments.sweep import run_study as run_on_engine

RESULT_VERSION = 1
METHODS = ("ft", "er", "mir", "eru", "reference")
LABELS = {"ft": "FT", "er": "ER", "mir": "MIR", "eru": "ARTE (ERU)", "reference": "reference"}
DEFAULT_COUNTS = (0, 50, 100, 200, 500)


@dataclass(frozen=True, slots=True)
class AdaptSpec:
    """One run: `method` adapting from seed `seed`'s Off model, scored on seed `seed + 1`.

    Attributes:
        env: environment.
        seed: data seed (Off on its offline tour, online samples from its online tour).
        method: one of METHODS.
        counts: online samples after which the learner is scored (ascending; 0 = Off).
        iterations: optimiser steps per incoming batch.
        lr: SGD rate of the online learner (None: `ArteConfig().ocl.lr`).
        memory_batch: examples replayed per step (None: `ArteConfig().ocl.memory_batch`).
        label_sigma: the online loss's ordinal spread in classes (None: the loop's
            `ArteConfig().ocl.label_sigma`; 0: cross-entropy).
        samples: samples of each cached tour.
        cache: folder of the cached sample sets (not part of the identity).
        threads: torch threads (not part of the identity).
    """

    env: str
    seed: int
    method: str
    counts: tuple[int, ...] = DEFAULT_COUNTS
    iterations: int = 1
    lr: float | None = None
    memory_batch: int | None = None
    label_sigma: float | None = None
    samples: int = 500
    cache: str = "runs/cache"
    threads: int = 1

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        c = tuple(int(n) for n in self.counts)
        if not c or list(c) != sorted(set(c)) or c[0] < 0 or c[-1] > self.samples:
            raise ConfigError(
                f"counts must be ascending, distinct, in [0, samples={self.samples}], got {c}"
            )
        if self.iterations < 1 or self.seed < 0:
            raise ConfigError(
                f"need iterations >= 1 and seed >= 0, got {self.iterations}, {self.seed}"
            )

    def key(self) -> str:
        lr = "d" if self.lr is None else f"{self.lr:g}"
        mb = "d" if self.memory_batch is None else str(self.memory_batch)
        sg = "" if self.label_sigma is None else f"-ls{self.label_sigma:g}"
        return check_key(
            f"{self.env}-{self.method}-s{self.seed}-it{self.iterations}-lr{lr}-mb{mb}{sg}"
            f"-n{self.samples}"
        )

    def identity(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("cache")
        d.pop("threads")
        d["counts"] = list(self.counts)
        return d


def _ocl_config(spec: AdaptSpec) -> Any:
    from arte.pipeline.config import ArteConfig

    base = ArteConfig().ocl
    return dataclasses.replace(
        base,
        lr=base.lr if spec.lr is None else spec.lr,
        memory_batch=base.memory_batch if spec.memory_batch is None else spec.memory_batch,
        mir_subsample=max(
            base.mir_subsample,
            base.memory_batch if spec.memory_batch is None else spec.memory_batch,
        ),
        iterations=spec.iterations,
        label_sigma=base.label_sigma if spec.label_sigma is None else spec.label_sigma,
    )


def run_one(spec: AdaptSpec) -> dict[str, Any]:
    """One run (see the module docstring); returns the JSON-able result."""
    import torch

    from arte.experiments.data.samples import collect_sets
    from arte.experiments.data.stats import spearman
    from arte.experiments.reference import fit_reference
    from arte.learning import make_learner
    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import make_model, train_offline

    set_threads(torch_threads=spec.threads)
    t0 = time.perf_counter()
    sets = collect_sets(
        [spec.env], ("offline", "online"), [spec.seed, spec.seed + 1], spec.samples, spec.cache
    )
    train_off = sets[(spec.env, "offline", spec.seed)]
    stream = sets[(spec.env, "online", spec.seed)]
    test = {c: sets[(spec.env, c, spec.seed + 1)] for c in ("online", "offline")}
    size = int(stream.costs.size)  # a tour that got stuck gives fewer: counts above it use all
    cfg = ArteConfig(seed=spec.seed)
    rows: list[dict[str, Any]] = []
    if spec.method == "reference":
        for n in spec.counts:
            row: dict[str, Any] = {"n": n, "fed": min(n, size)}
            for cond, t in test.items():
                if n < 20:
                    row[cond] = math.nan
                    continue
                m = min(n, size)
                r = fit_reference(
                    stream.patches[:m], stream.costs[:m], t.patches, t.costs, seed=spec.seed
                )
                row[cond] = r.spearman
            rows.append(row)
    else:
        off = train_offline(train_off.to_samples(), cfg)
        model = make_model(cfg)
        model.load_state_dict(off.model_state)
        n_cells = stream.patches.shape[-1]
        learner = make_learner(
            spec.method, model, (3, n_cells, n_cells), cfg.num_classes, _ocl_config(spec),
            spec.seed,
        )  # fmt: skip
        x_all = torch.from_numpy(np.ascontiguousarray(stream.patches, np.float32))
        y_all = torch.from_numpy(off.bins.classify(stream.costs).astype(np.int64))
        batch = cfg.max_online_batch

        def score(n: int) -> dict[str, Any]:
            row: dict[str, Any] = {"n": n, "fed": fed}
            for cond, t in test.items():
                probs = learner.predict_proba(torch.from_numpy(t.patches.astype(np.float32)))
                row[cond] = spearman(off.bins.expected_cost(probs.numpy()), t.costs)
            return row

        fed = 0
        for n in spec.counts:
            while fed < min(n, size):
                k = min(batch, min(n, size) - fed)
                learner.observe(x_all[fed : fed + k], y_all[fed : fed + k])
                fed += k
            rows.append(score(n))
    return {
        "env": spec.env,
        "seed": spec.seed,
        "test_seed": spec.seed + 1,
        "method": spec.method,
        "rows": rows,
        "wall_s": time.perf_counter() - t0,
    }


# ---- the study ----------------------------------------------------------------------------------
def adaptation_specs(
    envs: Sequence[str],
    seeds: Sequence[int],
    methods: Sequence[str] = METHODS,
    **kw: Any,
) -> list[AdaptSpec]:
    """Every env x seed x method (the reference once per env and seed: it has no settings)."""
    out = []
    for env in envs:
        for seed in seeds:
            for m in methods:
                if m == "reference":
                    ref_kw = {k: v for k, v in kw.items() if k in ("counts", "samples", "cache")}
                    out.append(AdaptSpec(env, int(seed), m, **ref_kw))
                else:
                    out.append(AdaptSpec(env, int(seed), m, **kw))
    return out


@dataclass(frozen=True, slots=True)
class AdaptationStudy:
    """The adaptation study on the sweep engine (`arte.experiments.sweep.Study`): its store
    (`<out>/runs/`) and report in `out`, `command` written into the report."""

    out: Path
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`."""
        return ResultStore(self.out / "runs", version=RESULT_VERSION)

    def run_fn(self) -> Callable[[AdaptSpec], Result]:
        """`run_one`, looked up when the sweep starts."""
        return run_one

    def label(self, spec: AdaptSpec, record: Result) -> str:
        """'<key>: online <Spearman>, offline <Spearman>' at the last count."""
        last = record["rows"][-1]
        return f"{spec.key()}: online {last['online']:.2f}, offline {last['offline']:.2f}"

    def write_report(self, standing: Standing) -> None:
        """Rewrite adaptation.md / .json / .png."""
        write_report(standing.results, self.out, self.command, standing)


def run_study(
    specs: Sequence[AdaptSpec],
    out_dir: str | Path,
    workers: int = 1,
    command: str = "",
    progress: bool = True,
    report: Callable[[str], None] | None = None,
) -> dict[str, Result]:
    """Run the specs not yet stored under `out_dir`, rewriting the report after each; returns
    every stored result by key. `report` takes the engine's messages (default: stderr). Raises
    `SweepError` at the end if some runs failed (the report lists them)."""
    study = AdaptationStudy(Path(out_dir), command)
    return run_on_engine(study, specs, workers, progress=progress, report=report)


def summarize(results: dict[str, Result]) -> dict[str, Any]:
    """{env: {method: {"n": [...], "online": [[mean, sd, k], ...], "offline": [...]}}}."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results.values():
        by.setdefault((r["env"], r["method"]), []).append(r)
    out: dict[str, Any] = {}
    for (env, method), runs in sorted(by.items()):
        counts = [row["n"] for row in runs[0]["rows"]]
        entry: dict[str, Any] = {"n": counts, "seeds": sorted(r["seed"] for r in runs)}
        for cond in ("online", "offline"):
            cells = []
            for i, _ in enumerate(counts):
                cell = summary([r["rows"][i][cond] for r in runs if i < len(r["rows"])])
                cells.append([cell["mean"], cell["std"], cell["n"]])
            entry[cond] = cells
        out.setdefault(env, {})[method] = entry
    return out


def _cell(c: Sequence[float]) -> str:
    mean, sd, k = c
    if not math.isfinite(mean):
        return "–"
    return (
        f"{mean:.2f}" + (f" ± {sd:.2f}" if math.isfinite(sd) else "") + (f" (n={k})" if k else "")
    )


def render(results: dict[str, Result], command: str = "", standing: Standing | None = None) -> str:
    """adaptation.md: per env, the held-out Spearman against n on the online and the offline
    tour, mean ± sd over the data seeds; then the requested runs without a result."""
    s = summarize(results)
    lines = [
        "# Adaptation: held-out Spearman after n online samples",
        "",
        f"`{command}`" if command else "",
        "",
        "Each learner starts from seed s's Off model, learns seed s's online tour in stream order "
        "and is scored on seed s + 1's tours (places never seen): Spearman of the expected cost "
        "with C_r on the online tour (adaptation) and the offline tour (forgetting); mean ± sd "
        "over data seeds. The reference is gradient boosting trained on the same first n online "
        'samples. docs/arte.md, "Adaptation".',
    ]
    for env, methods in s.items():
        counts = next(iter(methods.values()))["n"]
        for cond, what in (("online", "adaptation"), ("offline", "forgetting")):
            lines += ["", f"## {env}: {cond} tour ({what})", ""]
            lines.append("| method | " + " | ".join(f"n={n}" for n in counts) + " |")
            lines.append("|---|" + "---|" * len(counts))
            for m in METHODS:
                if m in methods:
                    cells = " | ".join(_cell(c) for c in methods[m][cond])
                    lines.append(f"| {LABELS[m]} | {cells} |")
    if standing is not None and standing.missing:
        lines += ["", *standing.missing_lines()]
    return "\n".join(lines) + "\n"


def figure(results: dict[str, Result], path: str | Path) -> Path | None:
    """adaptation.png: per env, held-out Spearman against n, online (solid) and offline
    (dashed), one colour per method."""
    if not results:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = summarize(results)
    envs = list(s)
    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.6), squeeze=False)
    colours = {"ft": "tab:orange", "er": "tab:green", "mir": "tab:purple", "eru": "tab:blue",
               "reference": "black"}  # fmt: skip
    for ax, env in zip(axes[0], envs, strict=True):
        for m in METHODS:
            if m not in s[env]:
                continue
            e = s[env][m]
            for cond, ls in (("online", "-"), ("offline", "--")):
                y = [c[0] for c in e[cond]]
                ax.plot(e["n"], y, ls, color=colours[m], marker="o", ms=3,
                        label=f"{LABELS[m]} {cond}")  # fmt: skip
        ax.set_title(env)
        ax.set_xlabel("online samples learned")
        ax.set_ylabel("held-out Spearman with C_r")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def write_report(
    results: dict[str, Result],
    out_dir: str | Path,
    command: str,
    standing: Standing | None = None,
) -> Path:
    """adaptation.md, adaptation.json and adaptation.png in `out_dir`; returns the Markdown.
    `standing` (default: these results, nothing failed) lists the runs without a result."""
    standing = standing or Standing(tuple(results), results, {})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "adaptation.md"
    atomic_write_text(md, render(results, command, standing))
    doc = {"command": command, **standing.missing_doc(), "summary": summarize(results)}
    atomic_write_text(out / "adaptation.json", dumps(doc))
    figure(results, out / "adaptation.png")
    return md
