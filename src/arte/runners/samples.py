"""The sample-set cache the studies share: self-supervised samples of an environment,
condition and seed, as a robot gets them, collected once and read from disk after.

The samples are what a robot gets (odometry-frame patches, IMU-felt cost) from the scripted
roaming tour of `runners.tour.collect_tour`; they are cached under a key that includes the
environment's parameters and the map and supervision settings, so a change of the simulator
collects anew. `cached_offline_model` trains the Off model of a world on its cached offline
tour, once per set and settings (kept beside the set).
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
from arte.core.io import json_text
from arte.core.threads import sharing_cores
from arte.core.world import World

if TYPE_CHECKING:
    from arte.pipeline.config import ArteConfig
    from arte.pipeline.offline import OfflineModel
    from arte.runners.tour import TourReport
    from arte.supervision.generator import Sample

CACHE_VERSION = 6
"""Bump when the sample generation changes in a way the environment's parameters and the map
and supervision settings do not show."""


@dataclass(frozen=True, slots=True)
class SampleSet:
    """Samples of one env / condition / seed: (B, 3, N, N) patches, (B,) costs, (B, 2) odom xy,
    and their far views (`Sample.views`): (B, R, 3, N, N) patches, (B, R) known fractions
    (0 where a sample has fewer than R views) and ranges (NaN there), R the most views a
    sample can have (`SupervisionConfig.view_ranges_m`; 0 for a set without views)."""

    env: str
    condition: str
    seed: int
    patches: np.ndarray
    costs: np.ndarray
    xy: np.ndarray
    view_patches: np.ndarray | None = None
    view_known: np.ndarray | None = None
    view_range: np.ndarray | None = None
    tour: TourReport | None = None

    def views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(V, 3, N, N) view patches, (V,) the index of each one's sample and (V,) its range
        in metres: every view of the set, flat."""
        n = self.patches.shape[-1]
        if self.view_patches is None or self.view_known is None or self.view_range is None:
            return np.zeros((0, 3, n, n), np.float32), np.zeros(0, np.int64), np.zeros(0)
        b, r = np.nonzero(self.view_known > 0)
        return self.view_patches[b, r], b.astype(np.int64), self.view_range[b, r]

    def first(self, n: int) -> SampleSet:
        """The first `n` samples (those a run learned from), with their views."""

        def cut(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[:n]

        return SampleSet(
            self.env, self.condition, self.seed, self.patches[:n], self.costs[:n],
            self.xy[:n], cut(self.view_patches), cut(self.view_known), cut(self.view_range),
            self.tour,
        )  # fmt: skip

    def to_samples(self) -> list[Sample]:
        """The set as `Sample`s (patch, cost, odometry position and views; the rest neutral)."""
        from arte.supervision.generator import Sample, View

        out = []
        for i, (p, c, xy) in enumerate(zip(self.patches, self.costs, self.xy, strict=True)):
            views: tuple[View, ...] = ()
            if self.view_patches is not None and self.view_known is not None:
                assert self.view_range is not None
                views = tuple(
                    View(self.view_patches[i, j], float(k), float(self.view_range[i, j]))
                    for j, k in enumerate(self.view_known[i])
                    if k > 0
                )
            out.append(Sample(p, float(c), 0.0, float(xy[0]), float(xy[1]), 0.0, 1.0, 1.0, views))
        return out


CYCLES_PER_SAMPLE = 6
"""Loop cycles per sample when a cached set (which keeps no cycle boundaries) is replayed into
an `Arte` (`replay_stream`): driving, the loop runs at 20 Hz and a sample arrives every 0.25 m
of travel at 0.8 m/s, one every 6.25 cycles; the idle cycles are where the loop rehearses its
memory (`ArteConfig.replay_steps`), so a replay gives a batch the steps it gets driving."""


def replay_stream(
    arte: Any,
    samples: Sequence[Sample],
    cycles_per_sample: int = CYCLES_PER_SAMPLE,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Feed `samples` to `arte` one at a time, as they arrive driving: each queued, then
    `cycles_per_sample` cycles (`Arte.process()`, no sensor data): the live loop's batching
    and its replay between arrivals. `progress(done, total)` every 10 samples."""
    for i, sample in enumerate(samples):
        arte.add_samples([sample])
        for _ in range(cycles_per_sample):
            arte.process()
        if progress is not None and (i + 1) % 10 == 0:
            progress(i + 1, len(samples))


def cache_key(env: str, condition: str, seed: int, samples: int) -> str:
    """The file stem of a cached set of `env` / `condition` / `seed` with `samples` samples: it
    holds a hash of the environment's parameters, the map's and the supervision settings, so a
    changed simulator, C_n or label collects anew (other per-world caches, e.g. the probe's
    truth, reuse it)."""
    from arte.pipeline.config import ArteConfig
    from arte.sim.envs import get_env

    params = repr(get_env(env).terrain_params(condition))
    cfg = ArteConfig()
    sup = repr(cfg.supervision)
    h = hashlib.sha1(f"{CACHE_VERSION}|{params}|{sup}|{cfg.map!r}".encode()).hexdigest()[:12]
    return f"{env}-{condition}-s{seed}-n{samples}-{h}"


def cache_path(cache_dir: str | Path, env: str, condition: str, seed: int, samples: int) -> Path:
    """The cache file of one sample set: `<cache_dir>/<env>-<condition>-s<seed>-n<samples>-<hash>.npz`,
    the hash over the environment's parameters and the map and supervision configs (a change of
    any names another file)."""
    return Path(cache_dir) / f"{cache_key(env, condition, seed, samples)}.npz"


def map_path(set_path: str | Path) -> Path:
    """The tour's map (`runners.prior_map.PriorMap`) kept beside its sample set:
    `<set stem>-map.npz`."""
    p = Path(set_path)
    return p.with_name(f"{p.name.removesuffix('.npz')}-map.npz")


def load_set(path: str | Path, env: str, condition: str, seed: int) -> SampleSet:
    """Read one cache file (`patches`, `costs`, `xy`, in stream order); InputError naming it if
    it is missing or not a sample set."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"sample set {p} is missing")
    try:
        with np.load(p) as z:
            views = (
                (z["view_patches"], z["view_known"], z["view_range"])
                if "view_patches" in z.files
                else (None, None, None)
            )
            tour = None
            if "tour" in z.files:
                from arte.runners.tour import TourReport

                tour = TourReport.from_json(json.loads(str(z["tour"])))
            vp, vk, vr = views
            return SampleSet(
                env, condition, seed, z["patches"], z["costs"], z["xy"], vp, vk, vr, tour
            )
    except (OSError, KeyError, ValueError, AssertionError, TypeError) as exc:
        raise InputError(f"{p}: not a sample set ({exc})") from exc


def collect_one(args: tuple[str, str, int, int, str]) -> str:
    """Collect one set, `(env, condition, seed, samples, path)`, and write it to `path`
    (atomically), with the tour's map beside it (`map_path`); returns `path`. One tuple, so
    that a process pool can map it."""
    env, condition, seed, samples, path = args
    from arte.runners.prior_map import PriorMap
    from arte.runners.tour import ROAM_GOAL_RADIUS_M, collect_tour
    from arte.runners.truth import world_grid_map
    from arte.sim import make_world

    world: World = make_world(env, condition, seed, goal_radius_m=ROAM_GOAL_RADIUS_M)
    gmap = world_grid_map(world)
    data, _, tour = collect_tour(world, samples, seed, world_map=gmap)
    if not data:
        raise InputError(f"no samples collected in {env}/{condition} seed {seed}")
    # a name of its own: two processes collecting the same set (Ray workers of a sweep) each
    # write their own file; the identical results replace one another atomically
    tmp = Path(f"{path}.{os.getpid()}.tmp.npz")
    patches = np.stack([s.patch for s in data]).astype(np.float32)
    r = max([len(s.views) for s in data] + [1])
    view_patches = np.zeros((len(data), r, *patches.shape[1:]), np.float32)
    view_known = np.zeros((len(data), r), np.float32)
    view_range = np.full((len(data), r), np.nan, np.float32)
    for i, s in enumerate(data):
        for j, v in enumerate(s.views):
            view_patches[i, j], view_known[i, j], view_range[i, j] = v
    np.savez_compressed(
        tmp,
        patches=patches,
        costs=np.array([s.cost for s in data], np.float64),
        xy=np.array([[s.x, s.y] for s in data], np.float64),
        view_patches=view_patches,
        view_known=view_known,
        view_range=view_range,
        tour=np.array(json_text(tour.to_json(), indent=None, what=f"{path}: the tour")),
    )
    PriorMap.from_gridmap(gmap).save(map_path(path))  # first: a set without its map is redone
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
    maps: bool = False,
) -> dict[tuple[str, str, int], SampleSet]:
    """Samples of every env x condition x seed (collected in `workers` processes, cached).
    `maps`: a set whose tour's map (`map_path`) is missing is collected again, with it (a set
    cached before the maps were kept; the tour is the same, so are its samples)."""
    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    jobs = []
    for env in envs:
        for cond in conditions:
            for seed in seeds:
                path = cache_path(cache, env, cond, seed, samples)
                jobs.append((env, cond, int(seed), samples, str(path)))
    todo = [j for j in jobs if not Path(j[4]).exists() or (maps and not map_path(j[4]).exists())]
    done = len(jobs) - len(todo)
    if progress is not None:
        progress(done, len(jobs))
    if todo:
        if workers > 1:
            ctx = multiprocessing.get_context("spawn")
            with sharing_cores(workers), ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                for _ in pool.map(collect_one, todo):
                    done += 1
                    if progress is not None:
                        progress(done, len(jobs))
        else:
            for j in todo:
                collect_one(j)
                done += 1
                if progress is not None:
                    progress(done, len(jobs))
    out = {}
    for env, cond, seed, _, file in jobs:
        out[(env, cond, seed)] = load_set(file, env, cond, seed)
    return out


OFF_MODEL_SOURCES = (
    "arte.pipeline.offline",
    "arte.learning.wheelnet",
    "arte.learning.learners",
    "arte.learning.losses",
    "arte.learning.config",
    "arte.supervision.cost",
)
"""The modules whose code trains an Off model: their source is part of a cached model's key, so
a change to how it is trained never reads a model trained before."""


def off_model_path(config: ArteConfig, set_path: str | Path, first: int | None = None) -> Path:
    """Where `cached_offline_model` keeps the Off model of the set at `set_path`: beside it,
    under a key of everything the training reads (the model's shape, the offline settings, the
    seed, `first`, torch's version and threads, the training code's source)."""
    import importlib
    from dataclasses import asdict

    import torch

    what = {
        "set": Path(set_path).name,
        "first": first,
        "num_classes": config.num_classes,
        "patch_cells": config.patch_cells,
        "model_width": config.model_width,
        "model_wheel": config.model_wheel,
        "offline": asdict(config.offline),
        "seed": config.seed,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
    }
    h = hashlib.sha256(repr(sorted(what.items())).encode())  # reprs: as `cache_key` keys
    for name in OFF_MODEL_SOURCES:
        module_file = importlib.import_module(name).__file__
        assert module_file is not None
        h.update(Path(module_file).read_bytes())
    p = Path(set_path)
    return p.with_name(f"{p.name.removesuffix('.npz')}-off-{h.hexdigest()[:12]}.arte")


def cached_offline_model(
    env: str,
    seed: int,
    config: ArteConfig,
    samples: int = 500,
    cache_dir: str | Path = "runs/cache",
    first: int | None = None,
) -> OfflineModel:
    """The Off model of `env` / `seed`: trained with `config` on the offline tour's samples
    (the tour collected once, then read from the cache), and kept beside the set
    (`off_model_path`), so that every run on the same set and settings reads the same model
    instead of training it again; `first` trains on only the first that many of them (quick
    checks that reuse the cached set). A kept model that cannot be read is trained again and
    replaced."""
    from arte.core.errors import CheckpointError
    from arte.pipeline.offline import load_offline, save_offline, train_offline

    set_path = cache_path(cache_dir, env, "offline", seed, samples)
    path = off_model_path(config, set_path, first)
    if path.is_file() and set_path.is_file():  # kept: the set need not be read
        try:
            return load_offline(path)
        except CheckpointError:
            pass  # cut short or not one: trained again below, and replaced
    sets = collect_sets([env], ["offline"], [seed], samples, cache_dir)
    data = sets[(env, "offline", seed)].to_samples()
    model = train_offline(data if first is None else data[:first], config)
    save_offline(model, path)
    return model


__all__ = [
    "CACHE_VERSION",
    "CYCLES_PER_SAMPLE",
    "SampleSet",
    "cache_key",
    "cache_path",
    "cached_offline_model",
    "collect_one",
    "collect_sets",
    "load_set",
    "map_path",
    "off_model_path",
    "replay_stream",
]
