"""Fixtures of the ops tests."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """The tests run tiny tensors: one intra-op thread avoids thread-pool hand-offs that dominate (and, on a
    busy 2-core machine, multiply) their run time. Restored afterwards."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
