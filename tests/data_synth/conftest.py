"""Shared tiny renders (module-cached): rendering is deterministic, so tests may share sequences."""

from __future__ import annotations

import functools

import pytest

from data_synth import render_sequence

SIZE = (24, 80)
FRAMES = 5


@functools.cache
def tiny_sequence(
    domain: str, index: int = 0, split: str = "test", size: tuple[int, int] = SIZE, frames: int = FRAMES
) -> dict:
    return render_sequence(domain, seed=0, split=split, index=index, size=size, frames=frames)


@pytest.fixture
def tiny():
    """``tiny(domain, index=0, split="test", size=(24, 80), frames=5)`` -> a (cached) rendered sequence
    dict."""
    return tiny_sequence
