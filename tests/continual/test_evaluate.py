"""``evaluation.predict_test_set``: the batches every evaluation reads (per_image_errors, error_breakdown)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from fakes import fake_task

from minidepthcl.errors import DataError
from minidepthcl.evaluation.evaluate import (
    eval_mode,
    per_image_errors,
    predict_depth,
    predict_poses,
    predict_test_set,
)
from minidepthcl.models import DepthPoseModel


def test_batches_cover_the_indices_at_gt_resolution_and_restore_the_mode():
    torch.manual_seed(0)
    model = DepthPoseModel.from_config("smoke").train()
    task = fake_task("nyuv2", 0, "test", n_seq=2)  # 2 x 4 triplets
    batches = list(predict_test_set(model, task, batch_size=3, indices=np.array([5, 0, 7, 2])))
    assert [gt.shape[0] for gt, _ in batches] == [3, 1]
    assert all(pred.shape == gt.shape and gt.shape[1:] == (1, 48, 160) for gt, pred in batches)
    assert model.training  # put back as it was
    gt, pred = (torch.cat(x) for x in zip(*batches))
    sample = task.batch([5, 0, 7, 2])
    assert torch.equal(gt, sample["depth"])
    with torch.no_grad():
        expected = predict_depth(model.eval(), sample["frames"][:, 1].float() / 255.0)
    assert torch.allclose(pred, expected, rtol=1e-5, atol=1e-6)
    # per_image_errors scores exactly these batches
    errors = per_image_errors(model, task, batch_size=3, indices=np.array([5, 0, 7, 2]))
    assert errors["abs_rel"].shape == (4,)


def test_a_split_without_depth_is_a_named_data_error():
    model = DepthPoseModel.from_config("smoke")
    with pytest.raises(DataError, match="task: vkitti2 has no ground-truth depth"):
        next(predict_test_set(model, fake_task("vkitti2", 0, "train")))
    assert model.training


def test_a_gt_image_without_a_valid_pixel_is_a_named_data_error():
    model = DepthPoseModel.from_config("smoke")
    task = fake_task("kitti", 0, "test", n_seq=2)  # 2 x 4 triplets
    task.depth[1, 2] = 0.0  # triplet (1, 2) of the index: test image 5 of the split
    with pytest.raises(DataError, match=r"task .kitti., test images 3-5 of the split: gt: image 2 has no"):
        per_image_errors(model, task, batch_size=3)


def test_eval_mode_restores_the_mode_on_the_way_out_error_or_not():
    model = DepthPoseModel.from_config("smoke").train()
    with eval_mode(model) as m:
        assert m is model and not model.training
    assert model.training
    with pytest.raises(RuntimeError, match="halfway"), eval_mode(model):
        raise RuntimeError("halfway")
    assert model.training
    model.eval()
    with eval_mode(model):
        pass
    assert not model.training  # an eval-mode model stays in eval mode


def test_predict_poses_without_gt_poses_is_a_named_data_error_and_restores_the_mode():
    model = DepthPoseModel.from_config("smoke").train()
    task = fake_task("nyuv2", 0, "train")
    task.poses = None
    with pytest.raises(DataError, match="task 'nyuv2' has no ground-truth poses"):
        predict_poses(model, task)
    assert model.training
    predicted, gt = predict_poses(model, fake_task("nyuv2", 0, "train"))
    assert predicted.shape == gt.shape == (8, 2, 4, 4) and model.training
