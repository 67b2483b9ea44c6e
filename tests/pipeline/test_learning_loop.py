"""The learning side of the loop on synthetic terrain types whose C_r is a known function of C_n."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arte.learning import OCLConfig, OfflineConfig
from arte.pipeline import Arte, ArteConfig, train_offline
from tests.pipeline.synthetic import AFTER, BEFORE, TYPES, mixed, samples

# The learning settings these scenarios were built with (pinned: the defaults may move).
BASE = ArteConfig(
    min_online_batch=1,
    ocl=OCLConfig(lr=0.05, memory_capacity=500, channels_last=False),
    offline=OfflineConfig(lr=0.05, epochs=30, batch_size=10, channels_last=False),
)


def cfg(method: str) -> ArteConfig:
    return replace(BASE, method=method)


def _error(arte: Arte, kind: str, costs: dict[str, float], rng: np.random.Generator) -> float:
    """Mean |predicted - true| expected cost (both on the bins' [0, 1] scale) on one type."""
    assert arte.bins is not None
    test = samples(kind, 40, costs, rng)
    true = arte.bins.classify([s.cost for s in test]) / (arte.bins.k - 1)
    pred = arte.predict_cost(np.stack([s.patch for s in test]))
    return float(np.abs(pred - true).mean())


@pytest.fixture(scope="module")
def offline():  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    data = mixed(list(TYPES), 125, BEFORE, rng)  # 500 offline samples, as in the paper
    return train_offline(data, cfg("off"))


def test_offline_model_learns_the_function(offline) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1)
    arte = Arte(cfg("off"), offline)
    for kind in TYPES:
        assert _error(arte, kind, BEFORE, rng) < 0.1, kind
    # Within a type the classes differ only by noise: the loss floor is about log(2.5).
    assert offline.losses[-1] < 0.6 * offline.losses[0]


def _online(method: str, offline, rng: np.random.Generator) -> tuple[Arte, dict[str, float]]:  # type: ignore[no-untyped-def]
    """Phase 1: the shifted function on gravel and grass; phase 2: only puddles (which look
    like gravel but feel smooth), for a while."""
    arte = Arte(cfg(method), offline)
    for batch in np.array_split(np.arange(300), 30):
        arte.add_samples(mixed(["gravel", "grass"], len(batch) // 2, AFTER, rng))
        while arte.pending_samples:
            arte.process()
    after_shift = _error(arte, "gravel", AFTER, rng)
    for _ in range(60):
        arte.add_samples(samples("puddle", 10, AFTER, rng))
        arte.process()
    return arte, {"after_shift": after_shift, "gravel_later": _error(arte, "gravel", AFTER, rng)}


SEEDS = (5, 6, 7, 8)


@pytest.fixture(scope="module")
def runs(offline):  # type: ignore[no-untyped-def]
    """Errors per method, averaged over SEEDS (single runs of such small learners are noisy)."""
    out: dict[str, dict[str, float]] = {}
    for method in ("off", "ft", "er", "eru"):
        acc: dict[str, list[float]] = {"after_shift": [], "gravel_later": []}
        for seed in SEEDS:
            rng = np.random.default_rng(seed)
            if method == "off":
                arte = Arte(cfg("off"), offline)
                err = _error(arte, "gravel", AFTER, rng)
                res = {"after_shift": err, "gravel_later": err}
            else:
                res = _online(method, offline, rng)[1]
            for k, v in res.items():
                acc[k].append(v)
        out[method] = {k: float(np.mean(v)) for k, v in acc.items()}
    return out


def test_online_learners_adapt_to_the_shift_and_off_does_not(runs) -> None:  # type: ignore[no-untyped-def]
    assert runs["off"]["after_shift"] > 0.25
    for method in ("er", "eru", "ft"):
        assert runs[method]["after_shift"] < 0.12, (method, runs[method])


def test_memory_keeps_what_ft_forgets(runs) -> None:  # type: ignore[no-untyped-def]
    """Gravel, not seen during a long run of puddles (which look alike but feel smooth), is
    still predicted by the memory-based learners; fine-tuning forgets it.

    Measured over the 4 seeds (mean error on the [0, 1] cost scale): ER 0.002, ERU 0.18,
    MIR 0.20, FT 0.52. Random replay is the most robust here: in one seed of four, MIR's
    retrieval (and so ERU's) lets gravel go, because among near-identical patches the examples
    whose loss rises most under the virtual step are not always those of the forgotten type."""
    for method in ("er", "eru"):
        assert runs[method]["gravel_later"] < 0.25, (method, runs[method])
    assert runs["ft"]["gravel_later"] > 2.5 * runs["er"]["gravel_later"]
    assert runs["ft"]["gravel_later"] > 1.5 * runs["eru"]["gravel_later"]
