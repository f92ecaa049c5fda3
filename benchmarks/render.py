"""Render speed of data_synth: frames per second per domain and size, and the wall time of the tiny CUDE-4.

    python benchmarks/render.py                 # fps at 48x160 and 192x640 + the whole tiny CUDE-4
    python benchmarks/render.py --no-dataset    # fps table only
    python benchmarks/render.py --sizes 48x160 96x320 --repeats 5
    python benchmarks/render.py --consistency   # also the GT-warp check per domain (README table)
    python benchmarks/render.py --signal --no-fps --no-dataset   # photometric signal per band of rows
    python benchmarks/render.py --no-fps --no-dataset --pretrain  # the playground pretraining set's time

fps = frames / wall time of ``render_sequence`` (scene building included, the per-process texture atlas built
once beforehand), median over ``--repeats`` sequences. The dataset time is a cold ``render_dataset`` into a
temporary directory with the default worker count (min(2, cpu count)).

``--signal``: per domain and band of image rows (6 bands: 8 rows each at 48x160), the training loss's
per-pixel error (0.85 SSIM + 0.15 L1) of the unwarped source vs the target ("identity") and of the GT-depth
+ GT-pose warp vs the target ("warp"), on static, in-view, non-occluded pixels only (no sky, ego bonnet or
moving cars), sources t-1 and t+1 of 8 targets in each of 4 (``--n-seq``) test sequences, stops skipped. The
signal ratio identity / warp is what self-supervision can learn depth from: ~1 means any depth explains that
band. The ``ground`` columns restrict the same to road / floor pixels (world y = 0 by the GT). ``--erode``
keeps only pixels whose whole 3x3 SSIM window is judged (the texture alone, without nearby silhouettes and
borders).

``--pretrain``: a cold ``render_dataset`` of the playground pretraining set (64 train + 4 test sequences x 30
frames at 48x160, ``--workers``, default min(2, cpu count)).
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from data_synth import CUDE4, DOMAINS, PRETRAIN, TINY, render_dataset, render_sequence
from data_synth.consistency import photometric_floor, sequence_consistency, signal_bands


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


def signal(
    domain: str, size: tuple[int, int], n: int, frames: int, bands: int = 6, erode: bool = False
) -> dict:
    """:func:`signal_bands` pooled over ``n`` test sequences of ``frames`` frames."""
    total: dict = {}
    for i in range(n):
        seq = render_sequence(domain, seed=0, split="test", index=i, size=size, frames=frames)
        r = signal_bands(seq, bands, erode=erode)
        for k, v in r.items():
            total[k] = v if k == "rows" else total.get(k, 0) + v
    return total


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b > 0 else "-"


def print_signal(domain: str, r: dict) -> None:
    n, g = r["n"], r["ground"]
    for j, (r0, r1) in enumerate(r["rows"]):
        i, w = (r["identity"][j] / n[j], r["warp"][j] / n[j]) if n[j] else (np.nan, np.nan)
        gi, gw = (r["ground_identity"][j] / g[j], r["ground_warp"][j] / g[j]) if g[j] else (np.nan, np.nan)
        print(
            f"| {domain} | {r0}-{r1} | {i:.3f} | {w:.3f} | {_ratio(i, w)} | {g[j] / max(n[j], 1):.0%} | "
            f"{gi:.3f} | {gw:.3f} | {_ratio(gi, gw)} |"
        )
    i, w = r["identity"].sum() / n.sum(), r["warp"].sum() / n.sum()
    print(
        f"| {domain} | all | {i:.3f} | {w:.3f} | {_ratio(i, w)} | {g.sum() / n.sum():.0%} | | | |", flush=True
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", nargs="+", default=["48x160", "192x640"])
    p.add_argument("--domains", nargs="+", default=list(DOMAINS))
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--no-dataset", action="store_true", help="skip the tiny CUDE-4 timing")
    p.add_argument("--consistency", action="store_true", help="GT-warp check per domain at the first size")
    p.add_argument("--signal", action="store_true", help="photometric signal per band of rows, first size")
    p.add_argument("--erode", action="store_true", help="--signal on pixels with a fully judged 3x3 window")
    p.add_argument("--no-fps", action="store_true", help="skip the fps table")
    p.add_argument(
        "--n-seq", type=int, default=4, help="test sequences per domain for --signal/--consistency"
    )
    p.add_argument(
        "--pretrain", action="store_true", help="time the playground pretraining set (64 + 4 seq.)"
    )
    p.add_argument("--workers", type=int, default=None, help="processes for the dataset timings")
    args = p.parse_args()
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes]
    print(f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    if not args.no_fps:
        print("| domain | " + " | ".join(f"fps {h}x{w}" for h, w in sizes) + " |")
        print("|---|" + "---|" * len(sizes))
        for d in args.domains:
            row = [
                fps(d, s, frames=10 if s[0] * s[1] <= 96 * 320 else 3, repeats=args.repeats) for s in sizes
            ]
            print(f"| {d} | " + " | ".join(f"{r:.1f}" for r in row) + " |", flush=True)
    if args.signal:
        size = sizes[0]
        print(
            f"\nPhotometric signal at {size[0]}x{size[1]}: {args.n_seq} test sequences x 10 frames, "
            "sources t-1 and t+1"
        )
        print(
            "| domain | rows | identity | warp | ratio | ground | ground id. | ground warp | ground ratio |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for d in args.domains:
            print_signal(d, signal(d, size, args.n_seq, 10, erode=args.erode))
    if args.consistency:
        size = sizes[0]
        print(
            f"\nGT-warp check at {size[0]}x{size[1]}: {args.n_seq} test sequences x 10 frames, "
            "sources t-1 and t+1"
        )
        print("| domain | warp L1 | identity L1 | checked px | geometry | warp loss | identity loss |")
        print("|---|---|---|---|---|---|---|")
        for d in args.domains:
            r = consistency(d, size, args.n_seq, 10)
            print(
                f"| {d} | {r['warp']:.4f} | {r['identity']:.4f} | {r['fraction']:.0%} | "
                f"{r['geometry']:.1e} | {r['warp_loss']:.4f} | {r['identity_loss']:.4f} |",
                flush=True,
            )
    if not args.no_dataset:
        with tempfile.TemporaryDirectory() as tmp:
            cpu0 = _cpu()
            t0 = time.perf_counter()
            render_dataset(tmp, CUDE4, workers=args.workers)
            dt = time.perf_counter() - t0
            cpu = _cpu() - cpu0
        n = len(CUDE4) * (TINY["n_train"] + TINY["n_test"])
        print(
            f"tiny CUDE-4 ({n} sequences x {TINY['frames']} frames at {TINY['size'][0]}x{TINY['size'][1]}, "
            f"train + test): {dt:.1f} s wall, {cpu:.1f} s CPU (all processes), "
            f"load average {os.getloadavg()[0]:.2f}"
        )

    if args.pretrain:
        with tempfile.TemporaryDirectory() as tmp:
            cpu0 = _cpu()
            t0 = time.perf_counter()
            render_dataset(tmp, PRETRAIN, (48, 160), n_train=64, n_test=4, frames=30, workers=args.workers)
            dt = time.perf_counter() - t0
            cpu = _cpu() - cpu0
        print(
            f"playground pretraining set (64 + 4 sequences x 30 frames at 48x160): {dt:.1f} s wall, "
            f"{cpu:.1f} s CPU (all processes), load average {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
