"""`arte bench learning`: online-learning speed per method against a bare torch ER loop.

Setting of the issue: Reduced ResNet18 (nf = 20), 3×32×32 images, 10 classes, incoming batch
10 + memory batch 10, memory full (1,000 examples), one thread. Each method's step is timed on
the same model weights and data; the reference is a hand-written ER step (forward/backward of
the new batch, a random memory batch by `torch.randint`, forward/backward, SGD step, reservoir
update in plain Python) timed in the same process, interleaved with ours so both see the same
machine load.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from arte.core.threads import torch_threads
from arte.learning import OCLConfig, ReducedResNet18, make_learner
from arte.learning.learners import ONLINE_LEARNERS
from arte.pipeline.methods import method

METHODS = tuple(ONLINE_LEARNERS)  # ft, er, mir, eru


@dataclass(frozen=True, slots=True)
class LearningBenchResult:
    """Median step times (ms) and samples/s (incoming examples per second) per method."""

    threads: int
    steps: int
    batch: int
    memory_batch: int
    step_ms: dict[str, float] = field(default_factory=dict)
    samples_per_s: dict[str, float] = field(default_factory=dict)
    reference_er_step_ms: float = 0.0
    reference_er_samples_per_s: float = 0.0
    er_ratio: float = 0.0  # ours ER samples/s ÷ reference samples/s
    reference_cl_er_step_ms: float = 0.0  # the same bare loop in channels-last format
    er_ratio_cl: float = 0.0  # ours ER samples/s ÷ channels-last reference samples/s
    relative_to_er: dict[str, float] = field(default_factory=dict)  # step time ÷ ER's

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _reference_er(
    model: torch.nn.Module,
    lr: float,
    mem_x: torch.Tensor,
    mem_y: torch.Tensor,
    channels_last: bool = False,
) -> Callable[[torch.Tensor, torch.Tensor], None]:
    """A bare ER step loop: what one would write by hand without any library (optionally in
    channels-last memory format, the opt-in our learners take where it is safe)."""
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    model.to(memory_format=fmt)  # type: ignore[call-overload]
    opt = torch.optim.SGD(model.parameters(), lr=lr)
    g = torch.Generator().manual_seed(0)
    cap = mem_x.shape[0]
    seen = [cap]

    def step(x: torch.Tensor, y: torch.Tensor) -> None:
        model.train()
        opt.zero_grad()
        F.cross_entropy(model(x.contiguous(memory_format=fmt)), y).backward()
        idx = torch.randint(cap, (10,), generator=g)
        xm = mem_x[idx].contiguous(memory_format=fmt)
        F.cross_entropy(model(xm), mem_y[idx]).backward()
        opt.step()
        for i in range(x.shape[0]):
            seen[0] += 1
            j = int(torch.randint(seen[0], (1,), generator=g))
            if j < cap:
                mem_x[j] = x[i]
                mem_y[j] = y[i]

    return step


def run(steps: int = 20, threads: int = 1, warmup: int = 3, seed: int = 0) -> LearningBenchResult:
    """Time `steps` steps of each method and of the reference (medians)."""
    with torch_threads(threads):
        torch.manual_seed(seed)
        base = ReducedResNet18(10, in_channels=3, nf=20)
        g = torch.Generator().manual_seed(seed)
        mem_x = torch.rand(1000, 3, 32, 32, generator=g)
        mem_y = torch.randint(0, 10, (1000,), generator=g)
        data = [
            (torch.rand(10, 3, 32, 32, generator=g), torch.randint(0, 10, (10,), generator=g))
            for _ in range(steps + warmup)
        ]
        config = OCLConfig(memory_capacity=1000)
        steppers: dict[str, Callable[[torch.Tensor, torch.Tensor], object]] = {}
        for m in METHODS:
            lrn = make_learner(m, copy.deepcopy(base), (3, 32, 32), 10, config, seed=seed)
            if method(m).replays:
                lrn.memory.update(mem_x, mem_y)
            steppers[m] = lrn.observe
        steppers["reference"] = _reference_er(
            copy.deepcopy(base), config.lr, mem_x.clone(), mem_y.clone()
        )
        steppers["reference_cl"] = _reference_er(
            copy.deepcopy(base), config.lr, mem_x.clone(), mem_y.clone(), channels_last=True
        )
        times: dict[str, list[float]] = {k: [] for k in steppers}
        for i, (x, y) in enumerate(data):  # interleaved: every method sees the same load
            for k, fn in steppers.items():
                t0 = time.perf_counter()
                fn(x, y)
                if i >= warmup:
                    times[k].append(time.perf_counter() - t0)
        med = {k: float(np.median(v)) * 1e3 for k, v in times.items()}
    ref = med.pop("reference")
    ref_cl = med.pop("reference_cl")
    sps = {k: 10.0 / (v / 1e3) for k, v in med.items()}
    return LearningBenchResult(
        threads=threads,
        steps=steps,
        batch=10,
        memory_batch=10,
        step_ms=med,
        samples_per_s=sps,
        reference_er_step_ms=ref,
        reference_er_samples_per_s=10.0 / (ref / 1e3),
        er_ratio=sps["er"] / (10.0 / (ref / 1e3)),
        relative_to_er={k: v / med["er"] for k, v in med.items()},
        reference_cl_er_step_ms=ref_cl,
        er_ratio_cl=ref_cl / med["er"],
    )
