"""The continual-learning trainer: NCT, Joint, ER / ContextDepth, MonoDepthCL are configurations of one loop.

Public names: :class:`Trainer`, :class:`ReservoirBuffer`, and the counter-based random streams —
``step_rng(seed, stream, *counters)`` with the stream ids ``DATA_ORDER``, ``AUGMENT``, ``MEMORY_DRAW``,
``RESERVOIR``, ``EMA`` and ``CROP`` — with which a user (or tutorial 04) can replay any random decision of a
run.
"""

from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.continual.trainer import (
    AUGMENT,
    CROP,
    DATA_ORDER,
    EMA,
    MEMORY_DRAW,
    RESERVOIR,
    Trainer,
    step_rng,
)

__all__ = [
    "AUGMENT",
    "CROP",
    "DATA_ORDER",
    "EMA",
    "MEMORY_DRAW",
    "RESERVOIR",
    "ReservoirBuffer",
    "Trainer",
    "step_rng",
]
