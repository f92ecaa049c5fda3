"""Run the ``>>>`` examples of ``minidepthcl.models`` (the default ``testpaths`` skip them)."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["__init__", "_common", "resnet", "depth", "pose", "intrinsics", "presets", "build"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(
        "minidepthcl.models" if name == "__init__" else f"minidepthcl.models.{name}"
    )
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
