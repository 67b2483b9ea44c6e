"""ERU on its own ground: FT, ER, MIR and ERU on the self-supervised terrain stream (issue 12).

The Table III protocol (`arte.experiments.ocl`) moved from corrupted images to the samples a
robot labels itself: six domain-incremental tasks, the offline and online conditions of the
three environments in driving order

    env1-offline, env1-online, env2-offline, env2-online, env3-offline, env3-online

each one cached sample set (`arte.experiments.data.samples`: 500 {C_n patch, C_r} samples of
the roaming tour, in the order the robot collected them). Labels are the C_r classes.

Protocol (docs/learning.md, "Table III on the terrain stream", says why):

- Split: each set is cut into `round(1 / test_fraction)` contiguous blocks of the route (5 of
  100 samples); one block is the task's test set, the rest in stream order its training set,
  minus every training sample within `guard_m` of a test sample's odometry position (patches
  overlap along the route and the tour revisits places; never a random split).
- Seeds: run seed s reads the cache's sample sets of seed `s % data_seeds` and holds out block
  `n_blocks - 1 - (s // data_seeds) % n_blocks`: seeds 0-2 the last 20 % of three independent
  tours, seeds 3-4 the block before it of tours 0 and 1 (other test places and training data,
  the same tours). The learner seed, the model init and the Off model's seed are s.
- Bins: K = 10 equal-frequency C_r classes fitted once on the first task's training costs (as
  the Off model's are), fixed for all tasks, so a class means the same cost everywhere.
- Model: WheelPatchNet, `make_model(ArteConfig(seed=s))`. `init="off"` (the paper's ARTE):
  start from the Off model trained (`train_offline`, ArteConfig's Adam schedule) on task 0's
  training block; task 0 counts as learned by that fit, so row 0 of the accuracy matrix is
  the Off model and the online pass covers tasks 1-5, memory starting empty as in the loop.
  `init="random"`: a fresh model learns all six tasks online.
- Online: one pass over each task's training samples in stream order, batches of 10 (the
  loop's min/max_online_batch; a task's last batch may be smaller), one `observe` per batch;
  SGD lr `TerrainSpec.lr` (0.1 by default, Mai et al.'s and ArteConfig.ocl's before its
  held-out choice of 0.03; `--lr 0.03` runs the loop's rate), memory 500, memory batch 10, MIR
  subsample 50, ERU λ 1e-4, τ 2.
- After each task every task's test block is scored (the accuracy matrix); reported are the
  final average accuracy, the forgetting (`ocl.runner.forgetting`) and the share predicted
  within one class of the label.
- References: `joint` trains the same model offline on the union of all six training blocks
  (the Off model's schedule; the upper bound of a stream that could be stored and shuffled);
  `gbdt` fits a HistGradientBoostingClassifier per task on its flattened training patches
  (what one task's data allow, no stream). Both report accuracy per task.

The sweep runs on the shared engine (`arte.experiments.sweep`): `TerrainSpec` is its spec,
`run_one` its run function, `<out>/runs/<key>.json` the store (resume), and after each run
`write_terrain_report` rewrites terrain_ocl.md, terrain_ocl.json and terrain_ocl.png.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import platform
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import ConfigError, InputError
from arte.core.io import atomic_write_text, json_safe
from arte.experiments.data.samples import cache_path, load_set
from arte.experiments.data.stats import spearman
from arte.experiments.ocl.runner import forgetting, metric_rows, paired_differences, paired_lines
from arte.experiments.sweep import ResultStore
from arte.experiments.sweep import run_sweep as run_specs
from arte.learning.learners import ONLINE_LEARNERS

RESULT_VERSION = 1
TASKS: tuple[tuple[str, str], ...] = tuple(
    (env, cond) for env in ("env1", "env2", "env3") for cond in ("offline", "online")
)
"""The six tasks in stream order: (environment, condition)."""
METHODS = tuple(ONLINE_LEARNERS)  # ft, er, mir, eru
REFERENCES = ("joint", "gbdt")
INITS = ("off", "random")
INIT_LABELS = {"off": "from Off", "random": "random init"}
NUM_CLASSES = 10
GBDT_MAX_ITER = 200
"""Boosting rounds of the gbdt reference at most; it stops early on the last 20 % of the
task's training block (contiguous, in stream order), 10 rounds without gain."""


def task_name(env: str, condition: str) -> str:
    """'env1-offline' etc."""
    return f"{env}-{condition}"


# ---- the split -------------------------------------------------------------------------------
def block_split(
    xy: np.ndarray, test_fraction: float, block: int, guard_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Train and test indices of one sample set, both in stream order.

    The `n` samples (odometry positions `xy`, `(n, 2)`, in collection order) are cut into
    `round(1 / test_fraction)` contiguous blocks of (nearly) equal size; block `block` (negative
    counts from the end) is the test set. The training set is every other sample farther than
    `guard_m` from all test samples' positions (0: no guard)."""
    xy = np.asarray(xy, dtype=np.float64)
    n = xy.shape[0]
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"xy must have shape (n, 2), got {xy.shape}")
    if not 0.0 < test_fraction < 1.0:
        raise ConfigError(f"test_fraction must lie in (0, 1), got {test_fraction}")
    n_blocks = max(2, round(1.0 / test_fraction))
    if not -n_blocks <= block < n_blocks:
        raise ConfigError(f"block {block} is not one of the {n_blocks} blocks")
    if n < 2 * n_blocks:
        raise InputError(f"{n} samples are too few for {n_blocks} blocks")
    edges = np.linspace(0, n, n_blocks + 1).round().astype(int)
    b = block % n_blocks
    test = np.arange(edges[b], edges[b + 1])
    rest = np.concatenate([np.arange(0, edges[b]), np.arange(edges[b + 1], n)])
    if guard_m > 0 and rest.size:
        d = np.linalg.norm(xy[rest, None, :] - xy[None, test, :], axis=-1).min(axis=1)
        rest = rest[d > guard_m]
    return rest, test


@dataclass(frozen=True)
class TerrainTask:
    """One task: float32 patches `(n, 3, N, N)` and float64 costs C_r, train and test, in
    stream order; `guarded` training samples were dropped for lying near the test block."""

    name: str
    x_train: np.ndarray
    cost_train: np.ndarray
    x_test: np.ndarray
    cost_test: np.ndarray
    guarded: int


# ---- the spec --------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class TerrainSpec:
    """One run of the terrain study.

    Attributes:
        method: 'ft', 'er', 'mir', 'eru', or a reference: 'joint', 'gbdt'.
        seed: learner, model-init and Off seed; also picks the data (module docstring).
        init: 'off' or 'random' for the online learners; 'random' for joint; 'none' for gbdt.
        lr, memory, eru_lambda, eru_tau: the online learners' SGD lr, reservoir size, ERU λ, τ.
        batch_size: samples per online step (the loop's 10).
        test_fraction: size of the held-out block (0.2: 5 blocks).
        guard_m: training samples this close to a test sample are dropped.
        samples: samples per cached set (names the cache files).
        data_seeds: the cache's sample-set seeds 0..data_seeds-1.
        cache: folder of the cached sample sets (not part of the identity: the files' names,
            which carry the simulator's parameters, are).
        threads: torch / sklearn threads of the run.
    """

    method: str
    seed: int
    init: str = "off"
    lr: float = 0.1
    memory: int = 500
    eru_lambda: float = 1e-4
    eru_tau: float = 2.0
    batch_size: int = 10
    test_fraction: float = 0.2
    guard_m: float = 1.0
    samples: int = 500
    data_seeds: int = 3
    cache: str = "runs/cache"
    threads: int = 1

    def __post_init__(self) -> None:
        allowed = {"joint": ("random",), "gbdt": ("none",)}.get(self.method, INITS)
        if self.method not in (*METHODS, *REFERENCES):
            raise ConfigError(f"unknown method {self.method!r}; choose from {METHODS + REFERENCES}")
        if self.init not in allowed:
            raise ConfigError(f"method {self.method} takes init {allowed}, got {self.init!r}")
        if self.seed < 0 or self.data_seeds < 1 or self.batch_size < 1 or self.memory < 0:
            raise ConfigError(
                f"need seed >= 0, data_seeds >= 1, batch_size >= 1, memory >= 0; got "
                f"{self.seed}, {self.data_seeds}, {self.batch_size}, {self.memory}"
            )
        if not 0.0 < self.test_fraction < 1.0 or self.guard_m < 0:
            raise ConfigError(
                f"need 0 < test_fraction < 1 and guard_m >= 0, got {self.test_fraction}, "
                f"{self.guard_m}"
            )

    @property
    def online(self) -> bool:
        """An online learner (not a reference)."""
        return self.method in METHODS

    @property
    def n_blocks(self) -> int:
        return max(2, round(1.0 / self.test_fraction))

    @property
    def data_seed(self) -> int:
        """The cache seed of the sample sets this run reads."""
        return self.seed % self.data_seeds

    @property
    def test_block(self) -> int:
        """The held-out block of every set (0-based from the start of the route)."""
        return self.n_blocks - 1 - (self.seed // self.data_seeds) % self.n_blocks

    def data_files(self) -> list[str]:
        """Names of the six cache files this run reads (they carry the environments'
        parameter hash: a changed simulator names other files and makes a stored run stale)."""
        return [_file_name(e, c, self.data_seed, self.samples) for e, c in TASKS]

    def identity(self) -> dict[str, Any]:
        """The fields that decide the result (cache folder and threads do not)."""
        d = dataclasses.asdict(self)
        for k in ("cache", "threads"):
            d.pop(k)
        if not self.online:
            for k in ("lr", "memory", "eru_lambda", "eru_tau", "batch_size"):
                d.pop(k)
        elif self.method != "eru":
            d.pop("eru_lambda")
            d.pop("eru_tau")
        d["data"] = self.data_files()
        d["num_classes"] = NUM_CLASSES
        if self.init == "off" or self.method == "joint":
            from arte.pipeline.config import ArteConfig

            d["offline"] = dataclasses.asdict(ArteConfig().offline)
        return d

    def key(self) -> str:
        """File name stem of this run's result."""
        if not self.online:
            parts = ["terrain", self.method, f"s{self.seed}"]
        else:
            parts = ["terrain", self.method, self.init, f"s{self.seed}", f"lr{self.lr:g}"]
            parts.append(f"m{self.memory}")
            if self.method == "eru":
                parts += [f"lam{self.eru_lambda:g}", f"tau{self.eru_tau:g}"]
        if self.test_fraction != 0.2 or self.guard_m != 1.0:
            parts.append(f"tf{self.test_fraction:g}g{self.guard_m:g}")
        if self.batch_size != 10 and self.online:
            parts.append(f"b{self.batch_size}")
        return "-".join(parts)


@functools.lru_cache(maxsize=64)
def _file_name(env: str, condition: str, seed: int, samples: int) -> str:
    return cache_path("", env, condition, seed, samples).name


def terrain_specs(
    methods: Sequence[str],
    seeds: int | Sequence[int],
    inits: Sequence[str] = INITS,
    references: bool = True,
    **fields: Any,
) -> list[TerrainSpec]:
    """All runs of the study, seed-major (then init, method; the references after each seed's
    online runs). `fields` go to every spec (the online-only ones are ignored by references)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    for m in methods:
        if m not in METHODS:
            raise ConfigError(f"unknown method {m!r}; choose from {METHODS}")
    for i in inits:
        if i not in INITS:
            raise ConfigError(f"unknown init {i!r}; choose from {INITS}")
    out = []
    for s in seed_list:
        out += [TerrainSpec(m, s, i, **fields) for i in inits for m in methods]
        if references:
            out.append(TerrainSpec("joint", s, "random", **fields))
            out.append(TerrainSpec("gbdt", s, "none", **fields))
    return out


# ---- data ------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _tasks(
    cache: str,
    samples: int,
    data_seed: int,
    test_fraction: float,
    block: int,
    guard_m: float,
) -> tuple[TerrainTask, ...]:
    tasks = []
    for env, cond in TASKS:
        path = cache_path(cache, env, cond, data_seed, samples)
        if not path.is_file():
            raise InputError(
                f"sample set {path} is missing: collect it with `arte sim learnability --samples "
                f"{samples} --cache {cache}` (or point --cache at the folder that holds it)"
            )
        s = load_set(path, env, cond, data_seed)
        train, test = block_split(s.xy, test_fraction, block, guard_m)
        n_rest = s.xy.shape[0] - test.size
        if train.size < 1:
            raise InputError(f"{path}: no training samples left after the guard of {guard_m} m")
        tasks.append(
            TerrainTask(
                task_name(env, cond),
                s.patches[train].astype(np.float32),
                s.costs[train].astype(np.float64),
                s.patches[test].astype(np.float32),
                s.costs[test].astype(np.float64),
                int(n_rest - train.size),
            )
        )
    return tuple(tasks)


def load_tasks(spec: TerrainSpec) -> tuple[TerrainTask, ...]:
    """The six tasks of a run (read from the cache once per process)."""
    return _tasks(
        str(spec.cache),
        spec.samples,
        spec.data_seed,
        spec.test_fraction,
        spec.test_block,
        spec.guard_m,
    )


# ---- one run ---------------------------------------------------------------------------------
def _scores(pred: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(accuracy, share within one class)."""
    return float((pred == y).mean()), float((np.abs(pred - y) <= 1).mean())


def run_one(spec: TerrainSpec) -> dict[str, Any]:
    """One run of the study (see the module docstring); returns the JSON-able result."""
    import torch

    from arte.pipeline.arte import make_model, train_offline
    from arte.pipeline.config import ArteConfig
    from arte.supervision.cost import CostBins
    from arte.supervision.generator import Sample

    torch.set_num_threads(spec.threads)
    t_start = time.perf_counter()
    tasks = load_tasks(spec)
    cfg = ArteConfig(seed=spec.seed, num_classes=NUM_CLASSES)
    bins = CostBins.fit(tasks[0].cost_train, NUM_CLASSES)
    y_train = [bins.classify(t.cost_train) for t in tasks]
    y_test = [bins.classify(t.cost_test) for t in tasks]
    n_tasks = len(tasks)
    result: dict[str, Any] = {
        "tasks": [t.name for t in tasks],
        "data_seed": spec.data_seed,
        "test_block": spec.test_block,
        "n_train": [int(t.x_train.shape[0]) for t in tasks],
        "n_test": [int(t.x_test.shape[0]) for t in tasks],
        "guarded": [t.guarded for t in tasks],
        "bins": list(bins.edges),
        "majority_accuracy": [
            float((yt == np.bincount(ya, minlength=NUM_CLASSES).argmax()).mean())
            for ya, yt in zip(y_train, y_test, strict=True)
        ],
    }
    if spec.method == "gbdt":
        from sklearn.ensemble import HistGradientBoostingClassifier
        from threadpoolctl import threadpool_limits

        acc, within, rho = [], [], []
        with threadpool_limits(spec.threads):
            for t, ya, yt in zip(tasks, y_train, y_test, strict=True):
                xa = t.x_train.reshape(len(ya), -1)
                xt = t.x_test.reshape(len(yt), -1)
                cut = int(round(0.8 * len(ya)))  # early stopping on the block's last 20 %
                if np.unique(ya[:cut]).size < 2:  # one class: nothing to boost
                    pred = np.full(len(yt), ya[0], np.int64)
                    level = pred.astype(np.float64)
                else:
                    seen = np.isin(ya[cut:], ya[:cut])  # a class the fit never saw cannot score
                    clf = HistGradientBoostingClassifier(
                        max_iter=GBDT_MAX_ITER, early_stopping=True, random_state=spec.seed
                    )
                    clf.fit(xa[:cut], ya[:cut], X_val=xa[cut:][seen], y_val=ya[cut:][seen])
                    pred = clf.predict(xt).astype(np.int64)
                    level = clf.predict_proba(xt) @ clf.classes_.astype(np.float64)
                a, w = _scores(pred, yt)
                acc.append(a)
                within.append(w)
                rho.append(spearman(level, t.cost_test))
        result |= _reference_result(acc, within, rho)
    else:
        model = make_model(cfg)
        n = cfg.patch_cells
        if spec.method == "joint":
            from arte.learning.learners import Offline

            x = torch.from_numpy(np.concatenate([t.x_train for t in tasks]))
            y = torch.from_numpy(np.concatenate(y_train))
            Offline(model, (3, n, n), NUM_CLASSES, cfg.offline, seed=spec.seed).fit(x, y)
            acc, within, rho = [], [], []
            with torch.no_grad():
                model.eval()
                for t, yt in zip(tasks, y_test, strict=True):
                    probs = torch.softmax(model(torch.from_numpy(t.x_test)), 1).numpy()
                    a, w = _scores(probs.argmax(1), yt)
                    acc.append(a)
                    within.append(w)
                    rho.append(spearman(bins.expected_cost(probs), t.cost_test))
            result |= _reference_result(acc, within, rho)
        else:
            first = 0
            if spec.init == "off":
                t0 = tasks[0]
                off = train_offline(
                    [Sample(p, float(c), 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
                     for p, c in zip(t0.x_train, t0.cost_train, strict=True)],
                    cfg,
                )  # fmt: skip
                if off.bins != bins:  # the same fit of the same costs; a guard, not a choice
                    raise ConfigError(f"Off bins {off.bins} differ from the study's {bins}")
                model.load_state_dict(off.model_state)
                first = 1
            from arte.learning import make_learner

            ocl = dataclasses.replace(
                cfg.ocl,
                lr=spec.lr,
                memory_capacity=spec.memory,
                eru_lambda=spec.eru_lambda,
                eru_tau=spec.eru_tau,
            )
            learner = make_learner(spec.method, model, (3, n, n), NUM_CLASSES, ocl, spec.seed)
            result |= _online(learner, tasks, y_train, y_test, first, spec.batch_size, bins)
            result["online_tasks"] = list(range(first, n_tasks))
    result |= {
        "wall_s": time.perf_counter() - t_start,
        "threads": spec.threads,
        "host": platform.node(),
        "torch": torch.__version__,
    }
    return result


def _nanmean(values: Any) -> float:
    """Mean of the finite values (NaN where none is: a constant prediction has no rank)."""
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else math.nan


def _reference_result(acc: list[float], within: list[float], rho: list[float]) -> dict[str, Any]:
    return {
        "task_accuracy": acc,
        "task_within1": within,
        "task_spearman": rho,
        "final_accuracy": float(np.mean(acc)),
        "final_within1": float(np.mean(within)),
        "final_spearman": _nanmean(rho),
    }


def _online(
    learner: Any,
    tasks: Sequence[TerrainTask],
    y_train: Sequence[np.ndarray],
    y_test: Sequence[np.ndarray],
    first: int,
    batch_size: int,
    bins: Any,
) -> dict[str, Any]:
    """Tasks `first`.. in order, one pass each in stream-order batches; the accuracy,
    within-one-class and Spearman matrices (row i: after task i; rows before `first`: the
    starting model). Spearman: the expected class (`bins.expected_cost`) against C_r."""
    import torch

    n_tasks = len(tasks)
    acc = np.zeros((n_tasks, n_tasks))
    within = np.zeros((n_tasks, n_tasks))
    rho = np.zeros((n_tasks, n_tasks))
    losses: list[list[float]] = []
    penalties, entropies, ces = [], [], []
    train_s, steps, seen = 0.0, 0, 0

    def evaluate(row: int) -> None:
        for j, (t, yt) in enumerate(zip(tasks, y_test, strict=True)):
            probs = learner.predict_proba(torch.from_numpy(t.x_test)).numpy()
            acc[row, j], within[row, j] = _scores(probs.argmax(1), yt)
            rho[row, j] = spearman(bins.expected_cost(probs), t.cost_test)

    for i in range(n_tasks):
        if i >= first:
            t0 = time.perf_counter()
            x, y = torch.from_numpy(tasks[i].x_train), torch.from_numpy(y_train[i])
            task_losses = []
            for k in range(0, x.shape[0], batch_size):
                st = learner.observe(x[k : k + batch_size], y[k : k + batch_size])
                steps += 1
                task_losses.append(st.loss)
                ces.append(st.ce)
                penalties.append(st.penalty)
                entropies.append(st.entropy)
            seen += x.shape[0]
            train_s += time.perf_counter() - t0
            losses.append(task_losses)
        evaluate(i)
    return {
        "accuracy_matrix": acc.tolist(),
        "within1_matrix": within.tolist(),
        "final_accuracy": float(acc[-1].mean()),
        "final_within1": float(within[-1].mean()),
        "spearman_matrix": rho.tolist(),
        "final_spearman": _nanmean(rho[-1]),
        "forgetting": forgetting(acc),
        "task_accuracy": acc[-1].tolist(),
        "task_spearman": rho[-1].tolist(),
        "steps": steps,
        "samples_per_s": seen / train_s if train_s > 0 else math.nan,
        "train_s": train_s,
        "mean_loss_per_task": [float(np.mean(v)) for v in losses],
        "mean_ce": float(np.mean(ces)),
        "mean_penalty": float(np.mean(penalties)),
        "mean_entropy": float(np.mean(entropies)),
    }


# ---- the sweep -------------------------------------------------------------------------------
def store(out_dir: str | os.PathLike[str]) -> ResultStore:
    """The result store of a study folder: `runs/<key>.json`."""
    return ResultStore(Path(out_dir) / "runs", version=RESULT_VERSION)


def run_study(
    specs: Sequence[TerrainSpec],
    out_dir: str | os.PathLike[str],
    workers: int = 1,
    ray_address: str | None = None,
    command: str = "",
    progress: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run the specs not yet stored in `out_dir` on the sweep engine, rewriting the report after
    each; returns every stored result by key. Every needed sample set is read first (a missing
    one fails here, before any run). Raises `SweepError` at the end if some runs failed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for spec in specs:
        load_tasks(spec)
    st = store(out)
    results = st.finished(specs)
    write_terrain_report(results, out, command)

    def done(spec: TerrainSpec, res: dict[str, Any]) -> None:
        results[spec.key()] = res
        write_terrain_report(results, out, command)

    final = run_specs(
        specs,
        run_one,
        st,
        workers=workers,
        ray_address=ray_address,
        progress=progress,
        on_result=done,
        label=lambda spec, res: f"{spec.key()}: {res['final_accuracy']:.3f}",
    )
    write_terrain_report(final, out, command)
    return final


# ---- the report ------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Entry:
    """A stored run as the report helpers see it (they need key(), method, seed, init)."""

    key_: str
    method: str
    seed: int
    init: str

    def key(self) -> str:
        return self.key_


def _entries(results: dict[str, dict[str, Any]]) -> list[_Entry]:
    order = {m: i for i, m in enumerate((*METHODS, *REFERENCES))}
    ents = [
        _Entry(k, r["spec"]["method"], int(r["spec"]["seed"]), r["spec"]["init"])
        for k, r in results.items()
    ]
    return sorted(ents, key=lambda e: (INITS.index(e.init) if e.init in INITS else 9,
                                       order.get(e.method, 99), e.seed))  # fmt: skip


def _init_label(e: Any) -> str:
    return INIT_LABELS.get(e.init, e.init)


def _stats(values: Sequence[float], scale: float = 100.0) -> dict[str, Any]:
    """Mean, sample std and n of `values` × `scale` (100: fractions as %); NaNs left out."""
    arr = scale * np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return {
        "mean": float(arr.mean()) if arr.size else math.nan,
        "std": float(arr.std(ddof=1)) if arr.size > 1 else math.nan,
        "n": int(arr.size),
    }


def _task_means(runs: Sequence[dict[str, Any]], field: str, scale: float = 100.0) -> list[float]:
    """Per task, the mean over `runs` of `field` (a list per run) × `scale`."""
    return [_stats(v, scale)["mean"] for v in zip(*(r[field] for r in runs), strict=True)]


def summarize(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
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
            rs = [results[e.key()] for e in sub if e.method == m]
            per[m] = {
                metric: _stats([r[metric] for r in rs])
                for metric in ("final_accuracy", "forgetting", "final_within1")
            }
            per[m]["task_accuracy"] = _task_means(rs, "task_accuracy")
            per[m]["task_spearman"] = _task_means(rs, "task_spearman", 1.0)
            per[m]["final_spearman"] = _stats([r["final_spearman"] for r in rs], 1.0)
            per[m]["samples_per_s"] = float(np.mean([r["samples_per_s"] for r in rs]))
            per[m]["mean_penalty"] = float(np.mean([r["mean_penalty"] for r in rs]))
            per[m]["mean_ce"] = float(np.mean([r["mean_ce"] for r in rs]))
            per[m]["seeds"] = sorted(e.seed for e in sub if e.method == m)
        out["methods"][init] = per
        paired: dict[str, Any] = {}
        for metric in ("final_accuracy", "forgetting"):
            diffs = paired_differences(sub, results, _init_label, metric)
            paired[metric] = {}
            for other, by_cell in diffs.items():
                d = np.asarray([v for vs in by_cell.values() for v in vs])
                paired[metric][other] = {
                    "diffs": d.tolist(),
                    "mean": float(d.mean()) if d.size else math.nan,
                    "se": float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else math.nan,
                    "n": int(d.size),
                }
        out["paired"][init] = paired
    majority: dict[int, dict[str, Any]] = {}  # the same for every run of a seed
    for e in ents:
        majority.setdefault(e.seed, {"task_accuracy": results[e.key()]["majority_accuracy"]})
    for ref in (*REFERENCES, "majority"):
        if ref == "majority":
            rs = list(majority.values())
        else:
            rs = [results[e.key()] for e in ents if e.method == ref]
        if not rs:
            continue
        out["references"][ref] = {
            "final_accuracy": _stats([float(np.mean(r["task_accuracy"])) for r in rs]),
            "task_accuracy": _task_means(rs, "task_accuracy"),
        }
        if ref != "majority":
            out["references"][ref]["final_spearman"] = _stats(
                [r["final_spearman"] for r in rs], 1.0
            )
            out["references"][ref]["task_spearman"] = _task_means(rs, "task_spearman", 1.0)
    return out


def _task_short(name: str) -> str:
    env, cond = name.split("-")
    return f"{env[-1]}{'off' if cond == 'offline' else 'on'}"


def accuracy_figure(results: dict[str, dict[str, Any]], path: str | Path) -> Path | None:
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
    names = results[ents[0].key()]["tasks"]
    short = [_task_short(n) for n in names]
    fig, axes = plt.subplots(
        len(inits), len(methods), figsize=(2.9 * len(methods), 2.9 * len(inits)), squeeze=False
    )
    mats = {
        (i, m): np.mean(
            [results[e.key()]["accuracy_matrix"] for e in ents if (e.init, e.method) == (i, m)],
            axis=0,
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


def render_report(results: dict[str, dict[str, Any]], command: str = "") -> str:
    """terrain_ocl.md: Table III's layout (methods × init, mean (std) over seeds), paired
    differences ERU − each method by seed, per-task accuracies beside the references."""
    ents = _entries(results)
    online = [e for e in ents if e.method in METHODS]
    summ = summarize(results)
    seeds = sorted({e.seed for e in ents})
    any_run = results[ents[0].key()] if ents else None
    names = any_run["tasks"] if any_run else [task_name(e, c) for e, c in TASKS]
    rates = {float(results[e.key()]["spec"].get("lr", 0.1)) for e in online}
    lr_txt = " / ".join(f"{v:g}" for v in sorted(rates)) or "—"
    lines = [
        "# ERU on its own ground: FT, ER, MIR, ERU on the self-supervised terrain stream",
        "",
        "Six domain-incremental tasks in driving order, "
        + ", ".join(f"`{n}`" for n in names)
        + "; labels = the 10 C_r classes, binned once on task 0's training costs. Each task's "
        "test set is one contiguous block of its route (20 %; training samples within 1 m of it "
        "dropped); seeds 0-2 read cache seeds 0-2 and hold out the last block, seeds 3-4 read "
        "cache seeds 0-1 and hold out the block before it. One pass per task in stream-order "
        f"batches of 10; SGD lr {lr_txt}, memory 500, ERU λ 1e-4, τ 2. *from Off*: the Off model "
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
    lines += [
        "",
        "Command (re-run it to complete or resume; finished runs are skipped):",
        "",
        "```sh",
        command,
        "```",
        "",
    ]
    return "\n".join(lines)


def write_terrain_report(
    results: dict[str, dict[str, Any]], out: str | os.PathLike[str], command: str = ""
) -> Path:
    """Rewrite `terrain_ocl.md`, `terrain_ocl.json` (the summary and every run) and
    `terrain_ocl.png` (the accuracy matrices) in `out` from the stored results; returns the
    Markdown path."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    md = folder / "terrain_ocl.md"
    atomic_write_text(md, render_report(results, command))
    payload = {
        "command": command,
        "tasks": [task_name(e, c) for e, c in TASKS],
        "finished_runs": len(results),
        "summary": summarize(results),
        "runs": [results[e.key()] for e in _entries(results)],
    }
    atomic_write_text(folder / "terrain_ocl.json", json.dumps(json_safe(payload), indent=1))
    accuracy_figure(results, folder / "terrain_ocl.png")
    return md


__all__ = [
    "INITS",
    "METHODS",
    "REFERENCES",
    "TASKS",
    "TerrainSpec",
    "TerrainTask",
    "accuracy_figure",
    "block_split",
    "load_tasks",
    "render_report",
    "run_one",
    "run_study",
    "store",
    "summarize",
    "terrain_specs",
    "write_terrain_report",
]
