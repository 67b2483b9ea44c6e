"""The Table III runner: one run = one (dataset, corruption, memory, method, seed) stream.

Each run trains a fresh Reduced ResNet18 online through a 10-task domain-incremental stream and
evaluates every task's test set after every task (the accuracy matrix). The sweep runs on the
shared engine (`arte.experiments.sweep`): `RunSpec` is its spec, `run_one` its run function, and
the store is `runs/<key>.json` in the output folder, so an interrupted sweep resumes where it
stopped and a stored run of other settings under the same key is recomputed. After every
finished run the sweep rewrites `table3_<dataset>.md` and `results.json` from the finished runs
of the requested sweep.

Runs go out as Ray tasks (a local cluster of `workers` CPUs, or an existing cluster at
`ray_address`); `workers = 1` runs them in-process, one after another. Sweep order is
seed-major (every cell of the table gets seed 0 before any gets seed 1), so a partial sweep
covers the whole table with its first seeds.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arte.core.errors import ConfigError, DatasetError
from arte.core.io import atomic_write_text
from arte.core.limits import check_int, check_number, check_seed, check_threads
from arte.experiments.data.stats import paired_table, pooled_lines
from arte.experiments.ocl.datasets import (
    Core50NI,
    LabelledImages,
    load_core50_ni,
    load_mini_imagenet,
    load_mnist5k,
)
from arte.experiments.ocl.stream import DomainIncrementalStream, build_stream, stream_from_core50
from arte.experiments.sweep import ResultStore
from arte.experiments.sweep import run_sweep as run_specs
from arte.learning.config import MAX_MEMORY_CAPACITY
from arte.learning.learners import ONLINE_LEARNERS

RESULT_VERSION = 1
DATASETS = ("mnist5k", "mini_imagenet", "core50_ni")
METHODS = tuple(ONLINE_LEARNERS)  # ft, er, mir, eru


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One benchmark run. Hyperparameters default to docs/learning.md's tuned values.

    Attributes:
        dataset: 'mnist5k', 'mini_imagenet' or 'core50_ni' (the last two read `data_root`).
        corruption: 'noise', 'blur' or 'occlusion' ('none' for core50_ni, whose domains are
            natural).
        memory: reservoir capacity in examples.
        method: 'ft', 'er', 'mir' or 'eru'.
        seed: seed of the task split, the stream order, the corruption and the model init.
        lr: SGD learning rate.
        eru_lambda, eru_tau: ERU's λ and τ (ignored by the other methods).
        max_tasks: train/evaluate only the first tasks (None: all 10); the tuning protocol uses 2.
        nf: width of Reduced ResNet18 (20 as in Mai et al.; smaller only for quick checks).
        train_per_task, test_per_task: keep only the first n images of each task (None: all;
            for quick checks).
        batch_size: incoming batch (10); memory batch and MIR subsample are OCLConfig's (10, 50).
        device: torch device ('cpu' or 'cuda').
        threads: torch intra-op threads of the run.
        data_root: folder of dataset files (mini_imagenet only).
        channels_last: run the model in torch's channels-last memory format (opt-in: faster
            convolutions on some CPUs, BENCHMARKS.md; the learner keeps the contiguous format,
            with a warning, where a convolution would reach 1 × 1, which crashed oneDNN). Same
            results up to float rounding: part of the key (`-cl`) only when set.
    """

    dataset: str
    corruption: str
    memory: int
    method: str
    seed: int
    lr: float = 0.03
    eru_lambda: float = 1e-4
    eru_tau: float = 2.0
    max_tasks: int | None = None
    nf: int = 20
    train_per_task: int | None = None
    test_per_task: int | None = None
    batch_size: int = 10
    device: str = "cpu"
    threads: int = 1
    data_root: str | None = None
    channels_last: bool = False

    def __post_init__(self) -> None:
        o = "RunSpec"
        check_int(o, "memory", self.memory, 0, MAX_MEMORY_CAPACITY)
        check_seed(o, "seed", self.seed)
        check_number(o, "lr", self.lr, lo=0, lo_open=True, hi=100.0)
        check_number(o, "eru_lambda", self.eru_lambda, lo=0, hi=1e6)
        check_number(o, "eru_tau", self.eru_tau, lo=0, lo_open=True, hi=1e6)
        if self.max_tasks is not None:
            check_int(o, "max_tasks", self.max_tasks, 1, 10_000)
        check_int(o, "nf", self.nf, 1, 4096)
        for name in ("train_per_task", "test_per_task"):
            if getattr(self, name) is not None:
                check_int(o, name, getattr(self, name), 1, 10_000_000)
        check_int(o, "batch_size", self.batch_size, 1, 100_000)
        check_threads(o, "threads", self.threads)

    def identity(self) -> dict[str, Any]:
        """The fields that decide the result (device, threads and data_root do not)."""
        d = dataclasses.asdict(self)
        for k in ("device", "threads", "data_root"):
            d.pop(k)
        if self.method != "eru":
            d.pop("eru_lambda")
            d.pop("eru_tau")
        for k in ("nf", "train_per_task", "test_per_task", "channels_last"):  # when changed
            if d[k] == RunSpec.__dataclass_fields__[k].default:
                d.pop(k)
        return d

    def key(self) -> str:
        """File name stem of this run's result."""
        parts = [self.dataset, self.corruption, f"m{self.memory}", self.method, f"s{self.seed}"]
        parts.append(f"lr{self.lr:g}")
        if self.method == "eru":
            parts += [f"lam{self.eru_lambda:g}", f"tau{self.eru_tau:g}"]
        if self.max_tasks is not None:
            parts.append(f"T{self.max_tasks}")
        if self.nf != 20:
            parts.append(f"nf{self.nf}")
        if self.train_per_task is not None or self.test_per_task is not None:
            parts.append(f"n{self.train_per_task}x{self.test_per_task}")
        if self.channels_last:
            parts.append("cl")
        return "-".join(parts)


@functools.lru_cache(maxsize=2)
def _load(dataset: str, data_root: str | None) -> LabelledImages | Core50NI:
    if dataset == "core50_ni":
        if data_root is None:
            raise ConfigError("core50_ni needs --data-root (the folder of core50_imgs.npz etc.)")
        return load_core50_ni(data_root)
    if dataset == "mnist5k":
        return load_mnist5k()
    if dataset == "mini_imagenet":
        if data_root is None:
            raise ConfigError("mini_imagenet needs --data-root (the folder of its pickles)")
        return load_mini_imagenet(data_root)
    raise ConfigError(f"unknown dataset {dataset!r}; choose one of {DATASETS}")


def load_stream(spec: RunSpec) -> DomainIncrementalStream:
    """The stream of a run (deterministic in its seed)."""
    data = _load(spec.dataset, spec.data_root)
    if isinstance(data, Core50NI):
        if spec.corruption != "none":
            raise ConfigError(
                f"core50_ni has natural domains: use --corruption none, not {spec.corruption!r}"
            )
        stream = stream_from_core50(data, spec.max_tasks)
    else:
        stream = build_stream(data, spec.corruption, spec.seed, max_tasks=spec.max_tasks)
    if spec.train_per_task is None and spec.test_per_task is None:
        return stream
    a, b = spec.train_per_task, spec.test_per_task
    tasks = tuple(
        dataclasses.replace(
            t,
            x_train=t.x_train[:a],
            y_train=t.y_train[:a],
            x_test=t.x_test[:b],
            y_test=t.y_test[:b],
        )
        for t in stream.tasks
    )
    return dataclasses.replace(stream, tasks=tasks)


def forgetting(acc: np.ndarray) -> float:
    """Mean forgetting of a `(T, T)` accuracy matrix (row i: after task i, column j: task j):
    for each j < T - 1, the best accuracy on j after having learned it, max over l in
    [j, T - 1) of acc[l, j], minus the final acc[T - 1, j]. 0 for T = 1."""
    t = acc.shape[0]
    if t < 2:
        return 0.0
    return float(np.mean([acc[j : t - 1, j].max() - acc[t - 1, j] for j in range(t - 1)]))


def run_one(spec: RunSpec, out_dir: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Run one stream; returns the result dict and writes `runs/<key>.json` if `out_dir`."""
    import torch

    from arte.learning import OCLConfig, ReducedResNet18, make_learner

    torch.set_num_threads(spec.threads)
    stream = load_stream(spec)
    config = OCLConfig(
        lr=spec.lr,
        memory_capacity=spec.memory,
        eru_lambda=spec.eru_lambda,
        eru_tau=spec.eru_tau,
        channels_last=spec.channels_last,
    )
    torch.manual_seed(spec.seed)
    model = ReducedResNet18(stream.num_classes, in_channels=stream.example_shape[0], nf=spec.nf)
    learner = make_learner(
        spec.method, model, stream.example_shape, stream.num_classes, config, spec.seed, spec.device
    )
    rng = np.random.default_rng([spec.seed, 7])
    n_tasks = len(stream.tasks)
    acc = np.zeros((n_tasks, n_tasks))
    train_s = 0.0
    steps = 0
    losses, penalties, entropies = [], [], []
    t_start = time.perf_counter()
    for i, task in enumerate(stream.tasks):
        t0 = time.perf_counter()
        for xb, yb in task.batches(spec.batch_size, rng):
            st = learner.observe(torch.from_numpy(xb), torch.from_numpy(yb))
            steps += 1
            losses.append(st.loss)
            penalties.append(st.penalty)
            entropies.append(st.entropy)
        train_s += time.perf_counter() - t0
        for j, test in enumerate(stream.tasks):
            pred = learner.predict(torch.from_numpy(test.x_test)).numpy()
            acc[i, j] = float((pred == test.y_test).mean())
    result = {
        "version": RESULT_VERSION,
        "key": spec.key(),
        "spec": spec.identity(),
        "final_accuracy": float(acc[-1].mean()),
        "accuracy_matrix": acc.tolist(),
        "forgetting": forgetting(acc),
        "samples_per_s": stream.n_train / train_s if train_s > 0 else math.nan,
        "train_s": train_s,
        "wall_s": time.perf_counter() - t_start,
        "steps": steps,
        "mean_loss_last_task": float(np.mean(losses[-len(losses) // n_tasks :])),
        "mean_penalty": float(np.mean(penalties)),
        "mean_entropy": float(np.mean(entropies)),
        "device": spec.device,
        "threads": spec.threads,
        "host": platform.node(),
        "torch": torch.__version__,
    }
    if out_dir is not None:
        store(out_dir).save(spec, result)
    return result


def store(out_dir: str | os.PathLike[str]) -> ResultStore:
    """The result store of a sweep folder: `runs/<key>.json`."""
    return ResultStore(Path(out_dir) / "runs", version=RESULT_VERSION)


def sweep_specs(
    dataset: str,
    corruptions: Sequence[str],
    memories: Sequence[int],
    methods: Sequence[str],
    seeds: int | Sequence[int],
    **fields: Any,
) -> list[RunSpec]:
    """All runs of a sweep in seed-major order (then corruption, memory, method)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    for m in methods:
        if m not in METHODS:
            raise ConfigError(f"unknown method {m!r}; choose from {METHODS}")
    return [
        RunSpec(dataset, c, mem, m, s, **fields)
        for s in seed_list
        for c in corruptions
        for mem in memories
        for m in methods
    ]


def finished(out_dir: Path, specs: Sequence[RunSpec]) -> dict[str, dict[str, Any]]:
    """Results of the runs of `specs` already in `out_dir`, by key (unreadable files and runs
    stored for other settings left out)."""
    return store(out_dir).finished(specs)


def _cell(values: list[float]) -> str:
    if not values:
        return "—"
    pct = 100.0 * np.asarray(values)
    if len(pct) == 1:
        return f"{pct[0]:.2f} (n=1)"
    return f"{pct.mean():.2f} ({pct.std(ddof=1):.2f}) n={len(pct)}"


def table3_cell(spec: Any) -> str:
    """The column of a Table III run: its corruption and memory."""
    return f"{spec.corruption} {spec.memory}"


def metric_rows(
    specs: Sequence[Any],
    results: dict[str, dict[str, Any]],
    metric: str,
    cell: Callable[[Any], str] = table3_cell,
    header: str = "Method",
) -> list[str]:
    """Markdown table of `metric` (a fraction, shown in %): methods as rows, the cells
    (`cell(spec)`, in order of first appearance) as columns, mean (sample std) over the
    finished seeds, n = number of finished seeds. Specs need `key()` and `method`; any study's
    specs do (Table III's, the terrain study's)."""
    cells = list(dict.fromkeys(cell(s) for s in specs))
    methods = list(dict.fromkeys(s.method for s in specs))
    rows = [
        f"| {header} | " + " | ".join(cells) + " |",
        "|---|" + "---|" * len(cells),
    ]
    for meth in methods:
        values = [
            _cell([
                results[s.key()][metric]
                for s in specs
                if s.method == meth and cell(s) == c and s.key() in results
            ])
            for c in cells
        ]  # fmt: skip
        rows.append(f"| {meth.upper()} | " + " | ".join(values) + " |")
    return rows


def render_table(specs: Sequence[RunSpec], results: dict[str, dict[str, Any]], command: str) -> str:
    """Markdown table laid out like the paper's Table III: methods as rows, corruption ×
    memory as columns, final accuracy (%) averaged over all tasks' test sets, mean (sample std)
    over the finished seeds, n = number of finished seeds."""
    seeds = sorted({s.seed for s in specs})
    dataset = specs[0].dataset if specs else "?"
    lines = [
        f"# Table III on {dataset}: final accuracy (%) over all tasks' test sets",
        "",
        f"Runs finished: {len(results)} of {len(specs)} "
        f"(seeds requested: {len(seeds)}; each cell shows mean (sample std) over its n seeds).",
        "",
    ]
    lines += metric_rows(specs, results, "final_accuracy")
    lines += ["", "Mean forgetting (%, lower is better):", ""]
    lines += metric_rows(specs, results, "forgetting")
    lines += paired_lines(specs, results)
    sps: dict[str, list[float]] = {}
    for s in specs:
        if s.key() in results:
            sps.setdefault(s.method, []).append(results[s.key()]["samples_per_s"])
    if sps:
        lines += ["", "Training speed, samples/s (mean over finished runs, 1 thread per run):", ""]
        lines += [f"- {m.upper()}: {np.mean(v):.1f}" for m, v in sps.items()]
    lines += [
        "",
        "Command (re-run it to complete or resume the sweep; finished runs are skipped):",
        "",
        "```sh",
        command,
        "```",
        "",
    ]
    return "\n".join(lines)


def _paired_values(
    specs: Sequence[Any],
    results: dict[str, dict[str, Any]],
    cell: Callable[[Any], str],
    metric: str,
) -> tuple[list[str], dict[tuple[str, int, str], float], list[str], list[int]]:
    """(methods, {(cell, seed, method): 100 x metric} of the finished runs, cells, seeds)."""
    methods = list(dict.fromkeys(s.method for s in specs))
    value = {
        (cell(s), s.seed, s.method): 100.0 * results[s.key()][metric]
        for s in specs
        if s.key() in results
    }
    cells = list(dict.fromkeys(cell(s) for s in specs))
    seeds = sorted({s.seed for s in specs})
    return methods, value, cells, seeds


def paired_differences(
    specs: Sequence[Any],
    results: dict[str, dict[str, Any]],
    cell: Callable[[Any], str] = table3_cell,
    metric: str = "final_accuracy",
) -> dict[str, dict[str, list[float]]]:
    """The last method minus each other one, in points of `metric`, paired by (cell, seed)
    (same initial weights and stream): `{other method: {cell: [difference per seed, in seed
    order]}}`, only the seeds both finished. Specs need `key()`, `method` and `seed`."""
    methods, value, cells, seeds = _paired_values(specs, results, cell, metric)
    if len(methods) < 2:
        return {}
    new = methods[-1]
    return {
        m: {
            c: [
                value[(c, seed, new)] - value[(c, seed, m)]
                for seed in seeds
                if (c, seed, new) in value and (c, seed, m) in value
            ]
            for c in cells
        }
        for m in methods[:-1]
    }


def paired_lines(
    specs: Sequence[Any],
    results: dict[str, dict[str, Any]],
    cell: Callable[[Any], str] = table3_cell,
    metric: str = "final_accuracy",
    what: str = "final accuracy",
) -> list[str]:
    """Markdown: the last method against each other one, paired by (cell, seed) (same initial
    weights and stream), difference of `metric` (`what` names it) in points: per cell, and over
    all pairs with its standard error and the pairs each side won."""
    methods, acc, cells, seeds = _paired_values(specs, results, cell, metric)
    if len(methods) < 2:
        return []
    new = methods[-1]
    rows, every = paired_table(acc, new, methods[:-1], cells, seeds)
    out = [
        "",
        f"Paired by seed: {new.upper()}'s {what} minus each other method's (points; "
        "mean over the seeds both finished, n = pairs):",
        "",
        *rows,
        "",
    ]
    return out + pooled_lines(every, new, "points")


def write_summary(
    out_dir: Path, specs: Sequence[RunSpec], results: dict[str, dict[str, Any]], command: str
) -> Path:
    """Rewrite `table3_<dataset>.md` and `results.json` from the finished runs."""
    dataset = specs[0].dataset if specs else "none"
    table = out_dir / f"table3_{dataset}.md"
    atomic_write_text(table, render_table(specs, results, command))
    payload = {
        "command": command,
        "total_runs": len(specs),
        "finished_runs": len(results),
        "runs": [results[s.key()] for s in specs if s.key() in results],
    }
    atomic_write_text(out_dir / "results.json", json.dumps(payload, indent=1))
    return table


def run_sweep(
    specs: Sequence[RunSpec],
    out_dir: str | os.PathLike[str],
    workers: int = 1,
    ray_address: str | None = None,
    command: str = "",
    progress: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run the specs not yet finished in `out_dir` on the sweep engine; returns all finished
    results by key. `progress` shows the engine's progress bar (last run's key and final
    accuracy). Raises `SweepError` at the end if some runs failed (the others are stored)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    for s in specs:  # fail early on bad datasets, before hours of compute
        if s.dataset not in DATASETS:
            raise ConfigError(f"unknown dataset {s.dataset!r}; choose one of {DATASETS}")
    results = finished(out, specs)
    write_summary(out, specs, results, command)
    todo = [s for s in specs if s.key() not in results]
    if todo:
        _load(todo[0].dataset, todo[0].data_root)  # a missing dataset fails here, not in a worker

    def done(spec: RunSpec, res: dict[str, Any]) -> None:
        results[spec.key()] = res
        write_summary(out, specs, results, command)

    return run_specs(
        specs,
        run_one,
        store(out),
        workers=workers,
        ray_address=ray_address,
        progress=progress,
        on_result=done,
        label=lambda spec, res: f"{spec.key()}: {res['final_accuracy']:.3f}",
    )


__all__ = [
    "DATASETS",
    "METHODS",
    "DatasetError",
    "RunSpec",
    "finished",
    "forgetting",
    "load_stream",
    "metric_rows",
    "paired_differences",
    "paired_lines",
    "render_table",
    "run_one",
    "run_sweep",
    "store",
    "sweep_specs",
    "table3_cell",
    "write_summary",
]
