"""Test-session settings shared by every test directory."""

import torch

# One thread: the tests use tiny tensors, and OpenMP's 2-thread barriers slow small convolutions down by an
# order of magnitude whenever the other core is busy.
torch.set_num_threads(1)
