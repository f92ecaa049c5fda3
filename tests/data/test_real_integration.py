"""Real-dataset tasks plug into the rest of the pipeline: joint training's ConcatTask and the evaluation."""

from __future__ import annotations

import math

import torch
from real_fixtures import VK_NATIVE, kitti_line, make_kitti, make_vkitti2, vkitti2_line, write_split

from minidepthcl.data.real import load_real_task
from minidepthcl.data.tasks import ConcatTask
from minidepthcl.evaluation.evaluate import evaluate_task
from minidepthcl.models import DepthPoseModel

SIZE = (48, 160)  # the smoke preset's input


def test_concat_and_evaluate_a_real_task(tmp_path):
    kitti_root, vk_root = make_kitti(tmp_path / "kitti"), make_vkitti2(tmp_path / "vkitti2")
    kitti_split = write_split(tmp_path / "k.txt", [kitti_line(f) for f in (1, 2, 3)])
    vk_split = write_split(tmp_path / "v.txt", [vkitti2_line(f) for f in (1, 2)])
    vk = load_real_task("vkitti2", vk_root, vk_split, "train", 0, SIZE, native_size=VK_NATIVE)
    kitti = load_real_task("kitti", kitti_root, kitti_split, "train", 1, SIZE)
    joint = ConcatTask([vk, kitti]).batch([0, 4, 1])
    assert joint["frames"].shape == (3, 3, 3, *SIZE) and joint["task"].tolist() == [0, 1, 0]

    test = load_real_task("kitti", kitti_root, kitti_split, "test", 1, SIZE, gt_size=(15, 40))
    torch.manual_seed(0)
    errors = evaluate_task(DepthPoseModel.from_config("smoke"), test, batch_size=2)
    assert all(math.isfinite(v) for v in errors.values())  # one LiDAR pixel per image, inside the Garg crop
