"""The Cityscapes adapter on a tiny tree: sources, camera json fallback, disparity -> depth, bonnet crop."""

from __future__ import annotations

import numpy as np
import pytest
from real_fixtures import CS_CAMERA, CS_NATIVE, cityscapes_line, frame_value, make_cityscapes, write_split

from minidepthcl.data.real import load_real_task
from minidepthcl.data.real.cityscapes import disparity_to_depth
from minidepthcl.errors import DataError

SIZE = (6, 20)


def load(root, lines, split="train", **options):
    split_file = write_split(root.parent / f"cityscapes_{split}.txt", lines)
    return load_real_task("cityscapes", root, split_file, split, 3, SIZE, native_size=CS_NATIVE, **options)


def test_sources_are_the_neighbouring_frames_and_snippet_ends_are_skipped(tmp_path):
    root = make_cityscapes(tmp_path / "cs")  # frames 17..20, camera json for frame 19 only
    task = load(root, [cityscapes_line(f) for f in (17, 18, 19, 20)])
    assert [s.line for s in task.samples] == [2, 3]
    batch = task.batch([0, 1])
    assert batch["frames"].shape == (2, 3, 3, *SIZE) and batch["task"].tolist() == [3, 3]
    red = batch["frames"][:, :, 0].float().mean(dim=(-1, -2))
    assert red.tolist() == [[frame_value(f) for f in (17, 18, 19)], [frame_value(f) for f in (18, 19, 20)]]


def test_K_comes_from_the_nearest_camera_json_of_the_sequence_after_the_bonnet_crop(tmp_path):
    root = make_cityscapes(tmp_path / "cs")
    task = load(root, [cityscapes_line(18)])  # no camera json of its own: frame 19's
    # 16x40: bottom 4 rows (25 %) dropped -> 12x40 is 10/3, no further crop; x0.5
    c = CS_CAMERA
    K = [[c["fx"] / 2, 0, (c["u0"] + 0.5) / 2 - 0.5], [0, c["fy"] / 2, (c["v0"] + 0.5) / 2 - 0.5], [0, 0, 1]]
    np.testing.assert_allclose(task.batch([0])["K"][0].numpy(), K, atol=1e-6)
    kept = load(root, [cityscapes_line(18)], crop_bottom=0)  # 16x40 -> centred 12 rows from row 2
    assert kept.boxes[0].top == 2 and task.boxes[0].top == 0 and task.boxes[0].height == 12


def test_no_camera_file_within_the_snippet_is_an_error(tmp_path):
    root = make_cityscapes(tmp_path / "cs", frames=range(49, 52), camera_frames=(19,))  # 30+ frames away
    with pytest.raises(DataError, match=r"cityscapes_train.txt:1: no camera file .*within 29 frames"):
        load(root, [cityscapes_line(50)])


def test_disparity_decoding_by_hand():
    # p = 257: d = 1 px -> 0.2 m * 2000 px / 1 px = 400 m; p = 2561: d = 10 -> 40 m; p = 0, 1: invalid
    depth = disparity_to_depth(np.array([[0, 1, 257, 2561]], np.uint16), fx=2000.0, baseline=0.2)
    assert depth.tolist() == [[0.0, 0.0, 400.0, 40.0]] and depth.dtype == np.float32


@pytest.mark.parametrize("disparity_dir", ["disparity", "disparity_sequence"])
def test_test_split_depth_from_disparity_without_the_bonnet(tmp_path, disparity_dir):
    root = make_cityscapes(
        tmp_path / "cs", split="test", city="berlin", seq="000541", disparity_dir=disparity_dir
    )
    task = load(root, [cityscapes_line(19, "test", "berlin", "000541")], split="test")
    depth = task.batch([0])["depth"][0, 0].numpy()
    expected = np.zeros(SIZE, np.float32)
    expected[0, 0] = 0.2 * 20.0 / 1.0  # native (1, 1): d = 1
    expected[0, 1] = 0.2 * 20.0 / 10.0  # native (1, 3): d = 10; native (3, 5) has p = 1: invalid
    np.testing.assert_allclose(depth, expected, rtol=1e-6)  # the bonnet rows (13) never appear
    assert task.eval.max_depth == 80.0


def test_missing_disparity_and_bad_lines(tmp_path):
    root = make_cityscapes(tmp_path / "cs")
    for f in (17, 18, 19, 20):
        (root / "disparity" / "train" / "aachen" / f"aachen_000116_{f:06d}_disparity.png").unlink()
    with pytest.raises(DataError, match=r"missing disparity file: looked for .*disparity_sequence"):
        load(root, [cityscapes_line(18)], split="test")
    with pytest.raises(
        DataError, match=r"cityscapes_train.txt:1: bad split line .*expected 'train\|val\|test/"
    ):
        load(root, ["train/aachen/bochum_000116_000018_leftImg8bit.png"])  # city folder and file disagree
    with pytest.raises(DataError, match="crop_bottom: expected a fraction"):
        load(root, [cityscapes_line(18)], crop_bottom=1.5)
