"""The memory M: a reservoir buffer of un-augmented uint8 triplets (Vitter's Algorithm R).

One slot holds the three frames of a triplet (t-1, t, t+1), its intrinsics and its task id (the authors' code
stores no task id; we keep it for analysis). The memory budget is ``capacity x one triplet``. Every stream
sample that arrives (all epochs, all tasks) gets one reservoir decision
(:func:`minidepthcl.reference.memory.reservoir_slot`), so the buffer approximates a uniform sample of
everything seen.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from minidepthcl.reference.memory import reservoir_slot


class ReservoirBuffer:
    """Fixed-capacity replay memory.

    Args:
        capacity: number of slots (>= 0).
        frame_shape: ``(F, 3, H, W)`` of one sample's frames.
    """

    def __init__(self, capacity: int, frame_shape: tuple[int, int, int, int]) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 0:
            raise ValueError(f"capacity: expected an integer >= 0, got {capacity!r}")
        self.capacity = capacity
        self.frames = torch.zeros((capacity, *frame_shape), dtype=torch.uint8)
        self.K = torch.zeros((capacity, 3, 3), dtype=torch.float32)
        self.task = torch.full((capacity,), -1, dtype=torch.int64)
        self.n_seen = 0

    def __len__(self) -> int:
        return min(self.n_seen, self.capacity)

    def add(self, batch: dict[str, torch.Tensor], rng: np.random.Generator) -> None:
        """Offer every sample of a stream batch to the reservoir (one decision each, in batch order)."""
        for i in range(int(batch["frames"].shape[0])):
            slot = reservoir_slot(self.n_seen, self.capacity, rng)
            self.n_seen += 1
            if slot is not None:
                self.frames[slot] = batch["frames"][i]
                self.K[slot] = batch["K"][i]
                self.task[slot] = batch["task"][i]

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, torch.Tensor] | None:
        """``min(n, len)`` slots drawn uniformly without replacement, or None if the buffer is empty."""
        size = len(self)
        if size == 0 or n <= 0:
            return None
        idx = torch.from_numpy(np.sort(rng.choice(size, size=min(n, size), replace=False)))
        return {"frames": self.frames[idx], "K": self.K[idx], "task": self.task[idx]}

    def task_counts(self) -> dict[int, int]:
        """How many slots hold each task (analysis: the buffer holds past tasks in proportion)."""
        ids, counts = torch.unique(self.task[: len(self)], return_counts=True)
        return {int(i): int(c) for i, c in zip(ids, counts)}

    def state_dict(self) -> dict[str, Any]:
        n = len(self)
        return {
            "capacity": self.capacity,
            "n_seen": self.n_seen,
            "frames": self.frames[:n].clone(),
            "K": self.K[:n].clone(),
            "task": self.task[:n].clone(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"buffer: checkpoint capacity {state['capacity']} != configured {self.capacity}")
        n = int(state["frames"].shape[0])
        if tuple(state["frames"].shape[1:]) != tuple(self.frames.shape[1:]):
            raise ValueError("buffer: checkpoint frame shape does not match the configured image size")
        self.n_seen = int(state["n_seen"])
        self.frames[:n] = state["frames"]
        self.K[:n] = state["K"]
        self.task[:n] = state["task"]
