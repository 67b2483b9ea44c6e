"""The Off model (the paper's offline baseline, and the start of every learning method): the
C_r bins fitted on the offline costs, Π_θ trained on the offline samples, its file, and the
checks that an Off model or a model state fits an `ArteConfig`.

A file is `{"format": OFFLINE_FORMAT, "format_version": 1, "bins": [...], "model": {...},
"losses": [...], "samples": n}` (`core.io.write_envelope`), written atomically.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.core.io import read_envelope, write_envelope
from arte.learning.learners import Offline
from arte.learning.wheelnet import WheelPatchNet
from arte.pipeline.config import ArteConfig
from arte.supervision.cost import CostBins
from arte.supervision.generator import Sample

OFFLINE_FORMAT = "arte.pipeline.offline"
"""The `format` field of an Off model file."""


@dataclass(frozen=True, slots=True)
class OfflineModel:
    """The Off model: bins fitted on the offline costs and the trained weights.

    Attributes:
        bins: C_r classes.
        model_state: WheelPatchNet state dict.
        losses: mean training loss per epoch.
        samples: how many offline samples trained it.
    """

    bins: CostBins
    model_state: dict[str, torch.Tensor]
    losses: tuple[float, ...]
    samples: int


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """torch's global RNG seeded with `seed` inside, restored after (the caller's draws are
    not disturbed)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def make_model(config: ArteConfig) -> WheelPatchNet:
    """A freshly initialised Π_θ for `config` (same seed, same weights)."""
    with _seeded(config.seed):
        return WheelPatchNet(
            config.num_classes, 3, config.patch_cells, config.model_width, config.model_wheel,
            config.model_width,
        )  # fmt: skip


def samples_to_tensors(
    samples: Sequence[Sample], bins: CostBins, views: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B + V, 3, N, N) float32 examples and their (B + V,) int64 classes: every sample's own
    patch, then (with `views`) each of its far views (`Sample.views`) under the sample's
    class: the wheels' feel labels the place however far it was seen from."""
    if not samples:
        raise InputError("no samples")
    patches = [s.patch for s in samples]
    costs = [s.cost for s in samples]
    if views:
        for s in samples:
            patches.extend(v.patch for v in s.views)
            costs.extend(s.cost for _ in s.views)
    x = torch.from_numpy(np.stack(patches).astype(np.float32))
    y = torch.from_numpy(bins.classify(costs))
    return x, y


def train_offline(
    samples: Sequence[Sample],
    config: ArteConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> OfflineModel:
    """Fit the C_r bins on the offline costs and train the Off model (epochs of SGD)."""
    cfg = config or ArteConfig()
    if len(samples) < cfg.num_classes:
        raise InputError(f"need at least {cfg.num_classes} offline samples, got {len(samples)}")
    bins = CostBins.fit([s.cost for s in samples], cfg.num_classes)
    x, y = samples_to_tensors(samples, bins)
    model = make_model(cfg)
    n = cfg.patch_cells
    learner = Offline(model, (3, n, n), cfg.num_classes, cfg.offline, seed=cfg.seed)
    losses = learner.fit(x, y, progress=progress)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    return OfflineModel(bins, state, tuple(losses), len(samples))


def mean_rule_cost(patches: np.ndarray) -> np.ndarray:
    """The Mean method's cost of (B, 3, N, N) patches: the equal-weight mean of the three C_n
    channels over each patch, in [0, 1] (the paper's rule-based baseline)."""
    return np.asarray(patches, dtype=np.float32).mean(axis=(1, 2, 3))


def class_probabilities(model: torch.nn.Module, patches: np.ndarray) -> np.ndarray:
    """(B, K) C_r class probabilities of Π_θ for (B, 3, N, N) float32 patches, in eval mode
    and without gradients; the model's train/eval mode is restored after."""
    was = model.training
    model.eval()
    try:
        with torch.no_grad():
            return torch.softmax(model(torch.from_numpy(patches)), dim=1).numpy()
    finally:
        model.train(was)


def predict_cost(
    model: torch.nn.Module | None,
    bins: CostBins | None,
    patches: np.ndarray,
    readout: str = "median",
) -> np.ndarray:
    """Cost in [0, 1] of (B, 3, N, N) patches under `model` and `bins`, read as the costmap
    reads a cell (`bins.level` of `class_probabilities`, `readout` as
    `CostmapConfig.readout`), or under the Mean rule when `model` is None. InputError for
    patches of another shape."""
    p = np.asarray(patches, dtype=np.float32)
    if p.ndim != 4 or p.shape[1] != 3:
        raise InputError(f"patches must have shape (B, 3, N, N), got {p.shape}")
    if model is None:
        return mean_rule_cost(p)
    if bins is None:
        raise InputError("a model's cost needs its C_r bins")
    return bins.level(class_probabilities(model, p), readout)


def check_bins(bins: CostBins, config: ArteConfig) -> None:
    """ConfigError unless `bins` has `config.num_classes` classes."""
    if bins.k != config.num_classes:
        raise ConfigError(
            f"C_r bins have {bins.k} classes ({len(bins.edges)} edges); this ARTE has "
            f"num_classes={config.num_classes}"
        )


def check_model_state(state: object, config: ArteConfig) -> None:
    """ConfigError unless `state` has exactly the tensors (names, shapes, dtypes) of
    `make_model(config)`, all finite."""
    if not isinstance(state, Mapping):
        raise ConfigError(f"model state must be a mapping, got {type(state).__name__}")
    own = make_model(config).state_dict()
    if set(state) != set(own):
        raise ConfigError(
            f"model state has tensors {sorted(set(state) ^ set(own))} that this model "
            f"(model_width={config.model_width}) does not, or lacks them"
        )
    for k, v in own.items():
        w = state[k]
        if not isinstance(w, torch.Tensor) or w.shape != v.shape or w.dtype != v.dtype:
            got = tuple(w.shape) if isinstance(w, torch.Tensor) else type(w).__name__
            raise ConfigError(
                f"model tensor {k!r} is {got}, this model (model_width={config.model_width}, "
                f"num_classes={config.num_classes}) has {tuple(v.shape)}"
            )
        if w.is_floating_point() and not bool(torch.isfinite(w).all()):
            raise ConfigError(f"model tensor {k!r} holds NaN or inf")


def write_offline(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """Write an Off model's fields (bins, model, losses, samples) to `path` atomically."""
    return write_envelope(path, OFFLINE_FORMAT, payload)


def read_offline(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The fields of an Off model file (envelope checked, contents not yet)."""
    return read_envelope(path, OFFLINE_FORMAT, "Off model")


def save_offline(model: OfflineModel, path: str | os.PathLike[str]) -> Path:
    """Write an Off model (bins, weights, training losses) to `path` atomically."""
    return write_offline(
        path,
        {
            "bins": list(model.bins.edges),
            "model": model.model_state,
            "losses": list(model.losses),
            "samples": model.samples,
        },
    )


def load_offline(path: str | os.PathLike[str]) -> OfflineModel:
    """Read `save_offline`'s file; CheckpointError naming the file if it is not one. (Its fit
    to a config is checked when an `Arte` takes it.)"""
    obj = read_offline(path)
    try:
        model = obj["model"]
        if not isinstance(model, Mapping) or not all(
            isinstance(v, torch.Tensor) for v in model.values()
        ):
            raise CheckpointError("its model is not a mapping of tensors")
        return OfflineModel(
            CostBins(tuple(float(e) for e in obj["bins"])),
            dict(model),
            tuple(float(v) for v in obj["losses"]),
            int(obj["samples"]),
        )
    except Exception as exc:
        raise CheckpointError(f"{path}: malformed Off model ({exc})") from exc


__all__ = [
    "OFFLINE_FORMAT",
    "OfflineModel",
    "check_bins",
    "check_model_state",
    "class_probabilities",
    "load_offline",
    "make_model",
    "mean_rule_cost",
    "predict_cost",
    "read_offline",
    "samples_to_tensors",
    "save_offline",
    "train_offline",
    "write_offline",
]
