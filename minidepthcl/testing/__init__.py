"""``minidepthcl.testing``: the NumPy reference as an oracle for *your* geometry and loss code.

Property-test an implementation (NumPy or Torch) against :mod:`minidepthcl.reference` with the hypothesis
strategies that ``tests/ops`` uses for the Torch mirror (:mod:`minidepthcl.testing.strategies`) and one call::

    from minidepthcl.testing import assert_matches_reference

    def test_my_warp():
        assert_matches_reference(my_view_synthesis, "warp.view_synthesis", backend="torch", atol=1e-6)

See ``minidepthcl/testing/README.md`` for a worked example: a bilinear sampler with the ``align_corners``
mistake common in monodepth2 forks, and the counterexample hypothesis finds for it. Requires ``hypothesis``
(the ``dev`` extra).
"""

try:
    import hypothesis  # noqa: F401
except ImportError as error:  # a clear message instead of one from deep inside the strategies
    raise ImportError(
        "minidepthcl.testing needs hypothesis: pip install hypothesis (or the 'dev' extra of minidepthcl)"
    ) from error

from minidepthcl.testing import strategies
from minidepthcl.testing.oracle import assert_close, assert_matches_reference, reference_function, to_numpy
from minidepthcl.testing.strategies import INPUTS, Seed

__all__ = [
    "INPUTS",
    "Seed",
    "assert_close",
    "assert_matches_reference",
    "reference_function",
    "strategies",
    "to_numpy",
]
