"""The VKITTI2 and NYUv2 adapters on tiny trees: batches, K, depth decoding (cm, mm, sky, invalid), errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from real_fixtures import (
    NYU_NATIVE,
    VK_K,
    VK_NATIVE,
    frame_value,
    make_nyuv2,
    make_vkitti2,
    vkitti2_line,
    write_split,
)

from minidepthcl.data.real import load_real_task
from minidepthcl.data.real.nyuv2 import K_NYU
from minidepthcl.data.tasks import EVAL_SETTINGS
from minidepthcl.errors import DataError

SIZE = (6, 20)


def load(domain, root, lines, split="train", **options):
    split_file = write_split(root.parent / f"{domain}_{split}.txt", lines)
    return load_real_task(domain, root, split_file, split, 0, SIZE, **options)


def red_levels(batch):
    """``(B, 3)`` mean red level of the frames t-1, t, t+1 (frame numbers via ``frame_value``)."""
    return batch["frames"][:, :, 0].float().mean(dim=(-1, -2))


# --------------------------------------------------------------------------------------------------- VKITTI2
@pytest.fixture
def vkitti2(tmp_path):
    return make_vkitti2(tmp_path / "vkitti2")


def test_vkitti2_batch_order_K_and_skipped_boundaries(vkitti2):
    task = load("vkitti2", vkitti2, [vkitti2_line(f) for f in (0, 1, 2, 3)], native_size=VK_NATIVE)
    assert len(task) == 2 and [s.line for s in task.samples] == [2, 3]  # frames 0 and 3 have no t-1 / t+1
    batch = task.batch([0, 1])
    assert batch["frames"].shape == (2, 3, 3, *SIZE) and set(batch) == {"frames", "K", "task"}
    expected = [[frame_value(f) for f in (t - 1, t, t + 1)] for t in (1, 2)]
    np.testing.assert_allclose(red_levels(batch).numpy(), expected, atol=2)  # JPEG
    fx, fy, cx, cy = VK_K  # 12x40 is already 10/3: no crop; x0.5
    K = [[fx / 2, 0, (cx + 0.5) / 2 - 0.5], [0, fy / 2, (cy + 0.5) / 2 - 0.5], [0, 0, 1]]
    np.testing.assert_allclose(batch["K"][0].numpy(), K, atol=1e-6)
    assert task.eval == EVAL_SETTINGS["vkitti2"]


def test_vkitti2_depth_is_centimetres_with_sky_invalid(vkitti2):
    task = load("vkitti2", vkitti2, [vkitti2_line(1)], split="test", native_size=VK_NATIVE)
    depth = task.batch([0])["depth"][0, 0].numpy()
    assert depth.shape == SIZE
    assert depth[0, 2] == 1.5  # 150 cm at native (1, 5): the source pixel of output (0, 2)
    assert (depth[:, :2] == 0).all()  # sky (65535) in native columns 0..3
    assert (np.delete(depth[:, 2:], 0, axis=1)[0] == 10.0).all() and depth[1:, 2:].min() == 10.0


def test_vkitti2_errors(vkitti2):
    with pytest.raises(DataError, match=r"is 12x40 \(HxW\), expected 375x1242"):  # the real size by default
        load("vkitti2", vkitti2, [vkitti2_line(1)]).batch([0])
    with pytest.raises(DataError, match=r"bad split line 'Scene01/clone/frames/rgb/Camera_0/rgb_1\.jpg'"):
        load("vkitti2", vkitti2, ["Scene01/clone/frames/rgb/Camera_0/rgb_1.jpg"], native_size=VK_NATIVE)
    with pytest.raises(DataError, match=r"missing intrinsics file .*fog.intrinsic.txt"):
        load("vkitti2", vkitti2, [vkitti2_line(1, "fog")], native_size=VK_NATIVE)
    (vkitti2 / "Scene01" / "clone" / "frames" / "depth" / "Camera_0" / "depth_00002.png").unlink()
    with pytest.raises(DataError, match=r"vkitti2_test.txt:1: depth .*depth_00002.png does not exist"):
        load("vkitti2", vkitti2, [vkitti2_line(2)], split="test", native_size=VK_NATIVE)


# ----------------------------------------------------------------------------------------------------- NYUv2
@pytest.fixture
def nyuv2(tmp_path):
    return make_nyuv2(tmp_path / "nyuv2")


def test_nyuv2_training_sources_and_official_K_scaled_to_the_export(nyuv2):
    task = load("nyuv2", nyuv2, ["training/living_room_0022/000001.jpg"], native_size=NYU_NATIVE)
    batch = task.batch([0])
    np.testing.assert_allclose(red_levels(batch).numpy(), [[frame_value(f) for f in (0, 1, 2)]], atol=2)
    # 48x64 copy of 640x480: K x 0.1 (area convention); the aspect crop keeps round(64 * 6/20) = 19 rows
    # from row 14; 19x64 -> 6x20
    fx, fy = K_NYU[0, 0] * 0.1, K_NYU[1, 1] * 0.1
    cx, cy = 0.1 * (K_NYU[0, 2] + 0.5) - 0.5, 0.1 * (K_NYU[1, 2] + 0.5) - 0.5
    sx, sy = 20 / 64, 6 / 19
    K = [[sx * fx, 0, sx * (cx + 0.5) - 0.5], [0, sy * fy, sy * (cy - 14 + 0.5) - 0.5], [0, 0, 1]]
    np.testing.assert_allclose(batch["K"][0].numpy(), K, rtol=1e-6)


def test_nyuv2_test_images_are_their_own_sources_and_depth_is_millimetres(nyuv2):
    task = load("nyuv2", nyuv2, ["testing/color/0007.png", "testing/color/0001.png"], split="test",
                native_size=NYU_NATIVE)  # fmt: skip
    batch = task.batch([0, 1])
    assert red_levels(batch).tolist() == [[frame_value(7)] * 3, [frame_value(1)] * 3]
    depth = batch["depth"]
    assert depth.shape == (2, 1, *SIZE) and depth.dtype == torch.float32
    assert set(torch.unique(depth).tolist()) == {0.0, 2.5}  # 2500 mm; 0 = invalid
    assert (depth[..., :2] == 0).all() and (depth[..., 3:] == 2.5).all()  # native cols 0..7 -> output 0..2
    assert task.eval.max_depth == 10.0
    scaled = load(
        "nyuv2", nyuv2, ["testing/color/0001.png"], split="test", native_size=NYU_NATIVE, depth_scale=5000
    )
    assert scaled.batch([0])["depth"].max().item() == pytest.approx(0.5)  # the authors' 1/5000 m units


def test_nyuv2_border_crop_moves_K_and_the_crop(nyuv2):
    plain = load("nyuv2", nyuv2, ["testing/color/0001.png"], split="test", native_size=NYU_NATIVE)
    bordered = load(
        "nyuv2", nyuv2, ["testing/color/0001.png"], split="test", native_size=NYU_NATIVE, border=2
    )
    assert (plain.boxes[0].top, plain.boxes[0].left, plain.boxes[0].height) == (14, 0, 19)
    assert (bordered.boxes[0].top, bordered.boxes[0].left) == (2 + (44 - 18) // 2, 2)  # 60x44 -> 18 rows
    cx = 0.1 * (K_NYU[0, 2] + 0.5) - 0.5  # at 48x64; the 60x18 crop starts at column 2 and is scaled by 1/3
    assert bordered.K[0, 0, 2].item() == pytest.approx((20 / 60) * (cx - 2 + 0.5) - 0.5, rel=1e-6)
    with pytest.raises(DataError, match="border: expected an integer"):
        load("nyuv2", nyuv2, ["testing/color/0001.png"], split="test", native_size=NYU_NATIVE, border=-1)


def test_nyuv2_split_kinds_must_match_the_split(nyuv2):
    with pytest.raises(DataError, match=r"nyuv2_train.txt:1: .*labelled single image.*split='test'"):
        load("nyuv2", nyuv2, ["testing/color/0001.png"], native_size=NYU_NATIVE)
    with pytest.raises(DataError, match="training/ lines belong to a training split"):
        load("nyuv2", nyuv2, ["training/living_room_0022/000001.jpg"], split="test", native_size=NYU_NATIVE)
    with pytest.raises(
        DataError, match=r"expected 'training/<scene>/<frame number>.jpg' or 'testing/color/<id>"
    ):
        load("nyuv2", nyuv2, ["testing/depth/0001.png"], split="test", native_size=NYU_NATIVE)


def test_nyuv2_mismatched_depth_size_is_an_error(nyuv2):
    depth_path = nyuv2 / "testing" / "depth" / "0001.png"
    cv2.imwrite(str(depth_path), np.zeros((40, 64), np.uint16))
    task = load("nyuv2", nyuv2, ["testing/color/0001.png"], split="test", native_size=NYU_NATIVE)
    with pytest.raises(DataError, match=r"0001.png is 40x64 \(HxW\), expected 48x64"):
        task.batch([0])
    cv2.imwrite(str(depth_path), np.zeros((48, 64), np.uint8))
    with pytest.raises(DataError, match="expected a single-channel 16-bit PNG"):
        task.batch([0])
