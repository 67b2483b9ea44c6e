"""The learners' `mirror` setting: each training example flipped left to right at random."""

from __future__ import annotations

import pytest
import torch

from arte.core.errors import ConfigError
from arte.learning import OCLConfig, OfflineConfig, make_learner
from arte.learning.learners import Offline, mirror_half
from arte.learning.models import RTEModel
from arte.pipeline.config import ArteConfig

SHAPE = (3, 10, 10)
K = 4


def _weights(model: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.parameters()]


def test_mirror_half_flips_about_half_of_the_examples_and_leaves_the_input() -> None:
    x = torch.rand(400, *SHAPE, generator=torch.Generator().manual_seed(1))
    before = x.clone()
    out = mirror_half(x, torch.Generator().manual_seed(2))
    assert torch.equal(x, before)
    kept = torch.tensor([torch.equal(a, b) for a, b in zip(out, x, strict=True)])
    flipped = torch.tensor([torch.equal(a, b.flip(-1)) for a, b in zip(out, x, strict=True)])
    assert bool((kept ^ flipped).all())  # each example is itself or its mirror, never both
    assert 150 <= int(flipped.sum()) <= 250
    # the same generator state draws the same flips
    again = mirror_half(x, torch.Generator().manual_seed(2))
    assert torch.equal(out, again)
    assert mirror_half(x[:0], torch.Generator()).shape == (0, *SHAPE)


def test_offline_step_with_mirror_is_the_step_on_the_mirrored_batch() -> None:
    torch.manual_seed(0)
    x = torch.rand(16, *SHAPE)
    y = torch.randint(0, K, (16,))
    init = RTEModel(num_classes=K).state_dict()
    on = Offline(RTEModel(num_classes=K), SHAPE, K, OfflineConfig(mirror=True), seed=5)
    off = Offline(RTEModel(num_classes=K), SHAPE, K, OfflineConfig(), seed=5)
    on.model.load_state_dict(init)
    off.model.load_state_dict(init)
    on.observe(x, y)
    off.observe(mirror_half(x, torch.Generator().manual_seed(5)), y)
    for p, q in zip(_weights(on.model), _weights(off.model), strict=True):
        assert torch.allclose(p, q, atol=1e-6)
    # and it is not the step on the batch as it came
    plain = Offline(RTEModel(num_classes=K), SHAPE, K, OfflineConfig(), seed=5)
    plain.model.load_state_dict(init)
    plain.observe(x, y)
    assert not all(
        torch.allclose(p, q, atol=1e-6)
        for p, q in zip(_weights(on.model), _weights(plain.model), strict=True)
    )


@pytest.mark.parametrize("method", ["er", "mir", "eru"])
def test_online_mirror_trains_on_mirrors_and_stores_the_examples_as_they_came(
    method: str,
) -> None:
    g = torch.Generator().manual_seed(3)
    x = torch.rand(40, *SHAPE, generator=g)
    y = torch.randint(0, K, (40,), generator=g)
    init = RTEModel(num_classes=K).state_dict()

    def run(mirror: bool):  # type: ignore[no-untyped-def]
        cfg = OCLConfig(lr=0.05, memory_capacity=100, mir_subsample=20, mirror=mirror)
        learner = make_learner(method, RTEModel(num_classes=K), SHAPE, K, cfg, 0)
        learner.model.load_state_dict(init)
        for i in range(0, 40, 10):
            learner.observe(x[i : i + 10], y[i : i + 10])
            learner.rehearse(x[i : i + 10], y[i : i + 10])
        return learner

    on, plain = run(True), run(False)
    assert torch.equal(on.memory.x[:40], x)  # the memory keeps what came, not its mirror
    assert all(torch.isfinite(p).all() for p in _weights(on.model))
    assert not all(
        torch.allclose(p, q, atol=1e-5)
        for p, q in zip(_weights(on.model), _weights(plain.model), strict=True)
    )


def test_mirror_is_a_bool_the_loops_default_and_old_states_read_without_it() -> None:
    with pytest.raises(ConfigError, match="mirror"):
        OCLConfig(mirror=1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="mirror"):
        OfflineConfig(mirror="yes")  # type: ignore[arg-type]
    assert OCLConfig().mirror is False and OfflineConfig().mirror is False
    cfg = ArteConfig()
    assert cfg.ocl.mirror is True and cfg.offline.mirror is True
    learner = make_learner("er", RTEModel(num_classes=K), SHAPE, K, OCLConfig(), 0)
    state = learner.state_dict()
    del state["config"]["mirror"]  # a state saved before the setting existed
    make_learner("er", RTEModel(num_classes=K), SHAPE, K, OCLConfig(), 0).load_state_dict(state)
    with pytest.raises(Exception, match="config"):
        make_learner(
            "er", RTEModel(num_classes=K), SHAPE, K, OCLConfig(mirror=True), 0
        ).load_state_dict(state)
