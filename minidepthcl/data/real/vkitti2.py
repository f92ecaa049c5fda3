"""Virtual KITTI 2 (CUDE task "vkitti2"): rendered KITTI-like drives with exact depth.

Layout (the official ``vkitti_2.0.3_rgb.tar``, ``vkitti_2.0.3_depth.tar`` and ``vkitti_2.0.3_textgt.tar.gz``
unpacked into one root)::

    <root>/SceneXX/<variation>/frames/rgb/Camera_<c>/rgb_<5-digit frame>.jpg
    <root>/SceneXX/<variation>/frames/depth/Camera_<c>/depth_<5-digit frame>.png   uint16, centimetres
    <root>/SceneXX/<variation>/intrinsic.txt     header "frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]"

``<variation>`` is clone, fog, morning, overcast, rain, sunset, 15-deg-left, ... Split lines are the rgb paths
relative to the root; sources are the frames numbered t-1 and t+1 in the same folder. ``K`` comes from the
``intrinsic.txt`` row of the target's frame and camera (native size 375x1242). GT: z-depth = value / 100 m;
65535 (sky, beyond the renderer's range) and 0 are invalid. Evaluation: 80 m.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minidepthcl.data.real.common import (
    CropBox,
    RealSample,
    RealTask,
    SampleCollector,
    check_size_arg,
    crop_resize_dense_depth,
    match_split_line,
    neighbour_frames,
    read_png16,
)
from minidepthcl.data.tasks import EVAL_SETTINGS, EvalSettings
from minidepthcl.errors import DataError

NATIVE_SIZE = (375, 1242)
#: uint16 value of pixels without depth (the sky).
SKY = 65535
_PATH = re.compile(
    r"(?P<scene>Scene\d{2})/(?P<variation>[A-Za-z0-9_-]+)/frames/rgb/Camera_(?P<cam>\d)/rgb_(?P<frame>\d{5})\.jpg"
)
EXPECTED = "'SceneXX/<variation>/frames/rgb/Camera_<c>/rgb_<5-digit frame>.jpg'"
_INTRINSIC_COLUMNS = ("frame", "cameraID", "K[0,0]", "K[1,1]", "K[0,2]", "K[1,2]")


@dataclass(frozen=True)
class VKitti2Line:
    """A parsed split line."""

    scene: str
    variation: str
    camera: int
    frame: int
    path: str


def parse_split_line(line: str) -> VKitti2Line:
    """Parse one VKITTI2 split line; ValueError if it has another format.

    >>> parse_split_line("Scene01/morning/frames/rgb/Camera_0/rgb_00392.jpg").frame
    392
    """
    m = match_split_line(line, _PATH, expected=EXPECTED)
    return VKitti2Line(m["scene"], m["variation"], int(m["cam"]), int(m["frame"]), m.string)


def read_intrinsics(path: Path) -> dict[tuple[int, int], np.ndarray]:
    """``intrinsic.txt`` as ``{(frame, cameraID): K (3, 3)}``."""
    try:
        lines = [ln.split() for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    except OSError:
        raise DataError(f"vkitti2: missing intrinsics file {path}") from None
    if not lines or tuple(lines[0]) != _INTRINSIC_COLUMNS:
        raise DataError(f"vkitti2: {path}: expected the header {' '.join(_INTRINSIC_COLUMNS)!r}")
    out = {}
    for n, row in enumerate(lines[1:], start=2):
        try:
            frame, cam, fx, fy, cx, cy = (float(x) for x in row)
        except ValueError:
            raise DataError(f"vkitti2: {path}:{n}: expected 6 numbers, got {' '.join(row)!r}") from None
        out[int(frame), int(cam)] = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return out


def decode_depth(png: np.ndarray) -> np.ndarray:
    """uint16 centimetres -> float32 metres, sky (65535) and 0 -> 0 (invalid).

    >>> decode_depth(np.array([[150, 65535, 0]], dtype=np.uint16)).tolist()
    [[1.5, 0.0, 0.0]]
    """
    return np.where(png == SKY, 0.0, png.astype(np.float32) / 100.0).astype(np.float32)


class VKitti2Task(RealTask):
    """VKITTI2 split (module docstring); GT handle: the depth PNG path."""

    def read_gt(self, sample: RealSample, box: CropBox, size: tuple[int, int]) -> np.ndarray:
        return crop_resize_dense_depth(decode_depth(read_png16(sample.gt, sample.native_size)), box, size)


def load_vkitti2_task(
    root: str | Path,
    split_file: str | Path,
    split: str,
    task_id: int,
    size: tuple[int, int],
    *,
    native_size: tuple[int, int] = NATIVE_SIZE,
    gt_size: tuple[int, int] | None = None,
    missing_sources: str | None = None,
    max_samples: int | None = None,
    num_workers: int | None = None,
    eval_settings: EvalSettings | None = None,
) -> VKitti2Task:
    """The VKITTI2 task of a split file (module docstring).

    Args:
        root: the folder holding ``SceneXX``.
        split_file: a split list in the CUDE format.
        split: ``"train"`` or ``"test"``.
        task_id: the task's position in the CL sequence.
        size: output ``(H, W)``.
        native_size: ``(H0, W0)`` every image must have (375x1242).
        gt_size, missing_sources, max_samples, num_workers, eval_settings: as
            :func:`~minidepthcl.data.real.kitti.load_kitti_task`.
    """
    root, split_file = Path(root), Path(split_file)
    native = check_size_arg("native_size", native_size)
    collector = SampleCollector("vkitti2", split_file, split, missing_sources)
    intrinsics: dict[Path, dict[tuple[int, int], np.ndarray]] = {}
    for line_no, rec in collector.records(parse_split_line):
        scene_dir = root / rec.scene / rec.variation
        calib_path = scene_dir / "intrinsic.txt"
        if calib_path not in intrinsics:
            intrinsics[calib_path] = read_intrinsics(calib_path)
        K = intrinsics[calib_path].get((rec.frame, rec.camera))
        if K is None:
            raise DataError(
                f"{collector.where(line_no)}: {calib_path} has no row for frame {rec.frame}, "
                f"camera {rec.camera}"
            )
        target = root / rec.path
        gt = None
        if collector.with_depth:
            name = f"depth_{rec.frame:05d}.png"
            gt = collector.require(
                scene_dir / "frames" / "depth" / f"Camera_{rec.camera}" / name, line_no, "depth"
            )
        prev, nxt = neighbour_frames(target, rec.frame, "rgb_{:05d}.jpg".format)
        collector.add(line_no, target, prev, nxt, K=K, native_size=native, gt=gt)
    settings = eval_settings or EVAL_SETTINGS["vkitti2"]
    return VKitti2Task.from_collector(collector, task_id, size, settings, gt_size, num_workers, max_samples)
