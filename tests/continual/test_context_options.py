"""The authors' context model as configuration: ``method.context_bn`` and ``method.stc_pass``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from fakes import fake_task
from torch import nn

from minidepthcl.config import build_config, to_dict
from minidepthcl.continual.step import compute_losses, memory_rows, prepare_inputs
from minidepthcl.continual.trainer import Trainer, shares_first_task, step_rng
from minidepthcl.data.augment import flip_images, flip_intrinsics
from minidepthcl.errors import ConfigError

TASKS = ['data.tasks=["vkitti2","nyuv2"]']
M = 3  # memory rows


def _trainer(tmp_path, method="monodepthcl", *sets):
    names = ("vkitti2", "nyuv2")
    train = [fake_task(n, i, "train") for i, n in enumerate(names)]
    test = [fake_task(n, i, "test", n_seq=1) for i, n in enumerate(names)]
    return Trainer(build_config("smoke", method, sets=[*TASKS, *sets]), train, test, tmp_path, quiet=True)


def _inputs(trainer, seed=0):
    task = trainer.stream[0]
    stream, memory = task.batch([0, 1]), trainer.stream[1].batch(list(range(M)))
    return prepare_inputs(stream, memory, np.random.default_rng(seed), True, True)


def _first_bn(model: nn.Module) -> nn.BatchNorm2d:
    return next(m for m in model.depth.modules() if isinstance(m, nn.BatchNorm2d))


def _manual_bn(x, mean, var, bn):
    shape = (1, -1, 1, 1)
    return (x - mean.view(shape)) / torch.sqrt(var.view(shape) + bn.eps) * bn.weight.view(
        shape
    ) + bn.bias.view(shape)


@pytest.mark.parametrize("mode", ["eval", "train"])
def test_context_batchnorm_mode(tmp_path, mode):
    trainer = _trainer(tmp_path, "monodepthcl", f"method.context_bn={mode}")
    bn = _first_bn(trainer.context)
    with torch.no_grad():  # statistics unlike a batch's, so that the two modes differ visibly
        bn.running_mean.add_(0.3)
        bn.running_var.mul_(2.0)
    before = (bn.running_mean.clone(), bn.running_var.clone())
    seen = []
    bn.register_forward_hook(
        lambda mod, args, out: seen.append((args[0].detach().clone(), out.detach().clone()))
    )
    inputs = _inputs(trainer)
    for use_stc in (False, True):
        seen.clear()
        compute_losses(
            trainer.working, trainer.context, inputs, trainer.loss_settings, use_stc, step_rng(0, 5, 0)
        )
        if mode == "eval" and not use_stc:
            assert seen == []  # no STC, no context pass
            continue
        ((x, y),) = seen
        assert x.shape[0] == M  # the memory rows only
        if mode == "train":  # the memory batch's own statistics, running statistics updated by this pass
            mean, var = x.mean((0, 2, 3)), x.var((0, 2, 3), unbiased=False)
            torch.testing.assert_close(y, _manual_bn(x, mean, var, bn), rtol=1e-4, atol=1e-5)
            mom, n = bn.momentum, x.numel() / x.shape[1]
            torch.testing.assert_close(bn.running_mean, (1 - mom) * before[0] + mom * mean)
            torch.testing.assert_close(bn.running_var, (1 - mom) * before[1] + mom * var * n / (n - 1))
            before = (bn.running_mean.clone(), bn.running_var.clone())
        else:  # running statistics, untouched
            torch.testing.assert_close(y, _manual_bn(x, *before, bn), rtol=1e-4, atol=1e-5)
            assert torch.equal(bn.running_mean, before[0]) and torch.equal(bn.running_var, before[1])
        assert not trainer.context.training  # back in eval mode after the pass


@pytest.mark.parametrize("mode", ["eval", "train"])
def test_ema_averages_parameters_only_in_train_mode(tmp_path, mode):
    trainer = _trainer(tmp_path, "er", f"method.context_bn={mode}", "method.nu=1.0")
    with torch.no_grad():
        for b in trainer.context.buffers():
            b.add_(1)  # mark the context's own statistics
    before = {k: v.clone() for k, v in trainer.context.named_buffers()}
    batch = trainer.stream[0].batch([0, 1])
    trainer.train_step(batch, 1e-3, False, 0.5)  # step 0: empty buffer, no context pass; a_0 = 0 copies
    params_c, params_w = dict(trainer.context.named_parameters()), dict(trainer.working.named_parameters())
    assert all(torch.equal(params_c[k], params_w[k]) for k in params_w)
    buffers_w = dict(trainer.working.named_buffers())
    for k, v in trainer.context.named_buffers():
        assert torch.equal(v, before[k] if mode == "train" else buffers_w[k]), k


@pytest.mark.parametrize(
    "norm, train_mode, same", [(True, False, True), (False, True, True), (True, True, False)]
)
def test_memory_pass_against_the_shared_pass(tmp_path, norm, train_mode, same):
    """Same images (the combined pass's flips): the same STC where the batch does not enter the network (BN
    in eval mode, or no BN), another one where BN uses batch statistics (memory-only vs all 16 rows)."""
    sets = ["method.stc_pass=memory", "method.stc_warmup=false", f"model.norm={str(norm).lower()}"]
    trainer = _trainer(tmp_path, "monodepthcl", *sets)
    inputs = _inputs(trainer)
    for frames in (inputs.net_frames, inputs.loss_frames):  # darker memory rows: other batch statistics
        frames[-M:] *= 0.3
    g = torch.Generator().manual_seed(0)
    with (
        torch.no_grad()
    ):  # two different models, with depth maps that are not flat (a freshly built one's are)
        for model in (trainer.working, trainer.context):
            for p in model.parameters():
                p.add_(0.05 * torch.randn(p.shape, generator=g))
    trainer.working.train(train_mode)
    shared = dataclasses.replace(trainer.loss_settings, stc_pass="shared")
    out = {}
    for name, settings in (("shared", shared), ("memory", trainer.loss_settings)):
        state = {k: v.clone() for k, v in trainer.working.state_dict().items()}
        out[name] = compute_losses(
            trainer.working,
            trainer.context,
            inputs,
            settings,
            True,
            step_rng(0, 5, 0),
            None,
            inputs.flips[-M:],
        )
        trainer.working.load_state_dict(state)  # the same BN statistics for both
    assert torch.equal(out["shared"]["depth"], out["memory"]["depth"])  # L_depth: the one combined pass
    assert out["memory"]["stc"] > 0
    close = torch.allclose(out["shared"]["stc"], out["memory"]["stc"], rtol=1e-4, atol=0.0)
    assert close is same


def test_memory_pass_mirrors_its_rows_anew(tmp_path):
    trainer = _trainer(tmp_path)
    inputs = _inputs(trainer, seed=3)
    kept = memory_rows(inputs, inputs.flips[-M:])
    for a, b in zip(kept, memory_rows(inputs, None)):
        assert torch.equal(a, b)  # the combined pass's own flips: the same rows, exactly
    new = ~inputs.flips[-M:]
    net, loss, K = memory_rows(inputs, new)
    assert torch.equal(net, flip_images(inputs.net_frames[-M:], np.ones(M, bool)))
    assert torch.equal(loss, flip_images(inputs.loss_frames[-M:], np.ones(M, bool)))
    assert torch.equal(K, flip_intrinsics(inputs.raw_K[-M:], new, inputs.net_frames.shape[-1]))


def test_memory_pass_runs_in_the_warmup_without_gradient(tmp_path):
    trainer = _trainer(tmp_path, "monodepthcl", "method.stc_pass=memory")
    calls = []
    trainer.working.register_forward_hook(
        lambda mod, args, out: calls.append((args[0].shape[0], torch.is_grad_enabled()))
    )
    inputs = _inputs(trainer)
    compute_losses(
        trainer.working, trainer.context, inputs, trainer.loss_settings, False, None, None, inputs.flips[-M:]
    )
    assert calls == [(2 + M, True), (M, False)]  # combined pass, then the memory rows for BN statistics only
    calls.clear()
    compute_losses(
        trainer.working,
        trainer.context,
        inputs,
        trainer.loss_settings,
        True,
        step_rng(0, 5, 0),
        None,
        inputs.flips[-M:],
    )
    assert calls == [(2 + M, True), (M, True)]


def test_authors_options_train_end_to_end(tmp_path):
    trainer = _trainer(tmp_path, "monodepthcl", "method.context_bn=train", "method.stc_pass=memory")
    trainer.run()
    losses = trainer.results["losses"]
    assert all(np.isfinite(loss["total"]) for loss in losses)
    assert all(loss["stc"] > 0 for loss in losses if loss["task"] == 1)
    assert all(v is not None for row in trainer.results["matrices"]["context"] for v in row)


def test_config_values_are_named_and_first_task_sharing():
    with pytest.raises(ConfigError, match=r"method\.context_bn: expected one of 'eval', 'train'"):
        build_config("smoke", "monodepthcl", sets=["method.context_bn=batch"])
    with pytest.raises(ConfigError, match=r"method\.stc_pass: expected one of 'shared', 'memory'"):
        build_config("smoke", "monodepthcl", sets=["method.stc_pass=separate"])

    def cfg(method, *sets):
        return to_dict(build_config("smoke", method, sets=list(sets)))

    assert build_config("tiny", "monodepthcl").method.context_bn == "eval"  # today's default, for now
    regime = build_config("tiny-paper-regime", "monodepthcl").method  # chosen on validation (docs/regime.md)
    assert (regime.context_bn, regime.stc_pass, regime.ema_horizon) == ("eval", "memory", 0.1)
    assert shares_first_task(
        cfg("er", "method.context_bn=train"), cfg("monodepthcl", "method.context_bn=train")
    )
    # the memory-only pass runs in MonoDepthCL's warm-up (BN statistics) and never in ER
    assert not shares_first_task(
        cfg("er", "method.stc_pass=memory"), cfg("monodepthcl", "method.stc_pass=memory")
    )
    assert shares_first_task(
        cfg("er", "method.stc_pass=memory"), cfg("monodepthcl-nocrop", "method.stc_pass=shared")
    )


def test_stc_pass_memory_changes_nothing_without_the_stc(tmp_path):
    # tiny-paper-regime sets stc_pass=memory for every method: ER (beta = 0) must train bit for bit as with
    # the shared pass, so its runs and ContextDepth are those of the default (docs/regime.md).
    runs = {}
    for mode in ("shared", "memory"):
        trainer = _trainer(tmp_path / mode, "er", f"method.stc_pass={mode}")
        trainer.run()
        state = {k: v.clone() for k, v in trainer.working.state_dict().items()}
        runs[mode] = (trainer.results["matrices"], trainer.results["losses"], state)
    assert runs["shared"][:2] == runs["memory"][:2]
    for k, v in runs["shared"][2].items():
        assert torch.equal(v, runs["memory"][2][k]), k


def test_a_run_without_the_stc_is_the_same_run_under_either_stc_pass():
    # ... so reproduce reuses it for either value and report does not split it into variants; with the STC
    # on, the two values are two configurations.
    from minidepthcl.continual.trainer import config_change
    from minidepthcl.experiment import label_variants

    def cfg(method, mode):
        return to_dict(build_config("smoke", method, sets=[*TASKS, f"method.stc_pass={mode}"]))

    for method in ("er", "nct", "joint"):
        assert config_change(cfg(method, "shared"), cfg(method, "memory")) is None, method
    assert config_change(cfg("monodepthcl", "shared"), cfg("monodepthcl", "memory")) == (
        "method.stc_pass is 'shared' there, 'memory' now"
    )
    runs = [
        {"method": m, "config": cfg(m, mode)} for m in ("er", "monodepthcl") for mode in ("shared", "memory")
    ]
    variants = [r.get("variant") for r in label_variants(runs)]
    assert variants == [None, None, "method.stc_pass=shared", "method.stc_pass=memory"]
