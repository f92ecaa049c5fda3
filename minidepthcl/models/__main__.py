"""Parameter counts and network forward+backward time of the presets.

``python -m minidepthcl.models [--presets smoke tiny] [--batch 16] [--repeats 10] [--threads 2]``

The timed work is what one training step asks of the networks on a stream batch: the depth network on B
targets and the pose network on the 2 B (target, source) pairs, forward and backward through a trivial loss
(the sum of the outputs), at the preset's input size. Median over ``--repeats`` after ``--warmup`` (2) runs.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from minidepthcl.models.build import DepthPoseModel
from minidepthcl.models.presets import PRESETS


def count(module: torch.nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def time_step(
    model: DepthPoseModel, batch: int, height: int, width: int, repeats: int, warmup: int = 2
) -> float:
    """Median seconds of one networks-only forward+backward (module docstring)."""
    gen = torch.Generator().manual_seed(0)
    target = torch.rand(batch, 3, height, width, generator=gen)
    sources = torch.rand(batch, 2, 3, height, width, generator=gen)
    times = []
    for i in range(repeats + warmup):
        model.zero_grad(set_to_none=True)
        start = time.perf_counter()
        disps = model.forward_depth(target)
        T, K = model.forward_pose(target, sources)
        loss = sum(d.sum() for d in disps) + T.sum() + (0.0 if K is None else K.sum())
        loss.backward()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-time", action="store_true", help="parameter counts only")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch {args.batch}")
    cols = ("input", 8), ("depth enc", 10), ("depth dec", 10), ("pose", 10), ("total", 11), ("fwd+bwd", 9)
    print(f"{'preset':8} " + " ".join(f"{c:>{w}}" for c, w in cols))
    for name in args.presets:
        cfg = PRESETS[name]
        model = DepthPoseModel.from_config(cfg).train()
        size = f"{cfg.image_height}x{cfg.image_width}"
        secs = ""
        if not args.no_time:
            h, w = cfg.image_height, cfg.image_width
            secs = f"{time_step(model, args.batch, h, w, args.repeats, args.warmup):.3f}s"
        print(
            f"{name:8} {size:>8} {count(model.depth.encoder):>10,} {count(model.depth.decoder):>10,} "
            f"{count(model.pose):>10,} {count(model):>11,} {secs:>9}"
        )


if __name__ == "__main__":
    main()
