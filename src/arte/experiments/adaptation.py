"""Adaptation that re-ranks: does online learning re-order the places after the world changed?

Per environment and data seed s (docs/arte.md, "Adaptation"):

- the Off model (and its cost bins) is trained on seed s's offline tour (`train_offline`, the
  samples' far views included unless `views` is off);
- each online learner (FT, ER, MIR, ERU) is the loop's own (`Arte`, started from the Off
  model): it learns seed s's online tour in stream order, fed as the samples arrive driving
  (`runners.samples.replay_stream`: the loop's batches and its replay between arrivals,
  `ArteConfig.replay_steps`);
- after each count of samples in `counts` (0, 50, 100, 200, 500; 0 is the Off model; a tour
  that got stuck holds fewer, and a count above its size feeds it whole: `fed`) it is
  scored on seed s + 1's tours, places it never saw: the Spearman of its expected cost with C_r
  on the online tour (*adaptation*), on that tour's far views (*views*) and on the offline tour
  (*forgetting*), and the median expected cost of the online tour's samples and views in each
  route band (`BANDS`, by the sample's true world position: the simulator's truth, scoring only):
  what the planner's rule weighs;
- the reference (`method="reference"`, the gradient-boosted regressor of
  `arte.experiments.reference`) is trained on the same first n online samples (n >= 20, their
  own patches) and scored the same way: what those samples allow.

Runs are specs on the sweep engine (`run_study`): resumable, one JSON record per run under
`<out>/runs/`, and adaptation.md / adaptation.json / adaptation.png rewritten after each run.
A run's key names every setting of its identity (issue 31): a study with other `counts` (or
any other setting) is other runs, stored beside the older study's in the same `--out`, never
over them; the defaults keep the keys that stores written before had. A stored record whose
body is not a run of its spec (`check_record`) is reported and recomputed.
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
from arte.core.limits import MAX_SEED, check_int
from arte.core.threads import set_threads
from arte.metrics.stats import summary
from arte.sweep import Result, ResultStore, Standing, check_key
from arte.sweep import run_study as run_on_engine
from arte.sweep.records import dumps

RESULT_VERSION = 2
"""2: the loop's own learner (`Arte`, its replay between arrivals and the far views), the
band costs; 1: a bare learner, one step a batch."""
METHODS = ("ft", "er", "mir", "eru", "reference")
LABELS = {"ft": "FT", "er": "ER", "mir": "MIR", "eru": "ARTE (ERU)", "reference": "reference"}
DEFAULT_COUNTS = (0, 50, 100, 200, 500)
BANDS = (
    ("south", -math.inf, -7.0),
    ("beside_south", -7.0, -3.0),
    ("road", -3.0, 3.0),
    ("beside_north", 3.0, 7.0),
    ("north", 7.0, math.inf),
)
"""Route bands by world y (envs.py: the road |y| <= 3 m, the detour bands |y| >= 7 m around
y = +-10 m, and the ground beside the road between them)."""


@dataclass(frozen=True, slots=True)
class AdaptSpec:
    """One run: `method` adapting from seed `seed`'s Off model, scored on seed `seed + 1`.

    Attributes:
        env: environment.
        seed: data seed (Off on its offline tour, online samples from its online tour).
        method: one of METHODS.
        counts: online samples after which the learner is scored (ascending; 0 = Off).
        iterations: optimiser steps per incoming batch.
        lr: the online learner's rate (None: `ArteConfig().ocl.lr`).
        memory_batch: examples replayed per step (None: `ArteConfig().ocl.memory_batch`).
        label_sigma: the online loss's ordinal spread in classes (None: the loop's
            `ArteConfig().ocl.label_sigma`; 0: cross-entropy).
        optimizer: "sgd" or "adam" (None: the loop's).
        replay_steps, replay_batch: the loop's replay between arrivals (None: the loop's).
        eru_lambda, eru_tau: ERU's λ and τ (None: the loop's; the other methods ignore them).
        views: learn from the samples' far views too (the loop's default).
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
    optimizer: str | None = None
    replay_steps: int | None = None
    replay_batch: int | None = None
    eru_lambda: float | None = None
    eru_tau: float | None = None
    views: bool = True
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
        check_int("AdaptSpec", "seed", self.seed, 0, MAX_SEED - 1)  # seed + 1 is scored on
        from arte.sim.envs import get_env

        get_env(self.env)  # an unknown env: refused now, not after minutes of collecting
        if self.method != "reference":
            _config(self)  # every setting checked now, not after minutes of collecting

    def key(self) -> str:
        """Every identity field named: the defaults as before issue 31 (older stores keep
        their keys), `counts` when not `DEFAULT_COUNTS`, numbers exactly (`key_number`)."""
        lr = "d" if self.lr is None else key_number(self.lr)
        mb = "d" if self.memory_batch is None else str(self.memory_batch)
        sg = "" if self.label_sigma is None else f"-ls{key_number(self.label_sigma)}"
        counts = tuple(self.counts)
        extra = "".join(
            (
                "" if self.optimizer is None else f"-{self.optimizer}",
                "" if self.replay_steps is None else f"-rs{self.replay_steps}",
                "" if self.replay_batch is None else f"-rb{self.replay_batch}",
                "" if self.eru_lambda is None else f"-lam{key_number(self.eru_lambda)}",
                "" if self.eru_tau is None else f"-tau{key_number(self.eru_tau)}",
                "" if self.views else "-noviews",
                "" if counts == DEFAULT_COUNTS else "-c" + ".".join(map(str, counts)),
            )
        )
        return check_key(
            f"{self.env}-{self.method}-s{self.seed}-it{self.iterations}-lr{lr}-mb{mb}{sg}"
            f"{extra}-n{self.samples}"
        )

    def identity(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("cache")
        d.pop("threads")
        d["counts"] = list(self.counts)
        return d


def key_number(value: float) -> str:
    """`value` in a run key: `:g` (what keys always used) where it names the number exactly,
    else its repr, so that two settings never share a key."""
    short = f"{value:g}"
    return short if float(short) == value else repr(float(value))


def _is_number(v: Any) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool))


def check_record(spec: AdaptSpec, record: Result) -> None:
    """ValueError naming what is wrong when a stored record (right version, key and identity)
    is not a run of `spec`: its env, seed or method, one row per count with its figures."""
    for name in ("env", "seed", "method"):
        if record.get(name) != getattr(spec, name):
            raise ValueError(f"{name} {record.get(name)!r}, the run's is {getattr(spec, name)!r}")
    rows = record.get("rows")
    if not isinstance(rows, list) or len(rows) != len(spec.counts):
        raise ValueError(f"rows: not a list of {len(spec.counts)} rows, one per count")
    for n, row in zip(spec.counts, rows, strict=True):
        if not isinstance(row, dict) or row.get("n") != n:
            raise ValueError(f"rows: no row of count {n}")
        for what in ("online", "offline", "views"):  # the views only where the tour has some
            if (what in row or what != "views") and not _is_number(row.get(what, "missing")):
                raise ValueError(f"rows: count {n} has no {what} figure")
        for bands in ("bands", "view_bands"):
            if bands in row and not isinstance(row[bands], dict):
                raise ValueError(f"rows: count {n}'s {bands} is not a table")
    if spec.method == "eru":
        eru = record.get("eru")
        if not isinstance(eru, dict) or not all(_is_number(eru.get(k)) for k in ("lambda", "tau")):
            raise ValueError("eru: no lambda and tau")


def _config(spec: AdaptSpec) -> Any:
    """The loop's `ArteConfig` for a learner run, with the spec's settings."""
    from arte.pipeline.config import ArteConfig

    base = ArteConfig(method=spec.method, seed=spec.seed)
    ocl = base.ocl
    mb = ocl.memory_batch if spec.memory_batch is None else spec.memory_batch
    ocl = dataclasses.replace(
        ocl,
        lr=ocl.lr if spec.lr is None else spec.lr,
        memory_batch=mb,
        mir_subsample=max(ocl.mir_subsample, mb),
        iterations=spec.iterations,
        label_sigma=ocl.label_sigma if spec.label_sigma is None else spec.label_sigma,
        optimizer=ocl.optimizer if spec.optimizer is None else spec.optimizer,
        eru_lambda=ocl.eru_lambda if spec.eru_lambda is None else spec.eru_lambda,
        eru_tau=ocl.eru_tau if spec.eru_tau is None else spec.eru_tau,
    )
    return dataclasses.replace(
        base,
        ocl=ocl,
        replay_steps=base.replay_steps if spec.replay_steps is None else spec.replay_steps,
        replay_batch=base.replay_batch if spec.replay_batch is None else spec.replay_batch,
    )


def _band_of(env: str, seed: int, odom_xy: np.ndarray) -> np.ndarray:
    """(B,) index into BANDS of odometry positions of seed `seed`'s online world (-1: none)."""
    from arte.sim import make_world  # the simulator's truth: scoring only

    world = make_world(env, "online", seed)
    y = world.odom_origin.transform_points(np.column_stack([odom_xy, np.zeros(len(odom_xy))]))[:, 1]
    out = np.full(y.shape, -1)
    for i, (_, lo, hi) in enumerate(BANDS):
        out[(y >= lo) & (y < hi)] = i
    return out


def _band_medians(cost: np.ndarray, band: np.ndarray) -> dict[str, float]:
    return {
        name: float(np.median(cost[band == i])) if (band == i).sum() >= 5 else math.nan
        for i, (name, _, _) in enumerate(BANDS)
    }


def run_one(spec: AdaptSpec) -> dict[str, Any]:
    """One run (see the module docstring); returns the JSON-able result."""
    from arte.experiments.reference import fit_reference
    from arte.metrics.stats import spearman
    from arte.pipeline.arte import Arte
    from arte.pipeline.offline import train_offline
    from arte.runners.samples import collect_sets, replay_stream

    set_threads(torch_threads=spec.threads)
    t0 = time.perf_counter()
    sets = collect_sets(
        [spec.env], ("offline", "online"), [spec.seed, spec.seed + 1], spec.samples, spec.cache
    )
    train_off = sets[(spec.env, "offline", spec.seed)]
    stream = sets[(spec.env, "online", spec.seed)]
    test = {c: sets[(spec.env, c, spec.seed + 1)] for c in ("online", "offline")}
    size = int(stream.costs.size)  # a tour that got stuck gives fewer: counts above it use all
    band = _band_of(spec.env, spec.seed + 1, test["online"].xy)
    view_patches, view_owner, _ = test["online"].views()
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
        cfg = _config(spec)

        def strip(samples: list[Any]) -> list[Any]:
            return samples if spec.views else [q._replace(views=()) for q in samples]

        off = train_offline(strip(train_off.to_samples()), dataclasses.replace(cfg, method="off"))
        arte = Arte(cfg, off)
        online = strip(stream.to_samples())

        def score(n: int) -> dict[str, Any]:
            row: dict[str, Any] = {"n": n, "fed": fed}
            for cond, t in test.items():
                row[cond] = spearman(arte.predict_cost(t.patches), t.costs)
            cost = arte.predict_cost(test["online"].patches)
            row["bands"] = _band_medians(cost, band)
            if len(view_patches):
                vcost = arte.predict_cost(view_patches)
                row["views"] = spearman(vcost, test["online"].costs[view_owner])
                row["view_bands"] = _band_medians(vcost, band[view_owner])
            return row

        fed = 0
        for n in spec.counts:
            upto = min(n, size)
            replay_stream(arte, online[fed:upto])
            fed = upto
            rows.append(score(n))
        arte.close()
    return {
        "env": spec.env,
        "seed": spec.seed,
        "test_seed": spec.seed + 1,
        "method": spec.method,
        **(
            {"eru": {"lambda": _config(spec).ocl.eru_lambda, "tau": _config(spec).ocl.eru_tau}}
            if spec.method == "eru"
            else {}
        ),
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
    """Every env x seed x method (the reference once per env and seed: it has no settings;
    ERU's λ and τ only on ERU's runs)."""
    out = []
    for env in envs:
        for seed in seeds:
            for m in methods:
                if m == "reference":
                    ref_kw = {k: v for k, v in kw.items() if k in ("counts", "samples", "cache")}
                    out.append(AdaptSpec(env, int(seed), m, **ref_kw))
                elif m != "eru":
                    own = {k: v for k, v in kw.items() if k not in ("eru_lambda", "eru_tau")}
                    out.append(AdaptSpec(env, int(seed), m, **own))
                else:
                    out.append(AdaptSpec(env, int(seed), m, **kw))
    return out


@dataclass(frozen=True, slots=True)
class AdaptationStudy:
    """The adaptation study on the sweep engine (`arte.sweep.Study`): its store
    (`<out>/runs/`) and report in `out`, `command` written into the report."""

    out: Path
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`; a record whose body is not its run's is recomputed."""
        return ResultStore(self.out / "runs", version=RESULT_VERSION, check=check_record)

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


CONTRASTS = ("north", "south", "beside_north", "beside_south")
"""The bands the road is compared with: road − band, the median expected cost's difference."""


def _value(row: dict[str, Any], what: str) -> float:
    """A row's figure: a Spearman ("online", "offline", "views") or a contrast
    ("road-<band>" of the samples' bands, "view:road-<band>" of the views')."""
    if what.startswith("view:") or what.startswith("road-"):
        bands = row.get("view_bands" if what.startswith("view:") else "bands") or {}
        other = what.split("road-", 1)[1]
        road, b = bands.get("road"), bands.get(other)
        return math.nan if road is None or b is None else float(road) - float(b)
    v = row.get(what)
    return math.nan if v is None else float(v)


FIGURES = (
    "online",
    "offline",
    "views",
    *(f"road-{b}" for b in CONTRASTS),
    *(f"view:road-{b}" for b in CONTRASTS),
)


def _arms(results: dict[str, Result]) -> dict[str, str]:
    """{result key: its arm}: the method, and for ERU its λ and τ when the results hold ERU at
    more than one setting ("eru λ=0.001 τ=2")."""
    settings = {
        (r["eru"]["lambda"], r["eru"]["tau"]) for r in results.values() if "eru" in r
    }  # fmt: skip
    out = {}
    for k, r in results.items():
        if r["method"] == "eru" and len(settings) > 1 and "eru" in r:
            out[k] = f"eru λ={r['eru']['lambda']:g} τ={r['eru']['tau']:g}"
        else:
            out[k] = r["method"]
    return out


def _order(arms: Sequence[str]) -> list[str]:
    """Arms in METHODS' order, ERU's settings by λ then τ."""

    def key(a: str) -> tuple[int, float, float]:
        base = a.split(" ")[0]
        if " " in a:
            lam, tau = (float(p.split("=")[1]) for p in a.split(" ")[1:])
            return (METHODS.index(base), lam, tau)
        return (METHODS.index(base), -1.0, -1.0)

    return sorted(set(arms), key=key)


def _label(arm: str) -> str:
    if " " in arm:
        return "ERU " + arm.split(" ", 1)[1].replace(" ", ", ")
    return LABELS[arm]


def paired(results: dict[str, Result], arm: str, other: str) -> dict[str, float]:
    """`arm` − `other` in held-out online Spearman after the last count, paired by env and data
    seed (the same Off model and stream): {"mean", "se", "n", "wins", "losses"}; n = 0 (mean
    and se nan) when no pair exists."""
    arms = _arms(results)
    last: dict[str, dict[tuple[str, int], float]] = {arm: {}, other: {}}
    for k, r in results.items():
        if arms[k] in last and r["rows"]:
            last[arms[k]][(r["env"], int(r["seed"]))] = _value(r["rows"][-1], "online")
    d = np.array([v - last[other][p] for p, v in last[arm].items() if p in last[other]], np.float64)
    d = d[np.isfinite(d)]
    if not d.size:
        return {"mean": math.nan, "se": math.nan, "n": 0, "wins": 0, "losses": 0}
    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan
    return {"mean": float(d.mean()), "se": se, "n": int(d.size),
            "wins": int((d > 0).sum()), "losses": int((d < 0).sum())}  # fmt: skip


def summarize(results: dict[str, Result]) -> dict[str, Any]:
    """{env: {arm: {"n": [...], "seeds": [...], <figure>: [[mean, sd, k], ...]}}} for every
    figure of `FIGURES` (the Spearmans and the road's contrasts with each band), over seeds;
    an arm is a method, or ERU at one (λ, τ) when the results hold several (`_arms`)."""
    arms = _arms(results)
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for k, r in results.items():
        by.setdefault((r["env"], arms[k]), []).append(r)
    out: dict[str, Any] = {}
    for (env, method), runs in sorted(by.items()):
        counts = [row["n"] for row in runs[0]["rows"]]
        entry: dict[str, Any] = {"n": counts, "seeds": sorted(r["seed"] for r in runs)}
        for what in FIGURES:
            cells = []
            for i, _ in enumerate(counts):
                cell = summary([_value(r["rows"][i], what) for r in runs if i < len(r["rows"])])
                cells.append([cell["mean"], cell["std"], cell["n"]])
            entry[what] = cells
        out.setdefault(env, {})[method] = entry
    return out


def default_eru_arm(s: dict[str, Any]) -> str:
    """The arm of ERU at the loop's default λ and τ: "eru" when the results hold one setting,
    else its named arm ("eru λ=0.0001 τ=2", `_arms`)."""
    from arte.pipeline.config import ArteConfig

    ocl = ArteConfig().ocl
    named = f"eru λ={ocl.eru_lambda:g} τ={ocl.eru_tau:g}"
    return named if any(named in methods for methods in s.values()) else "eru"


def targets(s: dict[str, Any], method: str = "eru") -> dict[str, dict[str, float]]:
    """Per env, issue 29's figures of `method` against the reference and Off (the means over
    seeds): ratio to the reference's online Spearman after 100 and after 500 samples (or the
    counts nearest below), the gain over Off after the last count, and the forgetting (Off's
    offline Spearman minus the learner's after the last count)."""
    out: dict[str, dict[str, float]] = {}
    for env, methods in s.items():
        m, ref = methods.get(method), methods.get("reference")
        if m is None:
            continue
        counts = m["n"]

        def at(entry: dict[str, Any], n: int, what: str) -> float:
            ks = [i for i, c in enumerate(entry["n"]) if c <= n]
            return float(entry[what][ks[-1]][0]) if ks else math.nan

        row = {
            "gain_over_off": at(m, counts[-1], "online") - at(m, 0, "online"),
            "forgetting": at(m, 0, "offline") - at(m, counts[-1], "offline"),
        }
        for n in (100, 500):
            if ref is not None:
                r = at(ref, n, "online")
                row[f"ratio_{n}"] = at(m, n, "online") / r if r and math.isfinite(r) else math.nan
        out[env] = row
    return out


def _cell(c: Sequence[float]) -> str:
    mean, sd, k = c
    if not math.isfinite(mean):
        return "–"
    return (
        f"{mean:.2f}" + (f" ± {sd:.2f}" if math.isfinite(sd) else "") + (f" (n={k})" if k else "")
    )


_TABLES = (
    ("online", "online tour (adaptation): Spearman"),
    ("views", "online tour's far views (the place seen from 3-8 m): Spearman"),
    ("offline", "offline tour (forgetting): Spearman"),
)


def render(results: dict[str, Result], command: str = "", standing: Standing | None = None) -> str:
    """adaptation.md: per env, the held-out Spearman against n on the online tour, its far
    views and the offline tour, the road's contrast with the other bands, mean ± sd over the
    data seeds, and issue 29's target figures; then the requested runs without a result."""
    s = summarize(results)
    lines = [
        "# Adaptation: held-out Spearman after n online samples",
        "",
        f"`{command}`" if command else "",
        "",
        "Each learner is the loop's own (`Arte`, its replay between arrivals and the far views), "
        "started from seed s's Off model; it learns seed s's online tour in stream order, fed as "
        "the samples arrive driving, and is scored on seed s + 1's tours (places never seen): "
        "Spearman of the expected cost with C_r on the online tour (adaptation), on its far "
        "views and on the offline tour (forgetting); mean ± sd over data seeds. The reference is "
        "gradient boosting trained on the same first n online samples. The road's contrast is "
        "the median expected cost (class scale) of the held-out online samples on the road minus "
        'that in another band (bands by the true world position). docs/arte.md, "Adaptation".',
    ]
    for env, methods in s.items():
        counts = next(iter(methods.values()))["n"]
        for what, title in _TABLES:
            lines += ["", f"## {env}: {title}", ""]
            lines.append("| method | " + " | ".join(f"n={n}" for n in counts) + " |")
            lines.append("|---|" + "---|" * len(counts))
            for m in _order(list(methods)):
                if any(math.isfinite(c[0]) for c in methods[m][what]):
                    cells = " | ".join(_cell(c) for c in methods[m][what])
                    lines.append(f"| {_label(m)} | {cells} |")
        lines += ["", f"## {env}: the road's contrast with each band (samples / far views)", ""]
        lines.append("| method | band | " + " | ".join(f"n={n}" for n in counts) + " |")
        lines.append("|---|---|" + "---|" * len(counts))
        for m in _order(list(methods)):
            if m == "reference":
                continue
            for b in CONTRASTS:
                cells = " | ".join(
                    f"{_cell(a)} / {_cell(v).split(' (')[0]}"
                    for a, v in zip(methods[m][f"road-{b}"], methods[m][f"view:road-{b}"],
                                    strict=True)
                )  # fmt: skip
                lines.append(f"| {_label(m)} | road − {b.replace('_', ' ')} | {cells} |")
    eru_arms = _order([a for methods in s.values() for a in methods if a.startswith("eru ")])
    if eru_arms:
        lines += [
            "",
            "## ERU's λ and τ: held-out online Spearman after the last count, by setting",
            "",
            "Mean over the data seeds per env, then the mean over the envs (the selection "
            "score); ER and MIR beside it. The best score is bold.",
            "",
        ]
        envs = list(s)
        arms = [a for a in ("er", "mir") if any(a in s[e] for e in envs)] + eru_arms
        score = {}
        for a in arms:
            per = [s[e][a]["online"][-1][0] for e in envs if a in s[e]]
            score[a] = float(np.mean(per)) if per else math.nan
        best = max((a for a in arms if a.startswith("eru ")), key=lambda a: score[a])
        lines.append("| arm | " + " | ".join(envs) + " | score |")
        lines.append("|---|" + "---|" * (len(envs) + 1))
        for a in arms:
            cells = " | ".join(
                f"{s[e][a]['online'][-1][0]:.3f}" if a in s[e] else "–" for e in envs
            )
            sc = f"**{score[a]:.3f}**" if a == best else f"{score[a]:.3f}"
            lines.append(f"| {_label(a)} | {cells} | {sc} |")
        pairs = [(a, b) for a in ["eru", *eru_arms] for b in ("er", "mir")
                 if any(a in s[e] for e in envs) and any(b in s[e] for e in envs)]  # fmt: skip
        if pairs:
            lines += [
                "",
                "Paired by env and data seed (the same Off model and stream), held-out online "
                "Spearman after the last count; *beats* needs the mean above twice its standard "
                "error:",
                "",
                "| difference | mean ± standard error | pairs | higher / lower |",
                "|---|---|---|---|",
            ]
            for a, b in pairs:
                d = paired(results, a, b)
                if d["n"]:
                    lines.append(
                        f"| {_label(a)} − {_label(b)} | {d['mean']:+.3f} ± {d['se']:.3f} | "
                        f"{d['n']} | {d['wins']} / {d['losses']} |"
                    )
    arm = default_eru_arm(s)
    tg = targets(s, arm)
    if tg:
        lines += [
            "",
            "## Targets (issue 29): ARTE (ERU) against the reference and Off",
            "",
            ("" if arm == "eru" else f"ERU at the loop's default setting ({_label(arm)}). ")
            + "Ratio of ERU's held-out online Spearman to the reference's on the same samples "
            "(targets ≥ 0.8 after 100, ≥ 0.9 after 500), its gain over Off after the last count "
            "(env1: ≥ 0.2) and its forgetting (Off's offline Spearman minus ERU's: ≤ 0.1).",
            "",
            "| env | ratio after 100 | ratio after 500 | gain over Off | forgetting |",
            "|---|---|---|---|---|",
        ]
        for env, t in tg.items():
            lines.append(
                f"| {env} | {t.get('ratio_100', math.nan):.2f} | {t.get('ratio_500', math.nan):.2f}"
                f" | {t['gain_over_off']:+.2f} | {t['forgetting']:+.2f} |"
            )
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
        for m in _order(list(s[env])):
            e = s[env][m]
            for cond, ls in (("online", "-"), ("offline", "--")):
                y = [c[0] for c in e[cond]]
                ax.plot(e["n"], y, ls, color=colours.get(m, "tab:gray"), marker="o", ms=3,
                        label=f"{_label(m)} {cond}")  # fmt: skip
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
