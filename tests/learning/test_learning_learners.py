from __future__ import annotations

import math
from itertools import pairwise

import numpy as np
import pytest
import torch
from torch import nn

from arte.core.errors import ConfigError, InputError
from arte.learning import (
    ER,
    MIR,
    OCLConfig,
    Offline,
    OfflineConfig,
    eru_penalty,
    make_learner,
    mir_scores,
    mir_select,
)
from tests.learning.helpers import SHAPE, K, batches, learner, same, snapshot, tiny_model

METHODS = ["ft", "er", "mir", "eru"]


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_run(method):
    a, b = learner(method, seed=3), learner(method, seed=3)
    for x, y in batches(6):
        sa, sb = a.observe(x, y), b.observe(x, y)
        assert sa == sb
    assert same(snapshot(a.model), snapshot(b.model))


@pytest.mark.parametrize("method", METHODS)
def test_step_stats_and_memory(method):
    lrn = learner(method)
    stats = [lrn.observe(x, y) for x, y in batches(5)]
    last = stats[-1]
    assert last.step == 5 and last.n_new == 10
    assert math.isfinite(last.loss) and 0 <= last.entropy <= math.log(K) + 1e-6
    if method == "ft":
        assert last.n_mem == 0 and last.mem_size == 0
    else:
        assert stats[0].n_mem == 0  # memory empty at the first step
        assert last.n_mem == 10 and last.mem_size == 30
    assert (last.penalty > 0) == (method == "eru")
    proba = lrn.predict_proba(batches(1)[0][0])
    assert proba.shape == (10, K)
    torch.testing.assert_close(proba.sum(1), torch.ones(10))


@pytest.mark.parametrize(
    "x, y",
    [
        (torch.rand(10, 3, 8, 9), torch.zeros(10, dtype=torch.int64)),  # wrong shape
        (torch.rand(10, 3, 8, 8), torch.zeros(9, dtype=torch.int64)),  # label count
        (torch.rand(10, 3, 8, 8), torch.zeros(10)),  # float labels
        (torch.rand(10, 3, 8, 8), torch.full((10,), K)),  # label out of range
        (torch.rand(10, 3, 8, 8), torch.full((10,), -1)),
        (torch.full((10, 3, 8, 8), float("nan")), torch.zeros(10, dtype=torch.int64)),
        (torch.randint(0, 2, (10, 3, 8, 8)), torch.zeros(10, dtype=torch.int64)),  # int images
        ("images", torch.zeros(10, dtype=torch.int64)),
    ],
)
def test_bad_input_raises_before_any_update(x, y):
    lrn = learner("eru")
    for xb, yb in batches(4):
        lrn.observe(xb, yb)
    before, mem_x, n_seen = snapshot(lrn.model), lrn.memory.x.clone(), lrn.memory.n_seen
    gen = lrn.generator.get_state()
    with pytest.raises(InputError):
        lrn.observe(x, y)
    assert same(before, snapshot(lrn.model))  # batch-norm statistics included
    assert torch.equal(mem_x, lrn.memory.x) and lrn.memory.n_seen == n_seen
    assert torch.equal(gen, lrn.generator.get_state()) and lrn.step_count == 4


def test_model_that_does_not_fit_is_refused():
    with pytest.raises(ConfigError):
        make_learner("er", tiny_model(), SHAPE, K + 1)  # the model has K outputs
    with pytest.raises(ConfigError):
        make_learner("er", nn.Linear(5, K), SHAPE, K)
    with pytest.raises(ConfigError):
        make_learner("nope", tiny_model(), SHAPE, K)
    with pytest.raises(ConfigError):
        OCLConfig(mir_subsample=5, memory_batch=10)


def _linear_case():
    """A 2-class linear model and a memory where the interference is known in closed form.

    The incoming batch is x = (1, 0) of class 0: its gradient step raises logit 0 and lowers
    logit 1 for inputs with a positive first feature, in proportion to that feature. So the
    loss of memory examples of class 1 rises the more the larger their first feature, and
    that of examples of class 0 falls.
    """
    model = nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        model.weight.zero_()
    a = torch.linspace(0.1, 1.0, 10)
    mem_x = torch.cat([torch.stack([a, torch.zeros(10)], 1), torch.stack([a, torch.ones(10)], 1)])
    mem_y = torch.cat([torch.ones(10, dtype=torch.int64), torch.zeros(10, dtype=torch.int64)])
    return model, mem_x, mem_y


def test_mir_picks_the_examples_whose_loss_rises_most():
    model, mem_x, mem_y = _linear_case()
    loss = nn.functional.cross_entropy(model(torch.tensor([[1.0, 0.0]])), torch.tensor([0]))
    loss.backward()
    scores = mir_scores(model, 0.5, mem_x, mem_y)
    # by brute force: the loss change under an explicitly updated copy
    virtual = nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        virtual.weight.copy_(model.weight - 0.5 * model.weight.grad)
        want = nn.functional.cross_entropy(
            virtual(mem_x), mem_y, reduction="none"
        ) - nn.functional.cross_entropy(model(mem_x), mem_y, reduction="none")
    torch.testing.assert_close(scores, want)
    top = mir_select(scores, 3)
    assert sorted(top.tolist()) == [7, 8, 9]  # class 1 with the largest first feature
    assert (scores[:10] > 0).all() and (scores[10:] < 0).all()

    # the same through the MIR learner's retrieval
    lrn = MIR(model, (2,), 2, OCLConfig(memory_capacity=20, memory_batch=3, mir_subsample=20))
    lrn.memory.update(mem_x, mem_y)
    rx, ry = lrn._retrieve(torch.tensor([[1.0, 0.0]]), torch.tensor([0]))
    assert torch.equal(ry, torch.ones(3, dtype=torch.int64))
    assert sorted(rx[:, 0].tolist()) == pytest.approx([0.8, 0.9, 1.0])


def test_virtual_step_leaves_the_model_untouched():
    lrn = learner("mir")
    for xb, yb in batches(3):
        lrn.observe(xb, yb)
    model = lrn.model
    model.train()
    x, y = batches(1, seed=5)[0]
    nn.functional.cross_entropy(model(x), y).backward()
    before = snapshot(model)  # parameters and batch-norm running stats and counters
    grads = {n: p.grad.clone() for n, p in model.named_parameters()}
    mx, my = lrn.memory.sample(20)
    scores = mir_scores(model, 0.1, mx, my)
    assert scores.shape == (20,) and torch.isfinite(scores).all()
    assert same(before, snapshot(model))
    assert all(torch.equal(grads[n], p.grad) for n, p in model.named_parameters())
    assert model.training


def test_eru_penalty_grows_with_entropy_and_vanishes_with_lambda():
    ent = np.linspace(0, math.log(10), 20)
    vals = [eru_penalty(50.0, e, 1e-3, 1.0) for e in ent]
    assert all(b > a for a, b in pairwise(vals))
    assert [eru_penalty(50.0, 1.0, lam, 1.0) for lam in (1e-2, 1e-4, 1e-8, 0.0)] == sorted(
        [eru_penalty(50.0, 1.0, lam, 1.0) for lam in (1e-2, 1e-4, 1e-8, 0.0)], reverse=True
    )
    assert eru_penalty(50.0, 2.0, 0.0, 1.0) == 0.0
    assert eru_penalty(50.0, 2.0, 1e-12, 1.0) < 1e-9


def test_eru_with_lambda_zero_is_mir_and_its_gradient_is_the_weight_decay():
    mir, eru0 = learner("mir", seed=1), learner("eru", seed=1, eru_lambda=0.0)
    for xb, yb in batches(5):
        assert mir.observe(xb, yb) == eru0.observe(xb, yb)
    assert same(snapshot(mir.model), snapshot(eru0.model))

    # one more step: ERU's parameters = MIR's - lr · 2λ·exp(σ/τ)·θ (same retrieval, same σ)
    lam, tau, lr = 1e-2, 0.5, 0.1
    eru = learner("eru", seed=1, eru_lambda=lam, eru_tau=tau)
    eru.load_state_dict({**eru0.state_dict(), "config": eru._config_dict()})
    theta = {n: p.detach().clone() for n, p in eru.model.named_parameters()}
    x, y = batches(1, seed=9)[0]
    s_mir, s_eru = mir.observe(x, y), eru.observe(x, y)
    assert s_eru.entropy == s_mir.entropy and s_eru.n_mem == s_mir.n_mem
    coef = lam * math.exp(s_eru.entropy / tau)
    sq = sum(float(t.square().sum()) for t in theta.values())
    assert s_eru.penalty == pytest.approx(coef * sq, rel=1e-5)
    for n, p in eru.model.named_parameters():
        want = dict(mir.model.named_parameters())[n] - lr * 2 * coef * theta[n]
        torch.testing.assert_close(p, want, atol=1e-6, rtol=1e-5)


def test_er_learns_a_separable_stream():
    torch.manual_seed(0)
    model = nn.Sequential(nn.Flatten(), nn.Linear(4, 2))
    lrn = ER(model, (4,), 2, OCLConfig(memory_capacity=50))
    g = torch.Generator().manual_seed(0)
    for _ in range(60):
        y = torch.randint(0, 2, (10,), generator=g)
        x = torch.randn(10, 4, generator=g) * 0.3 + (2.0 * y - 1.0).unsqueeze(1)
        lrn.observe(x, y)
    yt = torch.randint(0, 2, (200,), generator=g)
    xt = torch.randn(200, 4, generator=g) * 0.3 + (2.0 * yt - 1.0).unsqueeze(1)
    assert (lrn.predict(xt) == yt).float().mean() > 0.95


def test_offline_fit_lowers_the_loss():
    torch.manual_seed(0)
    model = nn.Sequential(nn.Flatten(), nn.Linear(4, 2))
    off = Offline(model, (4,), 2, OfflineConfig(epochs=5, batch_size=10, lr=0.1), seed=0)
    g = torch.Generator().manual_seed(1)
    y = torch.randint(0, 2, (100,), generator=g)
    x = torch.randn(100, 4, generator=g) * 0.3 + (2.0 * y - 1.0).unsqueeze(1)
    losses = off.fit(x, y)
    assert len(losses) == 5 and losses[-1] < losses[0] * 0.5
    assert off.step_count == 50


def test_offline_adam_fits_small_inputs_sgd_barely_moves_on():
    """Inputs 30 times smaller than unit scale (like C_n's near-zero cells): Adam's
    per-parameter steps fit them in 10 epochs, plain SGD at the same epochs does not."""
    g = torch.Generator().manual_seed(1)
    y = torch.randint(0, 2, (200,), generator=g)
    x = (torch.randn(200, 4, generator=g) * 0.3 + (2.0 * y - 1.0).unsqueeze(1)) * 0.03
    finals = {}
    for opt, lr in (("sgd", 0.1), ("adam", 0.05)):
        torch.manual_seed(0)
        model = nn.Sequential(nn.Flatten(), nn.Linear(4, 2))
        off = Offline(model, (4,), 2, OfflineConfig(epochs=10, lr=lr, optimizer=opt), seed=0)
        assert isinstance(off.optimizer, torch.optim.Adam) == (opt == "adam")
        finals[opt] = off.fit(x, y)[-1]
    assert finals["adam"] < 0.3 < 0.55 < finals["sgd"]


def test_offline_config_rejects_an_unknown_optimizer():
    with pytest.raises(ConfigError, match="optimizer"):
        OfflineConfig(optimizer="rmsprop")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here")
def test_learners_run_on_cuda():
    lrn = make_learner("eru", tiny_model(), SHAPE, K, OCLConfig(memory_capacity=30), device="cuda")
    for x, y in batches(3):
        stats = lrn.observe(x, y)
    assert stats.n_mem == 10 and next(lrn.model.parameters()).is_cuda
    assert lrn.predict_proba(batches(1)[0][0]).device.type == "cpu"


def test_mir_scores_of_the_pooled_net_are_its_functional_calls():
    """MIR scores a "pooled" WheelPatchNet through `pooled_logits` (a function of the
    parameters, no reparametrisation): the same scores as `torch.func.functional_call` on the
    module with the real and the virtual parameters, and the model left as it was."""
    from torch.func import functional_call

    from arte.learning.wheelnet import WheelPatchNet

    torch.manual_seed(0)
    model = WheelPatchNet(num_classes=5, width=8, cell_width=8)
    x = torch.rand(12, 3, 10, 10)
    y = torch.randint(0, 5, (12,))
    nn.functional.cross_entropy(model(x[:4]), y[:4]).backward()
    before = snapshot(model)
    scores = mir_scores(model, 0.3, x, y)
    params = {n: p.detach() for n, p in model.named_parameters()}
    virtual = {n: p.detach() - 0.3 * p.grad for n, p in model.named_parameters()}
    with torch.no_grad():
        want = nn.functional.cross_entropy(
            functional_call(model, virtual, (x,)), y, reduction="none"
        ) - nn.functional.cross_entropy(functional_call(model, params, (x,)), y, reduction="none")
    torch.testing.assert_close(scores, want, rtol=1e-5, atol=1e-6)
    assert (scores != 0).any()
    assert same(before, snapshot(model))
    # the module's forward is the function of its own parameters
    torch.testing.assert_close(model(x), model.pooled_logits(x, dict(model.named_parameters())))
    with pytest.raises(ConfigError):
        WheelPatchNet(wheel="conv").pooled_logits(x, params)
