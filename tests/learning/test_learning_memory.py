from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import chisquare

from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.learning import ReservoirMemory


def test_fills_first_then_counts():
    mem = ReservoirMemory(4, (2,), seed=0)
    x = torch.arange(6, dtype=torch.float32).reshape(3, 2)
    assert mem.update(x, torch.tensor([0, 1, 2])) == 3
    assert len(mem) == 3 and mem.n_seen == 3
    assert torch.equal(mem.x[:3], x) and torch.equal(mem.y[:3], torch.tensor([0, 1, 2]))
    mem.update(x, torch.tensor([3, 4, 5]))
    assert len(mem) == 4 and mem.n_seen == 6


def test_every_seen_example_kept_with_equal_probability():
    """Reservoir sampling: after N offers each example is in memory with probability C / N.

    Over 3000 independent streams of 20 examples (capacity 5) the inclusion counts of the 20
    positions must be uniform (chi-square) and their mean must be 5/20.
    """
    capacity, n, runs = 5, 20, 3000
    counts = np.zeros(n)
    ids = torch.arange(n, dtype=torch.float32).reshape(n, 1)
    labels = torch.zeros(n, dtype=torch.int64)
    for r in range(runs):
        mem = ReservoirMemory(capacity, (1,), seed=r)
        for i in range(0, n, 4):  # batches of 4, as a stream would offer them
            mem.update(ids[i : i + 4], labels[i : i + 4])
        kept = mem.x[: len(mem), 0].long().numpy()
        assert len(set(kept.tolist())) == capacity  # no duplicates
        counts[kept] += 1
    freq = counts / runs
    assert abs(freq.mean() - capacity / n) < 1e-12
    assert chisquare(counts).pvalue > 1e-3
    # early and late examples alike (a broken reservoir favours one end)
    assert abs(freq[:10].mean() - freq[10:].mean()) < 0.03


def test_sample_is_distinct_and_bounded():
    mem = ReservoirMemory(10, (1,), seed=1)
    mem.update(
        torch.arange(7, dtype=torch.float32).reshape(7, 1), torch.zeros(7, dtype=torch.int64)
    )
    x, _ = mem.sample(5)
    assert x.shape == (5, 1) and len(set(x[:, 0].tolist())) == 5
    x, _ = mem.sample(50)
    assert x.shape == (7, 1)
    assert ReservoirMemory(3, (1,)).sample(2)[0].shape == (0, 1)


def test_state_round_trip_and_bad_state():
    a = ReservoirMemory(3, (2,), seed=2)
    a.update(torch.rand(8, 2), torch.randint(0, 3, (8,)))
    b = ReservoirMemory(3, (2,), seed=99)
    b.load_state_dict(a.state_dict())
    assert torch.equal(a.x, b.x) and a.n_seen == b.n_seen and len(a) == len(b)
    assert torch.equal(a.sample(2)[0], b.sample(2)[0])  # same generator state
    c = ReservoirMemory(4, (2,))
    with pytest.raises(CheckpointError):
        c.load_state_dict(a.state_dict())
    bad = a.state_dict()
    bad["x"] = torch.zeros(3, 3)
    before = b.x.clone()
    with pytest.raises(CheckpointError):
        b.load_state_dict(bad)
    assert torch.equal(b.x, before)


def test_bad_arguments():
    with pytest.raises(ConfigError):
        ReservoirMemory(-1, (2,))
    with pytest.raises(ConfigError):
        ReservoirMemory(2, ())
    mem = ReservoirMemory(2, (2,))
    with pytest.raises(InputError):
        mem.update(torch.zeros(3, 3), torch.zeros(3, dtype=torch.int64))
