"""Multi-process training with ``torch.distributed`` (launched by ``torchrun``): the few collective operations
the trainer needs, and nothing when the run is a single process.

The rules (issue "Beyond the laptop"): every rank trains on its own shard of the stream and keeps its own
reservoir buffer; gradients are averaged by DistributedDataParallel; the EMA decision is drawn from a
rank-independent stream and the context model's buffers are broadcast from rank 0 after each update, so the
context model is identical on every rank; evaluation is sharded and gathered; rank 0 writes the files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands in the job (single process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def from_env() -> DistInfo:
    """The job layout ``torchrun`` exports (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``); 0 of 1 without it."""
    return DistInfo(
        rank=int(os.environ.get("RANK", 0)),
        world_size=int(os.environ.get("WORLD_SIZE", 1)),
        local_rank=int(os.environ.get("LOCAL_RANK", 0)),
    )


def init(device: str) -> DistInfo:
    """Join the process group when launched by ``torchrun`` (NCCL on CUDA, gloo on CPU)."""
    info = from_env()
    if info.enabled and not dist.is_initialized():
        backend = "nccl" if device.startswith("cuda") else "gloo"
        if backend == "nccl":
            torch.cuda.set_device(info.local_rank)
        dist.init_process_group(backend=backend)
    return info


def device_for(device: str, info: DistInfo) -> torch.device:
    """``cuda`` becomes this rank's GPU (``cuda:LOCAL_RANK``) in a multi-process job."""
    if device == "cuda" and info.enabled:
        return torch.device("cuda", info.local_rank)
    return torch.device(device)


def wrap(model: nn.Module, info: DistInfo, device: torch.device) -> nn.Module:
    """DistributedDataParallel around the working model (gradients averaged over ranks), or the model."""
    if not info.enabled:
        return model
    ids = [device.index] if device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids)


def shard(indices: np.ndarray, info: DistInfo) -> np.ndarray:
    """This rank's share of an index list (strided, so every rank gets the same count when divisible)."""
    return indices[info.rank :: info.world_size]


def all_gather(obj: Any, info: DistInfo) -> list[Any]:
    """Every rank's ``obj`` (picklable), in rank order; ``[obj]`` for a single process."""
    if not info.enabled:
        return [obj]
    out: list[Any] = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out


def broadcast_buffers_(module: nn.Module, info: DistInfo) -> None:
    """Copy rank 0's buffers (BatchNorm statistics) to every rank."""
    if info.enabled:
        for buffer in module.buffers():
            dist.broadcast(buffer, src=0)


def checksum(module: nn.Module) -> float:
    """A float summary of all parameters and buffers (to check that ranks agree)."""
    with torch.no_grad():
        return float(
            sum(t.double().abs().sum() for t in module.state_dict().values() if t.is_floating_point())
        )


def shutdown(info: DistInfo) -> None:
    """Leave the process group (end of a torchrun job)."""
    if info.enabled and dist.is_initialized():
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    if info.enabled:
        dist.barrier()
