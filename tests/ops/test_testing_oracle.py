"""minidepthcl.testing: the README example runs, wrong implementations are caught, right ones pass."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import strategies as st

from minidepthcl.reference import smoothness as rsmooth
from minidepthcl.reference import warp as rwarp
from minidepthcl.testing import assert_matches_reference, reference_function, strategies

README = Path(__file__).resolve().parents[2] / "minidepthcl" / "testing" / "README.md"


def _readme_example() -> dict:
    """The worked example's code block, executed up to (not including) the two assert calls."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    code = next(b for b in blocks if "wrong_bilinear_sample" in b)
    definitions = code.split("\nassert_matches_reference(")[0]
    namespace: dict = {}
    exec(compile(definitions, str(README), "exec"), namespace)
    return namespace


def test_readme_example_wrong_align_corners_is_caught_with_the_documented_counterexample() -> None:
    ns = _readme_example()
    with pytest.raises(AssertionError) as info:
        assert_matches_reference(
            ns["wrong_bilinear_sample"], "warp.bilinear_sample", backend="torch", atol=1e-6
        )
    message = str(info.value)
    assert "smallest counterexample" in message
    assert "max |user - reference| = 0.75" in message
    assert "user 0.25, reference 1.0" in message
    assert "image: shape (1, 1, 2, 2)" in message and "pix: shape (1, 2, 1, 1)" in message
    readme = README.read_text()
    assert "max |user - reference| = 0.75" in readme and "user 0.25, reference 1.0" in readme


def test_readme_example_right_sampler_passes() -> None:
    ns = _readme_example()
    assert_matches_reference(ns["right_bilinear_sample"], "warp.bilinear_sample", backend="torch", atol=1e-6)


def _monodepth2_style_view_synthesis(source, depth, K, T, padding="zeros"):
    """A whole warp with the align_corners mistake inside (normalise for True, sample with False)."""
    B, _, H, W = source.shape
    v, u = torch.meshgrid(
        torch.arange(H, dtype=source.dtype), torch.arange(W, dtype=source.dtype), indexing="ij"
    )
    pix = torch.stack([u, v, torch.ones_like(u)]).reshape(3, -1)
    cam = depth.reshape(B, 1, -1) * (torch.linalg.inv(K) @ pix)
    cam = T[:, :3, :3] @ cam + T[:, :3, 3:]
    p = K @ cam
    p = p[:, :2] / p[:, 2:].clamp_min(1e-6)
    grid = torch.stack([p[:, 0] / (W - 1) * 2 - 1, p[:, 1] / (H - 1) * 2 - 1], -1).reshape(B, H, W, 2)
    return torch.nn.functional.grid_sample(source, grid, padding_mode=padding, align_corners=False)


def test_wrong_view_synthesis_is_caught() -> None:
    with pytest.raises(AssertionError, match=r"warp\.view_synthesis does not match the reference"):
        assert_matches_reference(
            _monodepth2_style_view_synthesis, "warp.view_synthesis", backend="torch", atol=1e-6
        )


def test_numpy_backend_catches_a_smoothness_without_mean_normalisation() -> None:
    def unnormalised(disp, image):
        wx = np.exp(-np.abs(np.diff(image, axis=-1)).mean(1, keepdims=True))
        wy = np.exp(-np.abs(np.diff(image, axis=-2)).mean(1, keepdims=True))
        return float(
            (np.abs(np.diff(disp, axis=-1)) * wx).mean() + (np.abs(np.diff(disp, axis=-2)) * wy).mean()
        )

    assert_matches_reference(rsmooth.smoothness_loss, "smoothness.smoothness_loss")  # the reference itself
    with pytest.raises(AssertionError, match=r"smoothness\.smoothness_loss does not match"):
        assert_matches_reference(unnormalised, "smoothness.smoothness_loss")


def test_random_functions_get_equally_seeded_generators() -> None:
    def replay(height, width, rng):
        return reference_function("objective.crop_window")(height, width, rng)

    assert_matches_reference(replay, "objective.crop_window", max_examples=20)

    def off_by_one_draw(height, width, rng):
        rng.random()  # one extra draw: every later window differs
        return reference_function("objective.crop_window")(height, width, rng)

    with pytest.raises(AssertionError, match=r"objective\.crop_window"):
        assert_matches_reference(off_by_one_draw, "objective.crop_window", max_examples=20)


def test_in_place_functions_are_compared_through_their_first_argument() -> None:
    from minidepthcl import ops

    assert_matches_reference(
        ops.memory.ema_update_, "memory.ema_update", backend="torch", rtol=1e-12, max_examples=10
    )


def test_errors_must_match_where_the_reference_rejects_the_input() -> None:
    unbatched = st.fixed_dictionaries(
        {
            "image": st.just(np.ones((1, 3, 4))),
            "pix": st.just(np.zeros((1, 2, 2, 2))),
            "padding": st.just("zeros"),
        }
    )
    lenient = lambda image, pix, padding="zeros": np.zeros((1, 1, 2, 2))  # noqa: E731 - accepts anything
    with pytest.raises(AssertionError, match="reference raised ValueError"):
        assert_matches_reference(lenient, "warp.bilinear_sample", inputs=unbatched, max_examples=1)
    assert_matches_reference(
        rwarp.bilinear_sample, "warp.bilinear_sample", inputs=unbatched, max_examples=1, match_messages=True
    )


def test_registry_covers_every_reference_function() -> None:
    import importlib
    import inspect

    for module in ("camera", "warp", "photometric", "smoothness", "objective", "memory", "metrics"):
        mod = importlib.import_module(f"minidepthcl.reference.{module}")
        public = {
            n
            for n, f in vars(mod).items()
            if inspect.isfunction(f) and not n.startswith("_") and f.__module__ == mod.__name__
        }
        assert public <= {k.split(".")[1] for k in strategies.INPUTS if k.startswith(module + ".")}, module


def test_unknown_names_are_rejected() -> None:
    with pytest.raises(ValueError, match="no reference function"):
        reference_function("warp.no_such_function")
    with pytest.raises(ValueError, match=r"expected 'module\.function'"):
        reference_function("view_synthesis")
    with pytest.raises(ValueError, match="backend"):
        assert_matches_reference(rwarp.bilinear_sample, "warp.bilinear_sample", backend="jax")
