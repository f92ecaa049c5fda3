"""Crop/resize geometry of the real-dataset adapters, against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from minidepthcl.data.real.common import (
    CropBox,
    adjust_intrinsics,
    aspect_crop_box,
    crop_resize_dense_depth,
    crop_resize_image,
    crop_resize_sparse_depth,
    scatter_nearest,
)
from minidepthcl.errors import DataError


@pytest.mark.parametrize(
    ("native", "region", "expected"),
    [
        ((375, 1242), None, CropBox(1, 0, 373, 1242)),  # KITTI 09_26: 372.6 rows -> 373, surplus 2
        ((370, 1226), None, CropBox(1, 0, 368, 1226)),  # KITTI 09_30: 367.8 -> 368
        ((480, 640), None, CropBox(144, 0, 192, 640)),  # NYUv2: exactly 192 rows
        ((480, 640), (16, 16, 448, 608), CropBox(149, 16, 182, 608)),  # NYUv2 border crop: 182.4 -> 182
        ((1024, 2048), (0, 0, 768, 2048), CropBox(77, 0, 614, 2048)),  # Cityscapes without bonnet
        ((12, 50), None, CropBox(0, 5, 12, 40)),  # too wide: columns cut, 5 on each side
        ((12, 41), None, CropBox(0, 0, 12, 40)),  # odd surplus: the extra column goes on the right
    ],
)
def test_aspect_crop_box(native, region, expected):
    box = aspect_crop_box(native, (192, 640), region)
    assert box == expected
    # the nearest integer crop: within half a row (or column) of the exact 10/3 shape
    assert abs(box.width / box.height - 10 / 3) <= (10 / 3) / (2 * box.height) + 1e-12


def test_aspect_crop_box_rejects_a_region_outside_the_image():
    with pytest.raises(DataError, match="does not fit"):
        aspect_crop_box((10, 10), (6, 20), (5, 0, 10, 10))


def test_intrinsics_follow_crop_then_area_resize():
    # 15x40 -> crop rows 1..12 -> 6x20 (x0.5): fx' = 10, cx' = 0.5 (19.5 + 0.5) - 0.5,
    # cy' = 0.5 (7 - 1 + 0.5) - 0.5
    K = np.array([[[20.0, 0, 19.5], [0, 20.0, 7.0], [0, 0, 1]]])
    box = aspect_crop_box((15, 40), (6, 20))
    assert box == CropBox(1, 0, 12, 40)
    out = adjust_intrinsics(K, [box], (6, 20))
    np.testing.assert_allclose(out[0], [[10, 0, 9.5], [0, 10, 2.75], [0, 0, 1]], rtol=0, atol=1e-6)
    assert out.dtype == np.float32


def test_image_resize_is_area_averaging_when_shrinking():
    image = np.zeros((2, 4, 3), dtype=np.uint8)
    image[:, 1::2] = 200  # columns 0, 2 black; 1, 3 bright -> every 2x2 block averages to 100
    out = crop_resize_image(image, CropBox(0, 0, 2, 4), (1, 2))
    assert out.shape == (1, 2, 3) and (out == 100).all()


def test_dense_depth_resize_takes_the_nearest_pixel_centre_and_keeps_zeros():
    depth = np.arange(48, dtype=np.float32).reshape(6, 8)
    depth[3, 1] = 0.0  # invalid
    out = crop_resize_dense_depth(depth, CropBox(0, 0, 6, 8), (3, 4))
    # output pixel (i, j) covers source rows 2i..2i+1; its centre 2i + 1/2 rounds to row 2i + 1 (ties upward)
    expected = depth[1::2, 1::2]
    np.testing.assert_array_equal(out, expected)
    assert out[1, 0] == 0.0  # the invalid pixel is copied, never blended


def test_scatter_nearest_keeps_the_nearest_point_per_pixel_and_drops_outside_points():
    box = CropBox(1, 2, 4, 8)  # rows 1..4, cols 2..9 -> output 2x4 (x0.5)
    u = np.array([2.0, 3.4, 2.6, 9.4, 1.4, 5.0])
    v = np.array([1.0, 2.4, 1.0, 4.4, 2.0, 0.4])
    z = np.array([5.0, 3.0, 4.0, 7.0, 1.0, 2.0])
    out = scatter_nearest(u, v, z, box, (2, 4))
    expected = np.zeros((2, 4), np.float32)
    expected[0, 0] = 3.0  # three points in output pixel (0, 0): 5, 3, 4 -> 3
    expected[1, 3] = 7.0  # u = 9.4 < 9.5: still inside the crop's last column
    np.testing.assert_array_equal(out, expected)  # u = 1.4 and v = 0.4 lie outside the crop


def test_sparse_depth_resize_keeps_isolated_points_that_nearest_resampling_would_drop():
    depth = np.zeros((4, 4), np.float32)
    depth[0, 0] = 3.0  # nearest-exact reads pixels (1, 1), (1, 3), ... only: this one would vanish
    depth[2, 3] = 9.0
    depth[3, 2] = 8.0  # same output pixel as (2, 3): the nearer wins
    out = crop_resize_sparse_depth(depth, CropBox(0, 0, 4, 4), (2, 2))
    np.testing.assert_array_equal(out, [[3.0, 0.0], [0.0, 8.0]])
