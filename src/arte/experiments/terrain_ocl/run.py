"""One run of the terrain study: its six tasks from the sample-set cache, split into blocks of
the route, and the run function the sweep engine calls; `run_study` runs a sweep of them on the
engine as a `Study` (store, run function, progress tag, report)."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arte.core.errors import ConfigError, InputError
from arte.core.threads import set_threads
from arte.experiments.ocl.run import forgetting
from arte.experiments.terrain_ocl.records import OnlineScores, ReferenceScores, TerrainRun
from arte.experiments.terrain_ocl.report import write_terrain_report
from arte.experiments.terrain_ocl.spec import (
    GBDT_MAX_ITER,
    NUM_CLASSES,
    RESULT_VERSION,
    TASKS,
    TerrainSpec,
    task_name,
)
from arte.metrics.stats import finite_mean, spearman
from arte.runners.samples import cache_path, load_set
from arte.sweep import Result, ResultStore, Standing

if TYPE_CHECKING:
    from arte.learning.learners import OnlineLearner
    from arte.pipeline.config import ArteConfig
    from arte.supervision.cost import CostBins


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


def run_one(spec: TerrainSpec) -> Result:
    """One run of the study (see the package docstring); returns its `TerrainRun` as JSON."""
    return run_record(spec).to_json()


def run_record(spec: TerrainSpec) -> TerrainRun:
    """One run of the study (see the package docstring), as its typed record.

    The C_r bins are fitted once on task 0's training costs: by `train_offline` when the run
    starts from the Off model (its bins are the study's), else here."""
    import torch

    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import train_offline
    from arte.supervision.cost import CostBins
    from arte.supervision.generator import Sample

    set_threads(torch_threads=spec.threads)
    t_start = time.perf_counter()
    tasks = load_tasks(spec)
    cfg = ArteConfig(seed=spec.seed, num_classes=NUM_CLASSES)
    off = None
    if spec.online and spec.init == "off":
        t0 = tasks[0]
        off = train_offline(
            [Sample(p, float(c), 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
             for p, c in zip(t0.x_train, t0.cost_train, strict=True)],
            cfg,
        )  # fmt: skip
    bins = off.bins if off is not None else CostBins.fit(tasks[0].cost_train, NUM_CLASSES)
    y_train = [bins.classify(t.cost_train) for t in tasks]
    y_test = [bins.classify(t.cost_test) for t in tasks]
    scores: ReferenceScores | OnlineScores
    if spec.method == "gbdt":
        scores = _gbdt(spec, tasks, y_train, y_test)
    elif spec.method == "joint":
        scores = _joint(spec, cfg, tasks, y_train, y_test, bins)
    else:
        from arte.learning import make_learner
        from arte.pipeline.offline import make_model

        model = make_model(cfg)
        first = 0
        if off is not None:  # task 0 counts as learned by the Off model's fit
            model.load_state_dict(off.model_state)
            first = 1
        ocl = dataclasses.replace(
            cfg.ocl,
            lr=spec.lr,
            memory_capacity=spec.memory,
            eru_lambda=spec.eru_lambda,
            eru_tau=spec.eru_tau,
        )
        n = cfg.patch_cells
        learner = make_learner(spec.method, model, (3, n, n), NUM_CLASSES, ocl, spec.seed)
        scores = _online(learner, tasks, y_train, y_test, first, spec.batch_size, bins)
    return TerrainRun(
        tasks=tuple(t.name for t in tasks),
        data_seed=spec.data_seed,
        test_block=spec.test_block,
        n_train=tuple(int(t.x_train.shape[0]) for t in tasks),
        n_test=tuple(int(t.x_test.shape[0]) for t in tasks),
        guarded=tuple(t.guarded for t in tasks),
        bins=tuple(float(e) for e in bins.edges),
        majority_accuracy=tuple(
            float((yt == np.bincount(ya, minlength=NUM_CLASSES).argmax()).mean())
            for ya, yt in zip(y_train, y_test, strict=True)
        ),
        scores=scores,
        wall_s=time.perf_counter() - t_start,
        threads=spec.threads,
        host=platform.node(),
        torch=torch.__version__,
    )


def _reference(acc: list[float], within: list[float], rho: list[float]) -> ReferenceScores:
    return ReferenceScores(
        task_accuracy=tuple(acc),
        task_within1=tuple(within),
        task_spearman=tuple(rho),
        final_accuracy=float(np.mean(acc)),
        final_within1=float(np.mean(within)),
        final_spearman=finite_mean(rho),
    )


def _gbdt(
    spec: TerrainSpec,
    tasks: Sequence[TerrainTask],
    y_train: Sequence[np.ndarray],
    y_test: Sequence[np.ndarray],
) -> ReferenceScores:
    """The gbdt reference: a HistGradientBoostingClassifier per task on its own flattened
    training patches, early-stopped on the block's last 20 %."""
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
    return _reference(acc, within, rho)


def _joint(
    spec: TerrainSpec,
    cfg: ArteConfig,
    tasks: Sequence[TerrainTask],
    y_train: Sequence[np.ndarray],
    y_test: Sequence[np.ndarray],
    bins: CostBins,
) -> ReferenceScores:
    """The joint reference: the model trained offline on the union of all training blocks."""
    import torch

    from arte.learning.learners import Offline
    from arte.pipeline.offline import make_model

    model = make_model(cfg)
    n = cfg.patch_cells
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
    return _reference(acc, within, rho)


def _online(
    learner: OnlineLearner,
    tasks: Sequence[TerrainTask],
    y_train: Sequence[np.ndarray],
    y_test: Sequence[np.ndarray],
    first: int,
    batch_size: int,
    bins: CostBins,
) -> OnlineScores:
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
    return OnlineScores(
        accuracy_matrix=tuple(tuple(r) for r in acc.tolist()),
        within1_matrix=tuple(tuple(r) for r in within.tolist()),
        final_accuracy=float(acc[-1].mean()),
        final_within1=float(within[-1].mean()),
        spearman_matrix=tuple(tuple(r) for r in rho.tolist()),
        final_spearman=finite_mean(rho[-1]),
        forgetting=forgetting(acc),
        task_accuracy=tuple(acc[-1].tolist()),
        task_spearman=tuple(rho[-1].tolist()),
        steps=steps,
        samples_per_s=seen / train_s if train_s > 0 else math.nan,
        train_s=train_s,
        mean_loss_per_task=tuple(float(np.mean(v)) for v in losses),
        mean_ce=float(np.mean(ces)),
        mean_penalty=float(np.mean(penalties)),
        mean_entropy=float(np.mean(entropies)),
        online_tasks=tuple(range(first, n_tasks)),
    )


# ---- the study -------------------------------------------------------------------------------
def store(out_dir: str | os.PathLike[str]) -> ResultStore:
    """The result store of a study folder: `runs/<key>.json`."""
    return ResultStore(Path(out_dir) / "runs", version=RESULT_VERSION)


@dataclass(frozen=True, slots=True)
class TerrainStudy:
    """The terrain study on the sweep engine (`arte.sweep.Study`): its store and
    report in `out`, `command` written into the report."""

    out: Path
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`."""
        return store(self.out)

    def prepare(self, specs: Sequence[TerrainSpec]) -> None:
        """Every sample set the runs need is read first: a missing one fails here, before any
        run (InputError naming the command that collects it)."""
        for spec in specs:
            load_tasks(spec)

    def run_fn(self) -> Callable[[TerrainSpec], Result]:
        """`run_one`, looked up when the sweep starts."""
        return run_one

    def label(self, spec: TerrainSpec, record: Result) -> str:
        """'<key>: <final accuracy>'."""
        return f"{spec.key()}: {record['final_accuracy']:.3f}"

    def write_report(self, standing: Standing) -> None:
        """Rewrite terrain_ocl.md / .json / .png from the stored runs."""
        write_terrain_report(standing.results, self.out, self.command, standing)


__all__ = [
    "TerrainStudy",
    "TerrainTask",
    "block_split",
    "load_tasks",
    "run_one",
    "run_record",
    "store",
]
