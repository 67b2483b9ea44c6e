"""One Table III run, and the sweep: one run = one (dataset, corruption, memory, method, seed)
stream.

Each run trains a fresh Reduced ResNet18 online through a 10-task domain-incremental stream and
evaluates every task's test set after every task (the accuracy matrix). The sweep runs on the
shared engine (`arte.sweep`) as a `Study`: `RunSpec` is its spec, `run_one` its run
function, and the store is `runs/<key>.json` in the output folder, so an interrupted sweep
resumes where it stopped and a stored run of other settings under the same key is recomputed.
After every finished run the sweep rewrites `table3_<dataset>.md` and `results.json` from the
finished runs of the requested sweep (`ocl.report`).

Runs go out as Ray tasks (a local cluster of `workers` CPUs, or an existing cluster at
`ray_address`); `workers = 1` runs them in-process, one after another. Sweep order is
seed-major (every cell of the table gets seed 0 before any gets seed 1), so a partial sweep
covers the whole table with its first seeds.
"""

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

import numpy as np

from arte.core.errors import ConfigError
from arte.core.threads import set_threads
from arte.experiments.ocl.datasets import (
    Core50NI,
    LabelledImages,
    load_core50_ni,
    load_mini_imagenet,
    load_mnist5k,
)
from arte.experiments.ocl.records import OclRun
from arte.experiments.ocl.report import write_summary
from arte.experiments.ocl.spec import DATASETS, RESULT_VERSION, RunSpec
from arte.experiments.ocl.stream import DomainIncrementalStream, build_stream, stream_from_core50
from arte.sweep import Result, ResultStore, Standing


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


def run_one(spec: RunSpec, out_dir: str | os.PathLike[str] | None = None) -> Result:
    """Run one stream; returns its `OclRun` as JSON and writes `runs/<key>.json` if `out_dir`."""
    import torch

    from arte.learning import OCLConfig, ReducedResNet18, make_learner

    set_threads(torch_threads=spec.threads)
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
    record = OclRun(
        version=RESULT_VERSION,
        key=spec.key(),
        spec=spec.identity(),
        final_accuracy=float(acc[-1].mean()),
        accuracy_matrix=tuple(tuple(r) for r in acc.tolist()),
        forgetting=forgetting(acc),
        samples_per_s=stream.n_train / train_s if train_s > 0 else math.nan,
        train_s=train_s,
        wall_s=time.perf_counter() - t_start,
        steps=steps,
        mean_loss_last_task=float(np.mean(losses[-len(losses) // n_tasks :])),
        mean_penalty=float(np.mean(penalties)),
        mean_entropy=float(np.mean(entropies)),
        device=spec.device,
        threads=spec.threads,
        host=platform.node(),
        torch=torch.__version__,
    )
    result = record.to_json()
    if out_dir is not None:
        store(out_dir).save(spec, result)
    return result


def store(out_dir: str | os.PathLike[str]) -> ResultStore:
    """The result store of a sweep folder: `runs/<key>.json`."""
    return ResultStore(Path(out_dir) / "runs", version=RESULT_VERSION)


@dataclass(frozen=True, slots=True)
class OclStudy:
    """Table III on the sweep engine (`arte.sweep.Study`): the requested `specs`,
    their store and report in `out`, `command` written into the report."""

    out: Path
    specs: tuple[RunSpec, ...]
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`."""
        return store(self.out)

    def prepare(self, specs: Sequence[RunSpec]) -> None:
        """Unknown datasets, and a missing dataset of the first run still to do, fail here,
        before hours of compute, not in a worker."""
        for s in specs:
            if s.dataset not in DATASETS:
                raise ConfigError(f"unknown dataset {s.dataset!r}; choose one of {DATASETS}")
        todo = [s for s in specs if s.key() not in self.store().finished(specs)]
        if todo:
            _load(todo[0].dataset, todo[0].data_root)

    def run_fn(self) -> Callable[[RunSpec], Result]:
        """`run_one`, looked up when the sweep starts."""
        return run_one

    def label(self, spec: RunSpec, record: Result) -> str:
        """'<key>: <final accuracy>'."""
        return f"{spec.key()}: {record['final_accuracy']:.3f}"

    def write_report(self, standing: Standing) -> None:
        """Rewrite table3_<dataset>.md and results.json."""
        write_summary(self.out, self.specs, standing.results, self.command, standing)


__all__ = ["OclStudy", "forgetting", "load_stream", "run_one", "store"]
