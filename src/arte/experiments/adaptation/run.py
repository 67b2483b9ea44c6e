"""One adaptation run (`run_one`, the sweep engine's run function) and the study on the
engine (`AdaptationStudy`)."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arte.core.threads import set_threads
from arte.experiments.adaptation.report import write_report
from arte.experiments.adaptation.spec import (
    BANDS,
    RESULT_VERSION,
    AdaptRow,
    AdaptRun,
    AdaptSpec,
    EruSetting,
    check_record,
    spec_config,
)
from arte.sweep import Result, ResultStore, Standing
from arte.sweep.records import JsonObject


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


def run_one(spec: AdaptSpec) -> JsonObject:
    """One run (see the module docstring); returns its record (`AdaptRun`) as JSON."""
    from arte.experiments.reference import fit_reference
    from arte.metrics.stats import spearman
    from arte.pipeline.arte import Arte
    from arte.pipeline.offline import train_offline
    from arte.runners.samples import collect_sets, replay_stream
    from arte.supervision.generator import Sample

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
    rows: list[AdaptRow] = []
    if spec.method == "reference":
        for n in spec.counts:
            m = min(n, size)
            ref = {
                cond: math.nan
                if n < 20
                else fit_reference(
                    stream.patches[:m], stream.costs[:m], t.patches, t.costs, seed=spec.seed
                ).spearman
                for cond, t in test.items()
            }
            rows.append(AdaptRow(n, m, ref["online"], ref["offline"]))
    else:
        cfg = spec_config(spec)

        def strip(samples: list[Sample]) -> list[Sample]:
            return samples if spec.views else [q._replace(views=()) for q in samples]

        off = train_offline(strip(train_off.to_samples()), dataclasses.replace(cfg, method="off"))
        arte = Arte(cfg, off)
        online = strip(stream.to_samples())

        def score(n: int) -> AdaptRow:
            on, off_ = (spearman(arte.predict_cost(t.patches), t.costs) for t in test.values())
            cost = arte.predict_cost(test["online"].patches)
            views = view_bands = None
            if len(view_patches):
                vcost = arte.predict_cost(view_patches)
                views = spearman(vcost, test["online"].costs[view_owner])
                view_bands = _band_medians(vcost, band[view_owner])
            return AdaptRow(n, fed, on, off_, _band_medians(cost, band), views, view_bands)

        fed = 0
        for n in spec.counts:
            upto = min(n, size)
            replay_stream(arte, online[fed:upto])
            fed = upto
            rows.append(score(n))
        arte.close()
    eru = None
    if spec.method == "eru":
        ocl = spec_config(spec).ocl
        eru = EruSetting(ocl.eru_lambda, ocl.eru_tau)
    return AdaptRun(
        env=spec.env,
        seed=spec.seed,
        test_seed=spec.seed + 1,
        method=spec.method,
        eru=eru,
        rows=tuple(rows),
        wall_s=time.perf_counter() - t0,
    ).to_json()


# ---- the study ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AdaptationStudy:
    """The adaptation study on the sweep engine (`arte.sweep.Study`): its store
    (`<out>/runs/`) and report in `out`, `command` written into the report."""

    out: Path
    command: str = ""

    def store(self) -> ResultStore:
        """`<out>/runs/<key>.json`; a record whose body is not its run's is recomputed."""
        return ResultStore(self.out / "runs", version=RESULT_VERSION, check=check_record)

    def prepare(self, specs: Sequence[AdaptSpec]) -> None:
        """Nothing beyond the specs: an `AdaptSpec` checks every setting when built, and a run
        collects the tours it lacks."""

    def run_fn(self) -> Callable[[AdaptSpec], Result]:
        """`run_one`, looked up when the sweep starts."""
        return run_one

    def label(self, spec: AdaptSpec, record: Result) -> str:
        """'<key>: online <Spearman>, offline <Spearman>' at the last count."""
        last = AdaptRun.from_json(record).rows[-1]
        return f"{spec.key()}: online {last.online:.2f}, offline {last.offline:.2f}"

    def write_report(self, standing: Standing) -> None:
        """Rewrite adaptation.md / .json / .png."""
        write_report(standing.results, self.out, self.command, standing)
