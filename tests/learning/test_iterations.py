"""OCLConfig.iterations: repeated steps per incoming batch (Mai et al.)."""

from __future__ import annotations

import torch


def test_iterations_take_several_steps_per_batch_and_store_it_once() -> None:
    """OCLConfig.iterations: k optimiser steps on one incoming batch, the memory takes it once;
    a state saved without the setting loads as iterations=1."""
    from arte.learning import make_learner
    from arte.learning.config import OCLConfig
    from arte.learning.models import RTEModel

    torch.manual_seed(0)
    x = torch.rand(10, 3, 10, 10)
    y = torch.randint(0, 4, (10,))
    one = make_learner("er", RTEModel(num_classes=4), (3, 10, 10), 4, OCLConfig(lr=0.05), 0)
    three = make_learner(
        "er", RTEModel(num_classes=4), (3, 10, 10), 4, OCLConfig(lr=0.05, iterations=3), 0
    )
    three.model.load_state_dict(one.model.state_dict())
    w0 = [p.detach().clone() for p in one.model.parameters()]
    one.observe(x, y)
    three.observe(x, y)
    assert len(one.memory) == len(three.memory) == 10
    assert one.step_count == three.step_count == 1
    move1 = sum(
        float((p.detach() - q).norm()) for p, q in zip(one.model.parameters(), w0, strict=True)
    )
    move3 = sum(
        float((p.detach() - q).norm()) for p, q in zip(three.model.parameters(), w0, strict=True)
    )
    assert move3 > 2.0 * move1 > 0
    state = one.state_dict()
    del state["config"]["iterations"]
    fresh = make_learner("er", RTEModel(num_classes=4), (3, 10, 10), 4, OCLConfig(lr=0.05), 0)
    fresh.load_state_dict(state)
    assert fresh.step_count == 1


def test_rehearse_steps_again_on_a_batch_without_storing_or_counting_it() -> None:
    """OnlineLearner.rehearse: one more step on a batch observe took (the loop's replay_steps):
    the model moves, the memory and the batch count do not, and the input is checked."""
    import pytest

    from arte.core.errors import InputError
    from arte.learning import make_learner
    from arte.learning.config import OCLConfig
    from arte.learning.models import RTEModel

    torch.manual_seed(0)
    x = torch.rand(10, 3, 10, 10)
    y = torch.randint(0, 4, (10,))
    a = make_learner("eru", RTEModel(num_classes=4), (3, 10, 10), 4, OCLConfig(lr=0.05), 0)
    w0 = [p.detach().clone() for p in a.model.parameters()]
    a.observe(x, y)
    w1 = [p.detach().clone() for p in a.model.parameters()]
    stats = a.rehearse(x, y)
    assert a.step_count == 1 and len(a.memory) == 10 and a.memory.n_seen == 10
    assert stats.n_mem == 10 and stats.n_new == 10
    moved = sum(
        float((p.detach() - q).norm()) for p, q in zip(a.model.parameters(), w1, strict=True)
    )
    assert moved > 0 and all(
        not torch.equal(p, q) for p, q in zip(w0, w1, strict=True) if p.numel() > 1
    )
    with pytest.raises(InputError, match="labels"):
        a.rehearse(x, torch.full((10,), 9))


def test_rehearse_retrieves_at_random_for_mir_and_eru_and_observe_by_interference() -> None:
    """Between arrivals MIR and ERU retrieve as ER does (MIR's criterion needs a new batch):
    from one state, MIR's and ERU's (λ = 0) rehearse steps equal ER's, while their observe
    steps, which score the memory by interference, do not."""
    from arte.learning import make_learner
    from arte.learning.config import OCLConfig
    from arte.learning.models import RTEModel

    torch.manual_seed(0)
    mx = torch.rand(80, 3, 10, 10)
    my = torch.randint(0, 4, (80,))
    x = torch.rand(10, 3, 10, 10)
    y = torch.randint(0, 4, (10,))
    init = RTEModel(num_classes=4).state_dict()
    cfg = OCLConfig(lr=0.05, memory_capacity=200, mir_subsample=50, eru_lambda=0.0)

    def fresh(method: str):  # type: ignore[no-untyped-def]
        learner = make_learner(method, RTEModel(num_classes=4), (3, 10, 10), 4, cfg, 0)
        learner.model.load_state_dict(init)
        learner.memory.update(mx, my)  # below capacity: every example kept, no draw
        return learner

    def weights(learner) -> list[torch.Tensor]:  # type: ignore[no-untyped-def]
        return [p.detach().clone() for p in learner.model.parameters()]

    rehearsed = {}
    for method in ("er", "mir", "eru"):
        learner = fresh(method)
        learner.rehearse(x, y)
        rehearsed[method] = weights(learner)
    for method in ("mir", "eru"):
        assert all(
            torch.equal(p, q) for p, q in zip(rehearsed["er"], rehearsed[method], strict=True)
        )
    observed = {}
    for method in ("er", "mir"):
        learner = fresh(method)
        learner.observe(x, y)
        observed[method] = weights(learner)
    assert not all(torch.equal(p, q) for p, q in zip(observed["er"], observed["mir"], strict=True))


def test_adam_learners_step_checkpoint_and_resume_bit_identically(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """OCLConfig.optimizer="adam": the learner steps with Adam, its state (moments included)
    round-trips, the resumed learner steps exactly as the uninterrupted one; a state of an
    SGD learner does not load into an Adam one."""
    import pytest

    from arte.core.errors import CheckpointError, ConfigError
    from arte.learning import load_checkpoint, make_learner, save_checkpoint
    from arte.learning.config import OCLConfig
    from arte.learning.models import RTEModel

    torch.manual_seed(0)
    cfg = OCLConfig(lr=1e-3, optimizer="adam")
    xs = [torch.rand(10, 3, 10, 10) for _ in range(4)]
    ys = [torch.randint(0, 4, (10,)) for _ in range(4)]
    a = make_learner("eru", RTEModel(num_classes=4), (3, 10, 10), 4, cfg, 0)
    assert isinstance(a.optimizer, torch.optim.Adam)
    for x, y in zip(xs[:2], ys[:2], strict=True):
        a.observe(x, y)
    path = save_checkpoint(a, tmp_path / "adam.pt")
    for x, y in zip(xs[2:], ys[2:], strict=True):
        a.observe(x, y)
    b = make_learner("eru", RTEModel(num_classes=4), (3, 10, 10), 4, cfg, 0)
    load_checkpoint(b, path)
    for x, y in zip(xs[2:], ys[2:], strict=True):
        b.observe(x, y)
    assert all(
        torch.equal(p, q) for p, q in zip(a.model.parameters(), b.model.parameters(), strict=True)
    )
    sgd = make_learner("eru", RTEModel(num_classes=4), (3, 10, 10), 4, OCLConfig(lr=1e-3), 0)
    with pytest.raises(CheckpointError, match="config"):
        load_checkpoint(sgd, path)
    with pytest.raises(ConfigError, match="optimizer"):
        OCLConfig(optimizer="rmsprop")
