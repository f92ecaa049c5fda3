"""How much of a MonoDepthCL training step is not the networks? (issue: the Torch backend's speed target)

Times, in one run and on the same batch (8 stream + 8 memory samples, 2 sources, 4 scales, a preset's size):

* the full step: working model forward/backward on X_B u X_M, context model forward without gradients on X_M,
  ``L_depth`` + ``beta L_STC`` with Algorithm 1's crops, backward, Adam step, EMA draw, reservoir update;
* the networks alone: the same working-model forward/backward and context-model forward with a trivial loss
  (the sum of the outputs) instead of view synthesis, SSIM, automasking, smoothness and STC.

The figure is their ratio (target <= 1.3); a per-part breakdown (each part timed alone, forward + backward
where it has one) says where the rest goes. Also the NumPy reference's time for the same loss on one sample.

How near the machine's peak the networks run: the networks-only step's FLOPs
(``torch.utils.flop_counter.FlopCounterMode``: convolutions and matrix products, forward and backward) over
its time, and over the full step's, against a 1024x1024 float32 matrix product timed in the same run
(interleaved with the two steps), so that "% of this machine" is a ratio anyone can re-measure.

    python benchmarks/step.py --preset tiny --repeats 30 --threads 1
    python benchmarks/step.py --preset tiny --threads 1 --clock cpu   # on a shared machine: CPU time
    python benchmarks/step.py --preset tiny --threads 1 --clock cpu --compile   # eager vs torch.compile
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from minidepthcl.config import build_config
from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.continual.step import LossSettings, compute_losses, prepare_inputs
from minidepthcl.models import DepthPoseModel
from minidepthcl.models.compiled import compile_networks
from minidepthcl.ops import memory, objective, smoothness
from minidepthcl.ops.photometric import AUTOMASK_TIE_TOLERANCE, _photometric_error
from minidepthcl.reference import objective as ref_objective

#: ``--clock``: wall time, or the process's CPU time (with one thread, what the step costs this core even
#: while other processes share it; with several threads it sums them, so use it with ``--threads 1``).
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = CLOCKS["wall"]


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = _clock()
        fn()
        times.append(_clock() - t0)
    return statistics.median(times)


def count_flops(fn: Callable[[], object]) -> int:
    """Floating-point operations of one call of ``fn`` (FlopCounterMode: matmuls, convolutions, forward and
    backward; element-wise work is not counted)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def matmul_timer(n: int = 1024, seed: int = 0) -> tuple[Callable[[], object], int]:
    """``(fn, flops)``: an ``n x n`` float32 matrix product and its ``2 n^3`` operations."""
    g = torch.Generator().manual_seed(seed)
    a, b = torch.rand(n, n, generator=g), torch.rand(n, n, generator=g)
    return (lambda: torch.mm(a, b)), 2 * n**3


def rates(flops: int, full: float, nets: float, matmul_flops: int, matmul: float) -> dict[str, float]:
    """GFLOP/s of the networks (their FLOPs over the networks-only time and over the full step's) and of the
    matrix product, and the first two as fractions of the third."""
    if min(full, nets, matmul) <= 0:
        raise ValueError(f"times must be > 0 s, got full={full}, nets={nets}, matmul={matmul}")
    out = {
        "networks": flops / nets / 1e9,
        "full step": flops / full / 1e9,
        "matmul": matmul_flops / matmul / 1e9,
    }
    out["networks / matmul"] = out["networks"] / out["matmul"]
    out["full step / matmul"] = out["full step"] / out["matmul"]
    return out


def make_batch(n: int, H: int, W: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    K = torch.tensor([[0.58 * W, 0, (W - 1) / 2], [0, 1.92 * H, (H - 1) / 2], [0, 0, 1]]).expand(n, 3, 3)
    frames = (torch.rand(n, 3, 3, H, W, generator=g) * 255).to(torch.uint8)
    return {"frames": frames, "K": K.clone(), "task": torch.zeros(n, dtype=torch.int64)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="tiny")
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--clock", choices=sorted(CLOCKS), default="wall", help="wall time or process CPU time")
    p.add_argument("--compile", action="store_true", help="also time the step with compiled networks")
    args = p.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]
    torch.set_num_threads(args.threads)
    cfg = build_config(args.preset, "monodepthcl")
    H, W = cfg.model.image_height, cfg.model.image_width
    B, M = cfg.train.batch_size, cfg.train.memory_batch_size
    torch.manual_seed(0)
    working = DepthPoseModel.from_config(cfg.model)
    with (
        torch.no_grad()
    ):  # leave the identity pose of the zero-initialised head: a realistic mid-training step
        for prm in working.pose.decoder.parameters():
            prm.normal_(0, 1e-3)
    context = copy.deepcopy(working).eval().requires_grad_(False)
    optimizer = torch.optim.Adam(working.parameters(), lr=1e-4)
    settings = LossSettings(beta=0.1, stc_crop=True)
    stream, mem = make_batch(B, H, W, 1), make_batch(M, H, W, 2)
    buffer = ReservoirBuffer(200, (3, 3, H, W))
    rng = np.random.default_rng(0)
    inputs = prepare_inputs(stream, mem, rng, jitter=True, flip=True)

    def step_fns(
        working: DepthPoseModel, context: DepthPoseModel, optimizer: torch.optim.Optimizer
    ) -> tuple[Callable[[], None], Callable[[], None]]:
        """``(full_step, networks_alone)`` of one pair of models."""

        def full_step() -> None:
            step_inputs = prepare_inputs(stream, mem, rng, jitter=True, flip=True)
            losses = compute_losses(working, context, step_inputs, settings, True, rng)
            optimizer.zero_grad(set_to_none=True)
            losses["total"].backward()
            optimizer.step()
            memory.ema_step_(context, working, 1000, rng, alpha=0.999, nu=0.05)
            buffer.add(stream, rng)

        def networks_alone() -> None:
            frames = inputs.net_frames
            disps = working.forward_depth(frames[:, 1])
            pose = working.forward_pose(frames[:, 1], frames[:, [0, 2]])
            loss = sum(d.sum() for d in disps) + pose.T.sum()
            with torch.no_grad():
                cm_disps = context.forward_depth(frames[-M:, 1])
                cm_pose = context.forward_pose(frames[-M:, 1], frames[-M:, [0, 2]])
                _ = sum(d.sum() for d in cm_disps) + cm_pose.T.sum()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()

        return full_step, networks_alone

    full_step, networks_alone = step_fns(working, context, optimizer)
    compiled: tuple[Callable[[], None], Callable[[], None]] | None = None
    if args.compile:  # the same models compiled (a copy each), timed interleaved with the eager ones
        working_c, context_c = copy.deepcopy(working), copy.deepcopy(context)
        if not compile_networks([working_c, context_c], torch.device("cpu")):
            return 1
        compiled = step_fns(working_c, context_c, torch.optim.Adam(working_c.parameters(), lr=1e-4))
        t0 = time.perf_counter()
        for fn in compiled:
            fn()  # compiles (or reads inductor's cache)
        print(f"compile (first call of each, wall): {time.perf_counter() - t0:.1f} s")

    # Inputs of the loss parts, shaped as in a step (N = B + M rows, S = 2 sources, 4 scales).
    frames = inputs.loss_frames
    with torch.no_grad():
        disps0 = [d.detach() for d in working.forward_depth(frames[:, 1])]
        T = working.forward_pose(frames[:, 1], frames[:, [0, 2]]).T.detach()
    target, sources, K = frames[:, 1], frames[:, [0, 2]], inputs.K

    def part_warping() -> None:
        disps = [d.clone().requires_grad_() for d in disps0]
        _, depths = objective.upsampled_depths(disps, H, W)
        objective.synthesize_targets(sources, depths, K, T).sum().backward()

    warped0 = objective.synthesize_targets(
        sources, objective.upsampled_depths(disps0, H, W)[1], K, T
    ).detach()

    def part_photometric() -> None:
        # as objective.depth_loss batches it: every (scale, sample, source) candidate in one call against the
        # broadcast target, the identity errors once without a graph, then the automask selection
        warped = warped0.clone().requires_grad_()
        errors = _photometric_error(target[None, :, None], warped, 0.85).min(dim=2).values
        with torch.no_grad():
            ident = _photometric_error(target[:, None], sources, 0.85).min(dim=1).values
        torch.where(errors < ident + AUTOMASK_TIE_TOLERANCE, errors, ident).mean().backward()

    def part_smoothness() -> None:
        inv = [d.clone().requires_grad_() for d in objective.upsampled_depths(disps0, H, W)[0]]
        sum(smoothness.smoothness_loss(d, target) for d in inv).backward()

    def part_stc() -> None:
        with torch.no_grad():
            cm_disps = context.forward_depth(frames[-M:, 1])
            cm_T = context.forward_pose(frames[-M:, 1], frames[-M:, [0, 2]]).T
            synth_cm = objective.synthesize_targets(
                sources[-M:], objective.upsampled_depths(cm_disps, H, W)[1], K[-M:], cm_T
            )
        synth_wm = warped0[:, -M:].clone().requires_grad_()
        order = (2, 0, 1, 3, 4, 5)  # as continual/step.py calls it
        objective.stc_loss_in_windows(synth_cm.permute(order), synth_wm.permute(order), rng).backward()

    def part_optimizer() -> None:
        for prm in working.parameters():
            prm.grad = torch.zeros_like(prm)
        optimizer.step()

    def part_ema_buffer_augment() -> None:
        memory.ema_step_(context, working, 1000, rng, alpha=0.999, nu=0.05)
        buffer.add(stream, rng)
        prepare_inputs(stream, mem, rng, jitter=True, flip=True)

    n = args.repeats
    results = {}
    # Alternate the headline measurements so that machine noise hits them alike.
    flops = count_flops(networks_alone)
    matmul, matmul_flops = matmul_timer()
    full, nets, mm = [], [], []
    full_c, nets_c = [], []
    for _ in range(3):
        full.append(median_time(full_step, max(3, n // 3)))
        nets.append(median_time(networks_alone, max(3, n // 3)))
        mm.append(median_time(matmul, max(3, n // 3)))
        if compiled is not None:
            full_c.append(median_time(compiled[0], max(3, n // 3)))
            nets_c.append(median_time(compiled[1], max(3, n // 3)))
    results["full step"] = statistics.median(full)
    results["networks alone"] = statistics.median(nets)
    results["1024x1024 float32 matmul"] = statistics.median(mm)
    if compiled is not None:
        results["full step, compiled networks (--compile)"] = statistics.median(full_c)
        results["networks alone, compiled (--compile)"] = statistics.median(nets_c)
    parts = {
        "warping (upsample + 8 view syntheses, fwd+bwd)": part_warping,
        "SSIM / photometric / automask (fwd+bwd)": part_photometric,
        "smoothness (fwd+bwd)": part_smoothness,
        "STC (context warps + map + Algorithm 1, fwd+bwd)": part_stc,
        "optimizer (Adam step)": part_optimizer,
        "EMA + reservoir + augmentation": part_ema_buffer_augment,
    }
    for name, fn in parts.items():
        results[name] = median_time(fn, n)

    ref_inputs = (
        target[:1].double().numpy(),
        sources[:1].double().numpy(),
        [d[:1].double().numpy() for d in disps0],
        K[:1].double().numpy(),
        T[:1].double().numpy(),
    )
    results["NumPy reference depth_loss, 1 sample"] = median_time(
        lambda: ref_objective.depth_loss(*ref_inputs), max(3, n // 5), warmup=1
    )

    print(
        f"preset {args.preset}: {H}x{W}, batch {B} + memory {M}, 2 sources, 4 scales, {args.threads} threads,"
        f" {args.clock} clock, median of {n} repeats (headline: 3 interleaved rounds)"
    )
    print("| part | median (ms) |\n|---|---|")
    for name, value in results.items():
        print(f"| {name} | {1000 * value:.1f} |")
    ratio = results["full step"] / results["networks alone"]
    print(f"\nratio full step / networks alone = {ratio:.2f} (target <= 1.3)")
    if compiled is not None:
        print(
            "torch.compile speed-up (eager / compiled, same run): full step"
            f" {results['full step'] / results['full step, compiled networks (--compile)']:.2f}x, networks"
            f" {results['networks alone'] / results['networks alone, compiled (--compile)']:.2f}x"
        )
    r = rates(
        flops,
        results["full step"],
        results["networks alone"],
        matmul_flops,
        results["1024x1024 float32 matmul"],
    )
    print(
        f"networks-only step: {flops / 1e9:.2f} GFLOP; networks {r['networks']:.1f} GFLOP/s"
        f" ({100 * r['networks / matmul']:.0f} % of the matmul), full step {r['full step']:.1f} GFLOP/s"
        f" ({100 * r['full step / matmul']:.0f} %), 1024x1024 float32 matmul {r['matmul']:.1f} GFLOP/s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
