"""How much does the camera of each synthetic domain rotate, and how many pixels of image motion is that?

For the GT poses of one split of a preset's rendered data, per domain: the relative motion of frame t+1 in
frame t's camera (x right, y down, z forward), as a rotation vector split into **pitch** (about x), **yaw**
(about y) and **roll** (about z), in degrees per frame (median and 90th percentile of their magnitudes), the
median translation per frame (m), and the image motion the rotation alone causes at the principal point,
``fy |pitch|`` and ``fx |yaw|`` in pixels (small angles: a rotation by theta shifts the image by f theta).

Why it matters for learned intrinsics (paper Tables 3 and 7): a forward translation warps a pixel to
``pp + (p - pp) Z / (Z - t_z)``, which does not depend on the focal length, so the photometric loss sees a
wrong ``fx`` only through yaw and lateral translation and a wrong ``fy`` only through pitch and vertical
translation (Gordon et al. 2019 make the same point). Where those are a fraction of a pixel per frame, the
focal length is nearly free to drift.

    python benchmarks/camera_motion.py --preset tiny-paper-regime [--split test] [--tasks cude4]

Writes ``camera_motion.json`` and ``camera_motion.md`` into ``--out`` when given.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from data_synth.consistency import relative_pose
from minidepthcl.cli import ensure_data
from minidepthcl.config import build_config, resolve_tasks
from minidepthcl.data.synthetic import read_sequence, sequence_files
from minidepthcl.errors import DataError, MiniDepthCLError
from minidepthcl.io import write_json_and_markdown

AXES = ("pitch", "yaw", "roll")


def frame_motion(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative motion between consecutive frames of ``poses`` ``(T, 4, 4)`` camera-to-world.

    Returns ``rot`` ``(T - 1, 3)``: the rotation vector of frame t+1 in frame t's camera in degrees, ordered
    (pitch about x, yaw about y, roll about z); ``trans`` ``(T - 1, 3)``: its translation in metres.
    """
    poses = np.asarray(poses, np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 2:
        raise DataError(f"poses: expected (T >= 2, 4, 4) camera-to-world matrices, got shape {poses.shape}")
    rel = np.stack([relative_pose(poses, t + 1, t) for t in range(len(poses) - 1)])  # T_{t<-t+1}
    rot = np.degrees(Rotation.from_matrix(rel[:, :3, :3]).as_rotvec())
    return rot, rel[:, :3, 3]


def motion_summary(rot: np.ndarray, trans: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> dict[str, float]:
    """Medians and 90th percentiles of |pitch|, |yaw|, |roll| (deg), median |t| per axis (m), and the median
    image motion of pitch and yaw (px) with each pair's own ``fx, fy`` (``(N,)``)."""
    a, t = np.abs(rot), np.abs(trans)
    out: dict[str, float] = {"pairs": len(a)}
    for i, name in enumerate(AXES):
        out[f"{name}_deg_median"] = float(np.median(a[:, i]))
        out[f"{name}_deg_p90"] = float(np.percentile(a[:, i], 90))
    for i, name in enumerate("xyz"):
        out[f"t{name}_m_median"] = float(np.median(t[:, i]))
    out["pitch_px_median"] = float(np.median(fy * np.radians(a[:, 0])))
    out["yaw_px_median"] = float(np.median(fx * np.radians(a[:, 1])))
    return out


def domain_motion(root: Path, domain: str, split: str) -> dict[str, float]:
    """:func:`motion_summary` over every sequence of ``split`` of ``domain`` in the dataset at ``root``."""
    rots, trans, fx, fy = [], [], [], []
    for path in sequence_files(root, domain, split):  # the manifest's list, DataError when it has none
        seq = read_sequence(path)
        r, t = frame_motion(seq["poses"])
        rots.append(r)
        trans.append(t)
        fx.append(np.full(len(r), seq["K"][0, 0]))
        fy.append(np.full(len(r), seq["K"][1, 1]))
    return motion_summary(*map(np.concatenate, (rots, trans, fx, fy)))


def markdown(report: dict) -> str:
    lines = [
        f"# Camera motion per frame, {report['split']} split of `{report['root']}`",
        "",
        "| domain | pairs | pitch / yaw / roll, median (deg) | p90 (deg) "
        "| median image motion of pitch / yaw (px) | median translation x / y / z (m) |",
        "|---|---|---|---|---|---|",
    ]
    for d, s in report["domains"].items():
        med = " / ".join(f"{s[f'{a}_deg_median']:.3f}" for a in AXES)
        p90 = " / ".join(f"{s[f'{a}_deg_p90']:.3f}" for a in AXES)
        t = " / ".join(f"{s[f't{a}_m_median']:.3f}" for a in "xyz")
        px = f"{s['pitch_px_median']:.3f} / {s['yaw_px_median']:.3f}"
        lines.append(f"| {d} | {s['pairs']} | {med} | {p90} | {px} | {t} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="tiny-paper-regime")
    p.add_argument("--tasks", default="cude4", help="a sequence name or comma list of domains")
    p.add_argument("--split", default="test", choices=("train", "test", "val"))
    p.add_argument("--data-root", help="a rendered dataset (default: the preset's, rendered if missing)")
    p.add_argument("--out", help="folder for camera_motion.json / .md")
    args = p.parse_args(argv)
    try:
        cfg = build_config(args.preset, "nct", sets=[f"data.tasks={args.tasks}"])
        root = Path(args.data_root) if args.data_root else ensure_data(cfg, quiet=True)
        domains = {d: domain_motion(root, d, args.split) for d in resolve_tasks(args.tasks)}
    except MiniDepthCLError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    report = {"root": str(root), "split": args.split, "domains": domains}
    md = markdown(report)
    print(md, end="")
    if args.out:
        write_json_and_markdown(args.out, "camera_motion", report, md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
