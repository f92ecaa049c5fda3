"""Render speed of data_synth: frames per second per domain and size, and the wall time of the tiny CUDE-4.

    python benchmarks/render.py                 # fps at 48x160 and 192x640 + the whole tiny CUDE-4
    python benchmarks/render.py --no-dataset    # fps table only
    python benchmarks/render.py --sizes 48x160 96x320 --repeats 5
    python benchmarks/render.py --consistency   # also the GT-warp check per domain (README table)

fps = frames / wall time of ``render_sequence`` (scene building included, the per-process texture atlas built
once beforehand), median over ``--repeats`` sequences. The dataset time is a cold ``render_dataset`` into a
temporary directory with the default worker count (min(2, cpu count)).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from data_synth import CUDE4, DOMAINS, TINY, render_dataset, render_sequence
from data_synth.consistency import photometric_floor, sequence_consistency


def _cpu() -> float:
    """User + system CPU seconds of this process and its finished children (the worker pool)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def fps(domain: str, size: tuple[int, int], frames: int, repeats: int) -> float:
    render_sequence(domain, seed=99, split="train", index=0, size=size, frames=2)  # warm-up: texture atlas
    rates = []
    for i in range(repeats):
        t0 = time.perf_counter()
        render_sequence(domain, seed=99, split="train", index=i + 1, size=size, frames=frames)
        rates.append(frames / (time.perf_counter() - t0))
    return statistics.median(rates)


def consistency(domain: str, size: tuple[int, int], n: int, frames: int) -> dict[str, float]:
    """Mean over ``n`` test sequences of the GT-warp check (t-1 and t+1 into t) and the photometric floor."""
    rows = []
    for i in range(n):
        seq = render_sequence(domain, seed=0, split="test", index=i, size=size, frames=frames)
        rows.append({**sequence_consistency(seq), **photometric_floor(seq)})
    return {k: statistics.fmean(r[k] for r in rows) for k in rows[0]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", nargs="+", default=["48x160", "192x640"])
    p.add_argument("--domains", nargs="+", default=list(DOMAINS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-dataset", action="store_true", help="skip the tiny CUDE-4 timing")
    p.add_argument("--consistency", action="store_true", help="GT-warp check per domain at the first size")
    args = p.parse_args()
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes]
    print(f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    print("| domain | " + " | ".join(f"fps {h}x{w}" for h, w in sizes) + " |")
    print("|---|" + "---|" * len(sizes))
    for d in args.domains:
        row = [fps(d, s, frames=10 if s[0] * s[1] <= 96 * 320 else 3, repeats=args.repeats) for s in sizes]
        print(f"| {d} | " + " | ".join(f"{r:.1f}" for r in row) + " |", flush=True)
    if args.consistency:
        size = sizes[0]
        print(f"\nGT-warp check at {size[0]}x{size[1]}: 4 test sequences x 10 frames, sources t-1 and t+1")
        print("| domain | warp L1 | identity L1 | checked px | geometry | warp loss | identity loss |")
        print("|---|---|---|---|---|---|---|")
        for d in args.domains:
            r = consistency(d, size, 4, 10)
            print(
                f"| {d} | {r['warp']:.4f} | {r['identity']:.4f} | {r['fraction']:.0%} | "
                f"{r['geometry']:.1e} | {r['warp_loss']:.4f} | {r['identity_loss']:.4f} |",
                flush=True,
            )
    if not args.no_dataset:
        with tempfile.TemporaryDirectory() as tmp:
            cpu0 = _cpu()
            t0 = time.perf_counter()
            render_dataset(tmp, CUDE4)
            dt = time.perf_counter() - t0
            cpu = _cpu() - cpu0
        n = len(CUDE4) * (TINY["n_train"] + TINY["n_test"])
        print(
            f"tiny CUDE-4 ({n} sequences x {TINY['frames']} frames at {TINY['size'][0]}x{TINY['size'][1]}, "
            f"train + test): {dt:.1f} s wall, {cpu:.1f} s CPU (all processes), "
            f"load average {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
