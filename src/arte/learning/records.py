"""Typed records the learners return."""

from __future__ import annotations

from typing import NamedTuple


class StepStats(NamedTuple):
    """What one `observe` step did.

    Attributes:
        step: 1-based index of this step in the learner's life (survives checkpoints).
        loss: total loss L = ce + penalty that the step descended.
        ce: cross-entropy part: mean CE of the new batch plus mean CE of the memory batch (the
            two are back-propagated separately and summed, as in Mai et al.'s ER and MIR).
        penalty: ERU's λ·exp(σ/τ)·‖θ‖² (0 for the other learners).
        entropy: σ, mean predictive entropy (nats) over the combined batch, before the step.
        n_new: incoming examples in the step.
        n_mem: memory examples replayed in the step.
        n_stored: incoming examples written into memory after the step.
        mem_size: examples in memory after the step.
    """

    step: int
    loss: float
    ce: float
    penalty: float
    entropy: float
    n_new: int
    n_mem: int
    n_stored: int
    mem_size: int
