"""Online continual learners behind one interface: FineTune, ER, MIR, ERU, and Offline.

Every learner owns a model (any `nn.Module` from `(B, *example_shape)` float32 to `(B, K)`
logits), an optimizer (plain SGD, or Adam: `OCLConfig.optimizer`), a `torch.Generator` seeded from `seed` (all of its random draws
come from it: same seed, same model init outside, same stream -> same run), and, for the
memory-based ones, a `ReservoirMemory`.

One `observe(x, y)` step, as in Mai et al. (2022):

1. forward the incoming batch, back-propagate its mean cross-entropy;
2. retrieve a memory batch (ER: random; MIR/ERU: MIR scoring, which uses the gradient of 1);
3. forward the memory batch, back-propagate its mean cross-entropy (gradients add up);
4. ERU only: add the gradient of λ·exp(σ/τ)·‖θ‖², σ the detached mean predictive entropy over
   new + memory examples;
5. one SGD step;
6. offer the incoming batch to the reservoir memory.

`observe` checks shapes, dtypes and labels first and raises `InputError` before any update.
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.learning.config import OCLConfig, OfflineConfig
from arte.learning.losses import class_loss
from arte.learning.memory import ReservoirMemory
from arte.learning.records import StepStats
from arte.learning.retrieval import mir_scores, mir_select

STATE_VERSION = 1


def mean_entropy(logits: torch.Tensor) -> torch.Tensor:
    """Mean predictive entropy (nats) of `(B, K)` logits, a 0-d tensor."""
    logp = F.log_softmax(logits, dim=1)
    return -(logp.exp() * logp).sum(dim=1).mean()


def eru_coefficient(entropy: float, lam: float, tau: float) -> float:
    """λ·exp(σ/τ): the ERU weight on ‖θ‖² for a (detached) entropy σ."""
    return lam * math.exp(entropy / tau)


def eru_penalty(sq_norm: float, entropy: float, lam: float, tau: float) -> float:
    """λ·exp(σ/τ)·‖θ‖² for a squared parameter norm and a (detached) entropy σ."""
    return eru_coefficient(entropy, lam, tau) * sq_norm


def mirror_half(x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """`x` `(B, ..., W)` with each example flipped along its last axis with probability 1/2
    (one draw of `generator` per example); a new tensor, `x` unchanged. The learners' `mirror`
    setting: for ARTE's C_n patches, the robot's left and right wheels swapped."""
    if x.shape[0] == 0:
        return x
    flip = torch.rand(x.shape[0], generator=generator) < 0.5
    flip = flip.to(x.device).view(-1, *([1] * (x.ndim - 1)))
    return torch.where(flip, x.flip(-1), x)


def _as_tensor(name: str, value: object) -> torch.Tensor:
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value)
    if isinstance(value, torch.Tensor):
        return value
    raise InputError(f"{name} must be a torch.Tensor or numpy array, got {type(value).__name__}")


def channels_last_safe(model: nn.Module, example_shape: Sequence[int]) -> bool:
    """Whether `model` can run in torch's channels-last memory format on examples of
    `example_shape` `(C, H, W)` without meeting the oneDNN fault: every convolution's input and
    output keep a spatial size above 1 × 1 in both directions.

    oneDNN's CPU convolutions have aborted or segfaulted in `backward` on channels-last tensors
    whose height or width is 1 (a reduced ResNet18 on 8 × 8 images reaches 1 × 1 in its last
    stage), and whether a given CPU crashes varies. Probed with one forward pass of a zero
    example in the contiguous format, eval mode, no gradient (batch-norm statistics untouched).
    """
    shape = tuple(int(s) for s in example_shape)
    if len(shape) != 3:
        return False
    sizes: list[tuple[int, ...]] = []

    def hook(_m: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> None:
        sizes.append(tuple(inputs[0].shape[-2:]))
        sizes.append(tuple(output.shape[-2:]))

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    was_training = model.training
    model.eval()
    try:
        device = next((p.device for p in model.parameters()), torch.device("cpu"))
        with torch.no_grad():
            model(torch.zeros((1, *shape), device=device))
    except (RuntimeError, InputError):
        return False
    finally:
        for h in handles:
            h.remove()
        model.train(was_training)
    return bool(sizes) and all(min(s) > 1 for s in sizes)


class Learner(abc.ABC):
    """Base class: owns the model, optimizer, RNG and counters; checks input; checkpoints.

    Subclasses set `name` and implement `observe`.
    """

    name: ClassVar[str] = "learner"
    ADDED_SETTINGS: ClassVar[dict[str, Any]] = {}
    """Config fields added after states were first saved, with the value that reads a state
    without them as it behaved (compared by `_validate_state`)."""

    def __init__(
        self,
        model: nn.Module,
        example_shape: Sequence[int],
        num_classes: int,
        lr: float,
        seed: int = 0,
        device: str | torch.device = "cpu",
        max_batch: int = 4096,
        channels_last: bool = False,
    ) -> None:
        shape = tuple(int(s) for s in example_shape)
        if not shape or any(s < 1 for s in shape):
            raise ConfigError(f"example_shape must be positive sizes, got {tuple(example_shape)}")
        if num_classes < 2:
            raise ConfigError(f"num_classes must be >= 2, got {num_classes}")
        self.device = torch.device(device)
        self.example_shape = shape
        self.memory_format = torch.contiguous_format
        self.model = model.to(self.device)
        if channels_last and len(shape) == 3 and channels_last_safe(self.model, shape):
            self.memory_format = torch.channels_last
        elif channels_last and len(shape) == 3:
            warnings.warn(
                f"channels_last ignored: the model reaches a 1-pixel-wide feature map on "
                f"examples of shape {shape}, where oneDNN's channels-last convolutions can "
                f"crash; running in the contiguous format",
                RuntimeWarning,
                stacklevel=3,
            )
        if self.memory_format is torch.channels_last:
            self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.num_classes = num_classes
        self.max_batch = max_batch
        self.seed = seed
        self.generator = torch.Generator().manual_seed(seed)
        self.optimizer: torch.optim.Optimizer = torch.optim.SGD(
            [p for p in self.model.parameters() if p.requires_grad], lr=lr
        )
        self.step_count = 0
        self._probe_model()

    # ---- input checks -------------------------------------------------------------------
    def _probe_model(self) -> None:
        """Check once that the model maps `example_shape` to `num_classes` logits (eval mode,
        no gradient: batch-norm statistics are not touched)."""
        was_training = self.model.training
        self.model.eval()
        try:
            with torch.no_grad():
                out = self.model(self.to_model(torch.zeros((1, *self.example_shape))))
        except (RuntimeError, InputError) as exc:
            raise ConfigError(
                f"model does not accept examples of shape {self.example_shape}: {exc}"
            ) from exc
        finally:
            self.model.train(was_training)
        if tuple(out.shape) != (1, self.num_classes):
            raise ConfigError(
                f"model maps {self.example_shape} to {tuple(out.shape[1:])}, expected "
                f"({self.num_classes},) logits"
            )

    def to_model(self, x: torch.Tensor) -> torch.Tensor:
        """A batch on the learner's device, float32, in the model's memory format."""
        return x.to(device=self.device, dtype=torch.float32).contiguous(
            memory_format=self.memory_format
        )

    def _train_view(self, x: torch.Tensor, mirror: bool) -> torch.Tensor:
        """The batch a training step's loss sees: `x`, or with `mirror` each example flipped
        left to right with probability 1/2 (`mirror_half`, on the learner's generator)."""
        return self.to_model(mirror_half(x, self.generator)) if mirror else x

    def check_x(self, x: object) -> torch.Tensor:
        """Validate a batch of examples; returns it as float32 on the learner's device."""
        t = _as_tensor("x", x)
        if t.ndim != len(self.example_shape) + 1 or tuple(t.shape[1:]) != self.example_shape:
            raise InputError(f"x must have shape (B, {self.example_shape}), got {tuple(t.shape)}")
        if not t.is_floating_point():
            raise InputError(f"x must be a floating tensor, got {t.dtype}")
        if t.shape[0] < 1:
            raise InputError("x is an empty batch")
        if not bool(torch.isfinite(t).all()):
            raise InputError("x contains NaN or infinite values")
        return self.to_model(t)

    def check_xy(self, x: object, y: object) -> tuple[torch.Tensor, torch.Tensor]:
        """Validate an incoming labelled batch (shapes, dtypes, label range)."""
        xt = self.check_x(x)
        yt = _as_tensor("y", y)
        if xt.shape[0] > self.max_batch:
            raise InputError(f"batch of {xt.shape[0]} exceeds max_batch {self.max_batch}")
        if yt.shape != (xt.shape[0],):
            raise InputError(f"y must have shape ({xt.shape[0]},), got {tuple(yt.shape)}")
        if yt.is_floating_point() or yt.is_complex() or yt.dtype == torch.bool:
            raise InputError(f"y must hold integer labels, got {yt.dtype}")
        lo, hi = int(yt.min()), int(yt.max())
        if lo < 0 or hi >= self.num_classes:
            raise InputError(f"labels must lie in [0, {self.num_classes}), got range [{lo}, {hi}]")
        return xt, yt.to(device=self.device, dtype=torch.int64)

    # ---- interface ----------------------------------------------------------------------
    @abc.abstractmethod
    def observe(self, x: torch.Tensor, y: torch.Tensor) -> StepStats:
        """One training step on an incoming labelled batch; each learner defines it."""

    def predict_proba(self, x: torch.Tensor, chunk: int = 1024) -> torch.Tensor:
        """Class probabilities `(B, K)` float32 on CPU, in eval mode, without gradients."""
        xt = self.check_x(x)
        was_training = self.model.training
        self.model.eval()
        try:
            with torch.no_grad():
                out = [
                    F.softmax(self.model(xt[i : i + chunk]), dim=1).cpu()
                    for i in range(0, xt.shape[0], chunk)
                ]
        finally:
            self.model.train(was_training)
        return torch.cat(out)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        """Most probable class `(B,)` int64."""
        return self.predict_proba(x).argmax(dim=1)

    # ---- state --------------------------------------------------------------------------
    def _config_dict(self) -> dict[str, Any]:
        return {}

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        return None

    def state_dict(self) -> dict[str, Any]:
        """Everything a resume needs, as tensors and plain values (weights_only-safe)."""
        return {
            "version": STATE_VERSION,
            "learner": self.name,
            "config": self._config_dict(),
            "example_shape": list(self.example_shape),
            "num_classes": self.num_classes,
            "model": {k: v.detach().cpu().clone() for k, v in self.model.state_dict().items()},
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "step_count": self.step_count,
            "generator": self.generator.get_state(),
            "torch_rng": torch.get_rng_state(),
            "extra": self._extra_state(),
        }

    def _validate_state(self, state: Mapping[str, Any]) -> None:
        if not isinstance(state, Mapping):
            raise CheckpointError(f"learner state must be a mapping, got {type(state).__name__}")
        version = state.get("version")
        if version != STATE_VERSION:
            raise CheckpointError(
                f"learner state has version {version!r}, this ARTE reads {STATE_VERSION}"
            )
        if state.get("learner") != self.name:
            raise CheckpointError(
                f"state is of learner {state.get('learner')!r}, this learner is {self.name!r}"
            )
        config = state.get("config")
        if isinstance(config, Mapping):  # settings added later read as their old behaviour
            config = {**self.ADDED_SETTINGS, **config}
        if config != self._config_dict():
            raise CheckpointError(
                f"state has config {state.get('config')!r}, this learner has {self._config_dict()!r}"
            )
        if list(state.get("example_shape", [])) != list(self.example_shape) or state.get(
            "num_classes"
        ) != (self.num_classes):
            raise CheckpointError(
                f"state is for examples {state.get('example_shape')} with "
                f"{state.get('num_classes')} classes; this learner has {list(self.example_shape)}"
                f" with {self.num_classes}"
            )
        model_state = state.get("model")
        own = self.model.state_dict()
        if not isinstance(model_state, Mapping) or set(model_state) != set(own):
            raise CheckpointError("state's model tensors do not match this model's names")
        for k, v in own.items():
            w = model_state[k]
            if not isinstance(w, torch.Tensor) or w.shape != v.shape or w.dtype != v.dtype:
                raise CheckpointError(f"state's model tensor {k!r} does not match this model")
            if w.is_floating_point() and not bool(torch.isfinite(w).all()):
                raise CheckpointError(f"state's model tensor {k!r} holds NaN or inf")
        for key in ("generator", "torch_rng"):
            if not isinstance(state.get(key), torch.Tensor):
                raise CheckpointError(f"state's {key} is not a tensor")
        if not isinstance(state.get("step_count"), int) or not isinstance(
            state.get("optimizer"), Mapping
        ):
            raise CheckpointError("state's step_count or optimizer is of the wrong kind")

    def check_state(self, state: Mapping[str, Any]) -> None:
        """Raise CheckpointError if `state` would not load (changes nothing)."""
        self._validate_state(state)

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`'s output. Also restores torch's global CPU RNG (models with
        dropout draw from it). Raises CheckpointError and leaves this learner as it was if the
        state does not fit."""
        self._validate_state(state)
        backup = self.state_dict()
        try:
            self._apply_state(state)
        except Exception as exc:
            self._apply_state(backup)
            if isinstance(exc, CheckpointError):
                raise
            raise CheckpointError(f"state could not be applied: {exc}") from exc

    def _apply_state(self, state: Mapping[str, Any]) -> None:
        probe = torch.Generator()
        probe.set_state(state["generator"])  # fails before anything is changed
        probe_params = [
            p.detach().clone().requires_grad_() for p in self.optimizer.param_groups[0]["params"]
        ]
        opt_probe: torch.optim.Optimizer = (
            torch.optim.Adam(probe_params, lr=1.0)
            if isinstance(self.optimizer, torch.optim.Adam)
            else torch.optim.SGD(probe_params, lr=1.0)
        )
        opt_probe.load_state_dict(copy.deepcopy(state["optimizer"]))
        with torch.no_grad():
            self.model.load_state_dict(state["model"], strict=True)
        self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self._load_extra_state(state["extra"])
        self.step_count = int(state["step_count"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])


class OnlineLearner(Learner):
    """Base of the streaming learners (FineTune, ER, MIR, ERU): one step per incoming batch."""

    uses_memory: ClassVar[bool] = True
    ADDED_SETTINGS: ClassVar[dict[str, Any]] = {
        "iterations": 1,
        "label_sigma": 0.0,
        "optimizer": "sgd",
        "mirror": False,
    }

    def __init__(
        self,
        model: nn.Module,
        example_shape: Sequence[int],
        num_classes: int,
        config: OCLConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.config = config if config is not None else OCLConfig()
        super().__init__(
            model,
            example_shape,
            num_classes,
            lr=self.config.lr,
            seed=seed,
            device=device,
            max_batch=self.config.max_batch,
            channels_last=self.config.channels_last,
        )
        capacity = self.config.memory_capacity if self.uses_memory else 0
        if self.uses_memory and capacity < 1:
            raise ConfigError(
                f"OCLConfig.memory_capacity={capacity}: {type(self).__name__} replays a memory "
                f"and needs at least 1 slot (0 would make it FineTune; use method 'ft')"
            )
        self.memory = ReservoirMemory(capacity, self.example_shape, generator=self.generator)
        self._params = [p for p in self.model.parameters() if p.requires_grad]
        if self.config.optimizer == "adam":
            # fused: one kernel over all the parameters (torch's default on CPU runs one per
            # tensor: 0.9 ms a step on WheelPatchNet's 8 tensors against 0.25); the same update
            # within float rounding
            self.optimizer = torch.optim.Adam(self._params, lr=self.config.lr, fused=True)

    def _config_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self.config)

    def _extra_state(self) -> dict[str, Any]:
        return {"memory": self.memory.state_dict()}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        self.memory.load_state_dict(state["memory"])

    def _validate_state(self, state: Mapping[str, Any]) -> None:
        super()._validate_state(state)
        extra = state.get("extra")
        if not isinstance(extra, Mapping) or not isinstance(extra.get("memory"), Mapping):
            raise CheckpointError("state lacks the memory")
        # A dry run on a scratch memory of the same geometry checks the memory state fully.
        scratch = ReservoirMemory(self.memory.capacity, self.example_shape)
        scratch.load_state_dict(extra["memory"])
        n = len(scratch)
        labels, examples = scratch.y[:n], scratch.x[:n]
        if n and (int(labels.min()) < 0 or int(labels.max()) >= self.num_classes):
            raise CheckpointError(
                f"memory labels span [{int(labels.min())}, {int(labels.max())}]; this learner has "
                f"{self.num_classes} classes"
            )
        if n and examples.is_floating_point() and not bool(torch.isfinite(examples).all()):
            raise CheckpointError("memory examples hold NaN or inf")

    def _retrieve(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Memory batch `(x, y)` for this step; called after the new batch's backward pass."""
        mx, my = self.memory.sample(self.config.memory_batch)
        return mx, my

    def _penalty(self, entropy: float) -> float:
        """Add a regulariser's gradient to `param.grad` and return its value (0 by default)."""
        return 0.0

    def observe(self, x: torch.Tensor, y: torch.Tensor) -> StepStats:
        """Online step(s) on an incoming batch `x` `(B, *example_shape)`, `y` `(B,)`:
        `OCLConfig.iterations` optimiser steps, each with a fresh memory batch, then the
        memory takes the batch once. The stats are the last step's."""
        xt, yt = self.check_xy(x, y)
        self.model.train()
        for _ in range(self.config.iterations - 1):
            self._step(xt, yt)
        return self._step(xt, yt, store=True)

    def rehearse(self, x: torch.Tensor, y: torch.Tensor) -> StepStats:
        """One optimiser step on a batch that is not new (one drawn from the memory, or one
        `observe` already took): its loss, a memory batch drawn at random (ER's retrieval, for
        every learner), the regulariser (ERU's loss); the memory is not offered the batch and
        `step_count` (incoming batches) does not change. The loop's replay between arrivals
        (`ArteConfig.replay_steps`).

        Why at random, for MIR and ERU too: MIR's criterion (eq. 1) is the interference of a
        *new* batch's update with what the memory holds. Between arrivals there is no new
        batch; scored against a batch of the memory itself, MIR picks the stored examples
        that contradict the rest of the memory (under C_r's label noise, mostly the noisy
        ones), and twenty such steps a batch flattened the model: held out by seed (seeds
        0-3 of env1-3, `scripts/adapt_lab.py ... rehearse=er`) ERU's online Spearman after 500
        samples went from 0.21 / 0.36 / 0.44 to 0.25 / 0.38 / 0.46, ER's own, and its
        contrast between the bands grew (docs/arte.md, "MIR between arrivals"). At an arrival
        (`observe`) MIR and ERU retrieve as the paper's Algorithm 1 does."""
        xt, yt = self.check_xy(x, y)
        self.model.train()
        return self._step(xt, yt, random_memory=True)

    def _step(
        self,
        xt: torch.Tensor,
        yt: torch.Tensor,
        store: bool = False,
        random_memory: bool = False,
    ) -> StepStats:
        self.optimizer.zero_grad(set_to_none=True)
        logits = self.model(self._train_view(xt, self.config.mirror))
        ce_new = class_loss(logits, yt, self.config.label_sigma)
        ce_new.backward()
        ce = float(ce_new.detach())
        ent_sum = float(mean_entropy(logits.detach())) * xt.shape[0]
        n_mem = 0
        if len(self.memory) > 0:
            # `random_memory`: ER's random batch whatever the learner (a rehearse step)
            retrieve = OnlineLearner._retrieve if random_memory else type(self)._retrieve
            mx, my = retrieve(self, xt, yt)
            n_mem = int(mx.shape[0])
            if n_mem > 0:
                mx, my = self.to_model(mx), my.to(self.device)
                mem_logits = self.model(self._train_view(mx, self.config.mirror))
                ce_mem = class_loss(mem_logits, my, self.config.label_sigma)
                ce_mem.backward()
                ce += float(ce_mem.detach())
                ent_sum += float(mean_entropy(mem_logits.detach())) * n_mem
        entropy = ent_sum / (xt.shape[0] + n_mem)
        penalty = self._penalty(entropy)
        self.optimizer.step()
        n_stored = self.memory.update(xt, yt) if self.uses_memory and store else 0
        if store:
            self.step_count += 1
        return StepStats(
            step=self.step_count,
            loss=ce + penalty,
            ce=ce,
            penalty=penalty,
            entropy=entropy,
            n_new=int(xt.shape[0]),
            n_mem=n_mem,
            n_stored=n_stored,
            mem_size=len(self.memory),
        )


class FineTune(OnlineLearner):
    """FT: SGD on the incoming batch only; no memory."""

    name = "ft"
    uses_memory = False


class ER(OnlineLearner):
    """ER (Chaudhry et al. 2019): incoming batch + a random memory batch; reservoir update."""

    name = "er"


class MIR(OnlineLearner):
    """MIR (Aljundi et al. 2019): incoming batch + the `memory_batch` examples, out of a random
    subsample of `mir_subsample`, whose loss rises most under a virtual SGD step along the
    incoming batch's gradient (eq. 1). The real model is not touched by the virtual step."""

    name = "mir"

    def _retrieve(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        sx, sy = self.memory.sample(self.config.mir_subsample)
        if sx.shape[0] <= self.config.memory_batch:
            return sx, sy
        scores = mir_scores(
            self.model, self.config.lr, self.to_model(sx), sy.to(self.device),
            self.config.label_sigma,
        )  # fmt: skip
        keep = mir_select(scores, self.config.memory_batch).cpu()
        return sx[keep], sy[keep]


class ERU(MIR):
    """ERU (the paper's Algorithm 1): MIR retrieval and the loss
    L = CE + λ·exp(σ/τ)·‖θ‖², σ the mean predictive entropy of the combined batch (detached, so
    its gradient is 2·λ·exp(σ/τ)·θ: an entropy-scaled weight decay over all trainable
    parameters, batch-norm scales and shifts included)."""

    name = "eru"

    def _penalty(self, entropy: float) -> float:
        lam = self.config.eru_lambda
        if lam == 0.0:
            return 0.0
        coef = eru_coefficient(entropy, lam, self.config.eru_tau)
        with torch.no_grad():
            params = [p.detach() for p in self._params]
            sq = float(torch.stack(torch._foreach_norm(params)).square().sum())
            for p in self._params:
                if p.grad is None:
                    p.grad = torch.zeros_like(p)
            grads = [p.grad for p in self._params if p.grad is not None]
            torch._foreach_add_(grads, params, alpha=2.0 * coef)
        return coef * sq


ONLINE_LEARNERS: dict[str, type[OnlineLearner]] = {
    cls.name: cls for cls in (FineTune, ER, MIR, ERU)
}


def make_learner(
    method: str,
    model: nn.Module,
    example_shape: Sequence[int],
    num_classes: int,
    config: OCLConfig | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> OnlineLearner:
    """Build an online learner by name: 'ft', 'er', 'mir' or 'eru'."""
    try:
        cls = ONLINE_LEARNERS[method.lower()]
    except KeyError:
        raise ConfigError(
            f"unknown method {method!r}; choose one of {sorted(ONLINE_LEARNERS)}"
        ) from None
    return cls(model, example_shape, num_classes, config=config, seed=seed, device=device)


class Offline(Learner):
    """Off: plain minibatch SGD for several epochs over a fixed dataset (the paper's Off model).

    `fit(x, y)` runs the epochs; `observe(x, y)` is one SGD step on one minibatch (what `fit`
    calls). The pipeline's off mode fits once on the offline data and never observes online.
    """

    ADDED_SETTINGS: ClassVar[dict[str, Any]] = {"label_sigma": 0.0, "mirror": False}

    name = "off"

    def __init__(
        self,
        model: nn.Module,
        example_shape: Sequence[int],
        num_classes: int,
        config: OfflineConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.config = config if config is not None else OfflineConfig()
        super().__init__(
            model,
            example_shape,
            num_classes,
            lr=self.config.lr,
            seed=seed,
            device=device,
            channels_last=self.config.channels_last,
        )
        params = [p for p in self.model.parameters() if p.requires_grad]
        if self.config.optimizer == "adam":
            self.optimizer = torch.optim.Adam(
                params, lr=self.config.lr, weight_decay=self.config.weight_decay
            )
        elif self.config.momentum or self.config.weight_decay:
            self.optimizer = torch.optim.SGD(
                params,
                lr=self.config.lr,
                momentum=self.config.momentum,
                weight_decay=self.config.weight_decay,
            )

    def _config_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self.config)

    def observe(self, x: torch.Tensor, y: torch.Tensor) -> StepStats:
        xt, yt = self.check_xy(x, y)
        self.model.train()
        self.optimizer.zero_grad(set_to_none=True)
        logits = self.model(self._train_view(xt, self.config.mirror))
        loss = class_loss(logits, yt, self.config.label_sigma)
        loss.backward()
        self.optimizer.step()
        self.step_count += 1
        value = float(loss.detach())
        return StepStats(
            step=self.step_count,
            loss=value,
            ce=value,
            penalty=0.0,
            entropy=float(mean_entropy(logits.detach())),
            n_new=int(xt.shape[0]),
            n_mem=0,
            n_stored=0,
            mem_size=0,
        )

    def fit(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        progress: Callable[[int, int], None] | None = None,
    ) -> list[float]:
        """`config.epochs` reshuffled passes over `x` `(N, *example_shape)`, `y` `(N,)`.

        Returns the mean loss of each epoch; `progress(epoch, epochs)` after each."""
        xt, yt = self.check_xy_dataset(x, y)
        losses = []
        bs = self.config.batch_size
        for epoch in range(self.config.epochs):
            order = torch.randperm(xt.shape[0], generator=self.generator)
            total = 0.0
            for i in range(0, xt.shape[0], bs):
                idx = order[i : i + bs]
                total += self.observe(xt[idx], yt[idx]).loss * idx.shape[0]
            losses.append(total / xt.shape[0])
            if progress is not None:
                progress(epoch + 1, self.config.epochs)
        return losses

    def check_xy_dataset(self, x: object, y: object) -> tuple[torch.Tensor, torch.Tensor]:
        """`check_xy` without the batch-size limit (a whole dataset)."""
        saved, self.max_batch = self.max_batch, 2**62
        try:
            return self.check_xy(x, y)
        finally:
            self.max_batch = saved
