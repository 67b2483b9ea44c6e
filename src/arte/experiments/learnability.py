"""What can be learned: self-supervised samples of every environment, condition and seed, and a
gradient-boosted reference on them, held out by seed.

Before tuning a learner, measure what the data allow: within each env x condition the reference
is trained on some seeds and tested on another (never at random among overlapping patches); the
shift is the reference trained on the offline condition and scored on the online one, against
one trained online. The samples are what a robot gets (odometry-frame patches, IMU-felt cost)
from the scripted roaming tour of `drive.collect_offline`; they are cached on disk under a key
that includes the environment's parameters, so a change of the simulator collects anew.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from arte.core.errors import InputError
from arte.core.io import atomic_write_text
from arte.core.world import World

if TYPE_CHECKING:
    from arte.pipeline.arte import OfflineModel
    from arte.pipeline.config import ArteConfig
    from arte.supervision.generator import Sample

CACHE_VERSION = 3
"""Bump when the sample generation changes in a way the environment's parameters and the map
and supervision settings do not show."""


@dataclass(frozen=True, slots=True)
class SampleSet:
    """Samples of one env / condition / seed: (B, 3, N, N) patches, (B,) costs, (B, 2) odom xy."""

    env: str
    condition: str
    seed: int
    patches: np.ndarray
    costs: np.ndarray
    xy: np.ndarray

    def to_samples(self) -> list[Sample]:
        """The set as `Sample`s (patch, cost and odometry position; the rest neutral)."""
        from arte.supervision.generator import Sample

        return [
            Sample(p, float(c), 0.0, float(xy[0]), float(xy[1]), 0.0, 1.0, 1.0)
            for p, c, xy in zip(self.patches, self.costs, self.xy, strict=True)
        ]


def _key(env: str, condition: str, seed: int, samples: int) -> str:
    from arte.pipeline.config import ArteConfig
    from arte.sim.envs import get_env

    params = repr(get_env(env).terrain_params(condition))
    cfg = ArteConfig()
    sup = repr(cfg.supervision)
    h = hashlib.sha1(f"{CACHE_VERSION}|{params}|{sup}|{cfg.map!r}".encode()).hexdigest()[:12]
    return f"{env}-{condition}-s{seed}-n{samples}-{h}"


def cache_key(env: str, condition: str, seed: int, samples: int) -> str:
    """The file stem of a cached set of `env` / `condition` / `seed` with `samples` samples: it
    holds a hash of the environment's parameters, the map's and the supervision settings, so a
    changed simulator, C_n or label collects anew (other per-world caches, e.g. the probe's truth, reuse it)."""
    return _key(env, condition, seed, samples)


def cache_path(cache_dir: str | Path, env: str, condition: str, seed: int, samples: int) -> Path:
    """The cache file of one sample set: `<cache_dir>/<env>-<condition>-s<seed>-n<samples>-<hash>.npz`,
    the hash over the environment's parameters and the map and supervision configs (a change of
    any names another file)."""
    return Path(cache_dir) / f"{_key(env, condition, seed, samples)}.npz"


def load_set(path: str | Path, env: str, condition: str, seed: int) -> SampleSet:
    """Read one cache file (`patches`, `costs`, `xy`, in stream order); InputError naming it if
    it is missing or not a sample set."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"sample set {p} is missing")
    try:
        with np.load(p) as z:
            return SampleSet(env, condition, seed, z["patches"], z["costs"], z["xy"])
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{p}: not a sample set ({exc})") from exc


def _collect_one(args: tuple[str, str, int, int, str]) -> str:
    env, condition, seed, samples, path = args
    from arte.experiments.drive import ROAM_GOAL_RADIUS_M, collect_offline
    from arte.sim import make_world

    world: World = make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    data, _ = collect_offline(world, samples, seed)
    if not data:
        raise InputError(f"no samples collected in {env}/{condition} seed {seed}")
    # a name of its own: two processes collecting the same set (Ray workers of a sweep) each
    # write their own file; the identical results replace one another atomically
    tmp = Path(f"{path}.{os.getpid()}.tmp.npz")
    np.savez_compressed(
        tmp,
        patches=np.stack([s.patch for s in data]).astype(np.float32),
        costs=np.array([s.cost for s in data], np.float64),
        xy=np.array([[s.x, s.y] for s in data], np.float64),
    )
    tmp.replace(path)
    return path


def collect_sets(
    envs: Sequence[str],
    conditions: Sequence[str],
    seeds: Sequence[int],
    samples: int,
    cache_dir: str | Path,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[tuple[str, str, int], SampleSet]:
    """Samples of every env x condition x seed (collected in `workers` processes, cached)."""
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    jobs = []
    for env in envs:
        for cond in conditions:
            for seed in seeds:
                path = cache_path(cache, env, cond, seed, samples)
                jobs.append((env, cond, int(seed), samples, str(path)))
    todo = [j for j in jobs if not Path(j[4]).exists()]
    done = len(jobs) - len(todo)
    if progress is not None:
        progress(done, len(jobs))
    if todo:
        if workers > 1:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                for _ in pool.map(_collect_one, todo):
                    done += 1
                    if progress is not None:
                        progress(done, len(jobs))
        else:
            for j in todo:
                _collect_one(j)
                done += 1
                if progress is not None:
                    progress(done, len(jobs))
    out = {}
    for env, cond, seed, _, file in jobs:
        out[(env, cond, seed)] = load_set(file, env, cond, seed)
    return out


def cached_offline_model(
    env: str,
    seed: int,
    config: ArteConfig,
    samples: int = 500,
    cache_dir: str | Path = "runs/cache",
    first: int | None = None,
) -> OfflineModel:
    """The Off model of `env` / `seed`: trained with `config` on the offline tour's samples
    (collected once, then read from the cache); `first` trains on only the first that many of
    them (quick checks that reuse the cached set)."""
    from arte.pipeline.arte import train_offline

    sets = collect_sets([env], ["offline"], [seed], samples, cache_dir)
    data = sets[(env, "offline", seed)].to_samples()
    return train_offline(data if first is None else data[:first], config)


def _stack(sets: Sequence[SampleSet]) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([s.patches for s in sets]), np.concatenate([s.costs for s in sets])


def learnability_table(
    sets: dict[tuple[str, str, int], SampleSet], test_seed: int, threads: int = 1
) -> list[dict[str, Any]]:
    """Per env: the reference held out by seed within each condition, and the shift.

    Rows: {"env", "condition", "spearman", "r2", "spearman_train", "n_train", "n_test"} for the
    within-condition figures, and {"env", "condition": "offline->online", ...} for the
    reference trained on the offline condition and scored on the online test seed; "shift" is
    the online reference's Spearman minus that one.
    """
    from threadpoolctl import threadpool_limits

    from arte.experiments.reference import fit_reference

    rows: list[dict[str, Any]] = []
    envs = sorted({k[0] for k in sets})
    with threadpool_limits(threads):
        for env in envs:
            within: dict[str, float] = {}
            for cond in ("offline", "online"):
                train = [
                    s
                    for (e, c, sd), s in sets.items()
                    if e == env and c == cond and sd != test_seed
                ]
                test = sets.get((env, cond, test_seed))
                if not train or test is None:
                    continue
                x, y = _stack(train)
                r = fit_reference(x, y, test.patches, test.costs)
                within[cond] = r.spearman
                rows.append({"env": env, "condition": cond, **r.to_json()})
            train_off = [
                s
                for (e, c, sd), s in sets.items()
                if e == env and c == "offline" and sd != test_seed
            ]
            test_on = sets.get((env, "online", test_seed))
            if train_off and test_on is not None:
                x, y = _stack(train_off)
                r = fit_reference(x, y, test_on.patches, test_on.costs)
                row = {"env": env, "condition": "offline->online", **r.to_json()}
                if "online" in within:
                    row["shift"] = within["online"] - r.spearman
                rows.append(row)
    return rows


def write_learnability(rows: list[dict[str, Any]], out_dir: str | Path, command: str) -> Path:
    """learnability.md and learnability.json in `out_dir`; returns the Markdown path."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# What can be learned: a gradient-boosted reference on the patches",
        "",
        f"`{command}`",
        "",
        "HistGradientBoostingRegressor on patch features (per wheel and channel mean, max, std "
        "and the raw patch), target the felt cost C_r; trained on the other seeds, tested on "
        "the test seed. `offline->online`: trained on the offline condition, scored online; "
        "shift = the online reference's Spearman minus that.",
        "",
        "| env | condition | Spearman (test) | R² (test) | Spearman (train) | n train | n test | shift / vs reference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        extra = (
            f"{r['shift']:.2f}"
            if "shift" in r
            else (f"{r['vs_reference']:.2f} x" if "vs_reference" in r else "")
        )
        r2 = f"{r['r2']:.2f}" if np.isfinite(r["r2"]) else ""
        lines.append(
            f"| {r['env']} | {r['condition']} | {r['spearman']:.2f} | {r2} | "
            f"{r['spearman_train']:.2f} | {r['n_train']} | {r['n_test']} | {extra} |"
        )
    md = out / "learnability.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    atomic_write_text(
        out / "learnability.json", json.dumps({"command": command, "rows": rows}, indent=1)
    )
    return md


def off_fit(
    sets: dict[tuple[str, str, int], SampleSet],
    env: str,
    test_seed: int,
    config: Any = None,
) -> dict[str, float]:
    """The Off model held out within the offline condition: trained (bins and weights) on the
    other seeds' offline samples, Spearman of its expected cost with C_r on the test seed's, and
    on its own training data."""
    from arte.experiments.scoring import spearman
    from arte.pipeline.arte import configure_threads, make_model, train_offline
    from arte.pipeline.config import ArteConfig
    from arte.supervision.generator import Sample

    cfg = config or ArteConfig()
    configure_threads(cfg)
    train = [s for (e, c, sd), s in sets.items() if e == env and c == "offline" and sd != test_seed]
    test = sets.get((env, "offline", test_seed))
    if not train or test is None:
        raise InputError(
            f"need offline samples of {env} for seeds other than and equal to {test_seed}"
        )
    x, y = _stack(train)
    samples = [Sample(p, float(c), 0.0, 0.0, 0.0, 0.0, 1.0, 1.0) for p, c in zip(x, y, strict=True)]
    off = train_offline(samples, cfg)
    model = make_model(cfg)
    model.load_state_dict(off.model_state)
    model.eval()

    def predict(p: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            probs = torch.softmax(model(torch.from_numpy(p.astype(np.float32))), dim=1).numpy()
        return off.bins.expected_cost(probs)

    return {
        "spearman": spearman(predict(test.patches), test.costs),
        "spearman_train": spearman(predict(x), y),
        "final_loss": float(off.losses[-1]),
    }
