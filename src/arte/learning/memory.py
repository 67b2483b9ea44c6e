"""Reservoir memory (the paper's eq. 2, Vitter's algorithm R) with preallocated tensors."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from arte.core.errors import CheckpointError, ConfigError, InputError
from arte.core.limits import MAX_MEMORY_BYTES, check_memory


def memory_bytes(capacity: int, example_shape: Sequence[int]) -> int:
    """Bytes a memory of `capacity` float32 examples of `example_shape` and their int64 labels
    takes (checked against `MAX_MEMORY_BYTES` before anything is allocated)."""
    per = 4
    for s in example_shape:
        per *= int(s)
    return int(capacity) * (per + 8)


class ReservoirMemory:
    """A fixed-capacity memory of (x, y) examples filled by reservoir sampling.

    After N examples have been offered, each of them is stored with probability
    min(1, capacity / N), independently of its position in the stream (eq. 2: the n-th example
    goes to slot j ~ U{0, ..., n - 1} if j < capacity).

    Args:
        capacity: number of slots (0 gives a memory that never stores anything).
        example_shape: shape of one example, e.g. `(3, 32, 32)`; examples are float32.
        generator: the torch.Generator all draws come from (a fresh one seeded with `seed` if
            None).
        seed: seed of the fresh generator.

    Tensors: `x` of shape `(capacity, *example_shape)` float32, `y` of shape `(capacity,)` int64;
    the first `len(self)` slots are filled.
    """

    def __init__(
        self,
        capacity: int,
        example_shape: Sequence[int],
        generator: torch.Generator | None = None,
        seed: int = 0,
    ) -> None:
        if capacity < 0:
            raise ConfigError(f"capacity must be >= 0, got {capacity}")
        shape = tuple(int(s) for s in example_shape)
        if not shape or any(s < 1 for s in shape):
            raise ConfigError(f"example_shape must be positive sizes, got {tuple(example_shape)}")
        most = MAX_MEMORY_BYTES // memory_bytes(1, shape)
        check_memory(
            "ReservoirMemory",
            "capacity",
            capacity,
            memory_bytes(capacity, shape),
            f"the replay memory of {shape} float32 examples",
            hint=f"at most {most} such examples",
        )
        self.capacity = capacity
        self.example_shape = shape
        self.x = torch.zeros((capacity, *shape), dtype=torch.float32)
        self.y = torch.zeros((capacity,), dtype=torch.int64)
        self.n_seen = 0
        self._size = 0
        if generator is None:
            generator = torch.Generator().manual_seed(seed)
        self.generator = generator

    def __len__(self) -> int:
        return self._size

    def update(self, x: torch.Tensor, y: torch.Tensor) -> int:
        """Offer a batch `x` `(B, *example_shape)`, `y` `(B,)` to the memory; returns how many
        examples were stored (filling an empty slot or replacing one)."""
        if tuple(x.shape[1:]) != self.example_shape or y.shape != (x.shape[0],):
            raise InputError(
                f"memory expects x (B, {self.example_shape}) and y (B,), got {tuple(x.shape)}, "
                f"{tuple(y.shape)}"
            )
        stored = 0
        xs = x.detach().to(device="cpu", dtype=torch.float32)
        ys = y.detach().to(device="cpu", dtype=torch.int64)
        for i in range(xs.shape[0]):
            self.n_seen += 1
            if self._size < self.capacity:
                slot = self._size
                self._size += 1
            else:
                slot = int(torch.randint(self.n_seen, (1,), generator=self.generator))
                if slot >= self.capacity:
                    continue
            self.x[slot] = xs[i]
            self.y[slot] = ys[i]
            stored += 1
        return stored

    def sample_indices(self, k: int) -> torch.Tensor:
        """Up to `k` distinct random slot indices, int64 `(min(k, len(self)),)`."""
        if k < 0:
            raise InputError(f"k must be >= 0, got {k}")
        n = self._size
        if n == 0 or k == 0:
            return torch.zeros((0,), dtype=torch.int64)
        if k >= n:
            return torch.randperm(n, generator=self.generator)
        return torch.randperm(n, generator=self.generator)[:k]

    def sample(self, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Random retrieval: up to `k` distinct stored examples `(x, y)`."""
        idx = self.sample_indices(k)
        return self.x[idx], self.y[idx]

    def state_dict(self) -> dict[str, object]:
        """Tensors and counters only (safe for `torch.load(weights_only=True)`)."""
        return {
            "capacity": self.capacity,
            "example_shape": list(self.example_shape),
            "x": self.x.clone(),
            "y": self.y.clone(),
            "n_seen": self.n_seen,
            "size": self._size,
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: Mapping[str, object]) -> None:
        """Restore a state from `state_dict`; raises CheckpointError (and changes nothing) if it
        does not fit this memory."""
        try:
            capacity = state["capacity"]
            shape = tuple(state["example_shape"])  # type: ignore[arg-type,var-annotated]
            x, y, gen = state["x"], state["y"], state["generator"]
            n_seen, size = state["n_seen"], state["size"]
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"memory state lacks a field: {exc}") from exc
        if capacity != self.capacity or shape != self.example_shape:
            raise CheckpointError(
                f"memory state is for capacity {capacity}, shape {shape}; this memory has "
                f"{self.capacity}, {self.example_shape}"
            )
        if not (
            isinstance(x, torch.Tensor)
            and isinstance(y, torch.Tensor)
            and isinstance(gen, torch.Tensor)
            and x.shape == self.x.shape
            and x.dtype == self.x.dtype
            and y.shape == self.y.shape
            and y.dtype == self.y.dtype
            and isinstance(n_seen, int)
            and isinstance(size, int)
            and 0 <= size <= self.capacity
            and n_seen >= size
        ):
            raise CheckpointError("memory state has tensors or counters of the wrong kind")
        probe = torch.Generator()
        try:
            probe.set_state(gen)
        except (RuntimeError, TypeError) as exc:
            raise CheckpointError(f"memory state has a bad generator state: {exc}") from exc
        self.x.copy_(x)
        self.y.copy_(y)
        self.n_seen = n_seen
        self._size = size
        self.generator.set_state(gen)
