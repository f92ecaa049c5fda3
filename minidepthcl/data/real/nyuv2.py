"""NYU Depth v2 (CUDE task "nyuv2"): indoor Kinect video for training, the labelled images for testing.

Layout, "as commonly exported" (this project ships no exporter): the raw scenes (``nyu_depth_v2_raw.zip`` or
the per-scene raw zips) as one JPEG per synchronised RGB frame, and the labelled test images of
``nyu_depth_v2_labeled.mat`` (with the official ``splits.mat`` test indices) as PNGs::

    <root>/training/<scene>/<frame>.jpg        e.g. training/living_room_0022/000243.jpg, 640x480
    <root>/testing/color/<id>.png              e.g. testing/color/0638.png (labelled test image), 640x480
    <root>/testing/depth/<id>.png              uint16 depth in millimetres, 0 = invalid

Split lines are those paths relative to the root. Training sources are the frames numbered t-1 and t+1 of
the same scene folder (same zero-padding and extension). The labelled test images are single frames without
a video: their sources are the target itself (``frames[:, 0] == frames[:, 1] == frames[:, 2]``); a test
sample is only ever used for depth evaluation. Training depth is not read.

Intrinsics: the official NYUv2 colour camera values ``fx 518.8579, fy 519.4696, cx 325.5824, cy 253.7362`` at
640x480, for every image (scaled if ``native_size`` says the export was resized). ``border=16`` drops the
16-pixel frame that the registration leaves white/invalid around the labelled images (common in indoor
depth work; default 0: off, as in the authors' code); it applies to images and depth before the aspect crop
(at 640x480 the aspect crop keeps rows 144..335 only, so the top and bottom borders are cut anyway).
GT: depth = value / ``depth_scale`` m (1000: millimetres; the authors' loader divides by 5000, for exports
that store depth that way). Evaluation: 10 m.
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
from minidepthcl.reference.camera import scale_intrinsics

NATIVE_SIZE = (480, 640)
#: Official NYUv2 RGB intrinsics (toolbox ``camera_params.m``) at 640x480.
K_NYU = np.array([[518.8579, 0.0, 325.5824], [0.0, 519.4696, 253.7362], [0.0, 0.0, 1.0]])
_TRAIN = re.compile(r"training/(?P<scene>[^/\s]+)/(?P<frame>\d+)\.(?P<ext>jpg|png)")
_TEST = re.compile(r"testing/color/(?P<frame>\d+)\.(?P<ext>png|jpg)")
EXPECTED = "'training/<scene>/<frame number>.jpg' or 'testing/color/<id>.png'"


@dataclass(frozen=True)
class NYUv2Line:
    """A parsed split line; ``scene`` is None for a labelled test image."""

    scene: str | None
    frame: int
    digits: int
    ext: str
    path: str

    def name(self, frame: int) -> str:
        """The file name of frame ``frame`` of this scene (same zero-padding and extension)."""
        return f"{frame:0{self.digits}d}.{self.ext}"


def parse_split_line(line: str) -> NYUv2Line:
    """Parse one NYUv2 split line; ValueError if it has another format.

    >>> parse_split_line("training/living_room_0022/000243.jpg").scene
    'living_room_0022'
    >>> parse_split_line("testing/color/0638.png").frame
    638
    """
    m = match_split_line(line, _TRAIN, _TEST, expected=EXPECTED)
    scene = m.groupdict().get("scene")
    return NYUv2Line(scene, int(m["frame"]), len(m["frame"]), m["ext"], m.string)


def decode_depth(png: np.ndarray, depth_scale: float = 1000.0) -> np.ndarray:
    """uint16 depth in ``1 / depth_scale`` metres (default millimetres) -> float32 metres (0 = invalid).

    >>> decode_depth(np.array([[2500, 0]], dtype=np.uint16)).tolist()
    [[2.5, 0.0]]
    """
    return (png.astype(np.float64) / depth_scale).astype(np.float32)


class NYUv2Task(RealTask):
    """NYUv2 split (module docstring); GT handle: ``(depth PNG path, depth_scale)``."""

    def read_gt(self, sample: RealSample, box: CropBox, size: tuple[int, int]) -> np.ndarray:
        path, depth_scale = sample.gt
        return crop_resize_dense_depth(
            decode_depth(read_png16(path, sample.native_size), depth_scale), box, size
        )


def load_nyuv2_task(
    root: str | Path,
    split_file: str | Path,
    split: str,
    task_id: int,
    size: tuple[int, int],
    *,
    border: int = 0,
    depth_scale: float = 1000.0,
    native_size: tuple[int, int] = NATIVE_SIZE,
    gt_size: tuple[int, int] | None = None,
    missing_sources: str | None = None,
    max_samples: int | None = None,
    num_workers: int | None = None,
    eval_settings: EvalSettings | None = None,
) -> NYUv2Task:
    """The NYUv2 task of a split file (module docstring).

    Args:
        root: the folder holding ``training/`` and ``testing/``.
        split_file: a split list in the CUDE format.
        split: ``"train"`` (``training/`` lines) or ``"test"`` (``testing/color/`` lines).
        task_id: the task's position in the CL sequence.
        size: output ``(H, W)``.
        border: pixels dropped on every side before the aspect crop (16: the white border; 0: none).
        depth_scale: depth PNG units per metre (1000: millimetres).
        native_size: ``(H0, W0)`` of the exported images (640x480; ``K`` is scaled from 640x480 otherwise).
        gt_size, missing_sources, max_samples, num_workers, eval_settings: as
            :func:`~minidepthcl.data.real.kitti.load_kitti_task`.
    """
    root, split_file = Path(root), Path(split_file)
    H0, W0 = native = check_size_arg("native_size", native_size)
    if isinstance(border, bool) or not isinstance(border, int) or not 0 <= 2 * border < min(H0, W0):
        raise DataError(
            f"nyuv2: border: expected an integer >= 0 smaller than half the image, got {border!r}"
        )
    region = (border, border, H0 - 2 * border, W0 - 2 * border) if border else None
    if not (isinstance(depth_scale, int | float) and depth_scale > 0):
        raise DataError(f"nyuv2: depth_scale: expected a number > 0, got {depth_scale!r}")
    K = scale_intrinsics(K_NYU[None], W0 / NATIVE_SIZE[1], H0 / NATIVE_SIZE[0])[0]
    collector = SampleCollector("nyuv2", split_file, split, missing_sources)
    for line_no, rec in collector.records(parse_split_line):
        target = root / rec.path
        if rec.scene is None:  # a labelled test image: no video around it
            if not collector.with_depth:
                raise DataError(
                    f"{collector.where(line_no)}: {rec.path} is a labelled single image without neighbouring "
                    "frames; testing/ lines belong to a test split (split='test')"
                )
            gt = (collector.require(root / "testing" / "depth" / target.name, line_no, "depth"), depth_scale)
            collector.add(
                line_no, target, None, None, video=False, K=K, native_size=native, region=region, gt=gt
            )
            continue
        if collector.with_depth:
            raise DataError(
                f"{collector.where(line_no)}: {rec.path}: NYUv2 ground truth is read for the labelled "
                "testing/color/<id>.png images only; training/ lines belong to a training split"
            )
        prev, nxt = neighbour_frames(target, rec.frame, rec.name)
        collector.add(line_no, target, prev, nxt, K=K, native_size=native, region=region)
    settings = eval_settings or EVAL_SETTINGS["nyuv2"]
    return NYUv2Task.from_collector(collector, task_id, size, settings, gt_size, num_workers, max_samples)
