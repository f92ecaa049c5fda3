"""Cityscapes (CUDE task "cityscapes"): 30-frame video snippets, depth from the stereo disparity.

Layout (the official ``leftImg8bit_sequence_trainvaltest.zip``, ``camera_trainvaltest.zip`` and
``disparity_trainvaltest.zip`` — or ``disparity_sequence_trainvaltest.zip`` — unpacked into one root)::

    <root>/leftImg8bit_sequence/<split>/<city>/<city>_<seq>_<frame>_leftImg8bit.png   1024x2048
    <root>/camera/<split>/<city>/<city>_<seq>_<frame>_camera.json    intrinsic.fx/fy/u0/v0, extrinsic.baseline
    <root>/disparity/<split>/<city>/<city>_<seq>_<frame>_disparity.png       (or disparity_sequence/...)

Split lines: ``train|val|test/<city>/<city>_<seq>_<frame>_leftImg8bit.png`` relative to
``<root>/leftImg8bit_sequence`` (``image_dir``). Sources: frame numbers t-1 and t+1 (6 digits) of the same
city and sequence id, when those files exist (snippets hold 30 frames; the frame numbers of a city recording
are global, so an existing t+-1 is the true neighbour).

Intrinsics and baseline: the target's own camera json when it exists, else — camera files ship for the
annotated frame of each snippet (frame 19 of 30) only — the json of the same city and sequence id with the
nearest frame number, at most 29 frames away (the authors' choice too; the calibration of a recording does not
change within a snippet). GT (test split): disparity ``d = (p - 1) / 256`` for ``p > 1`` (``p = 0``: invalid;
``p = 1``: zero disparity, infinitely far: invalid), depth = ``baseline * fx / d``.

Ego-car bonnet: ``crop_bottom=0.25`` (default) drops the bottom quarter before the aspect crop: at 1024x2048
rows 0..767 are kept, then the 10/3 crop keeps rows 77..690 (614 rows) of all 2048 columns. ``crop_bottom=0``
keeps the bonnet (rows 205..818). Evaluation: 80 m.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from minidepthcl.data.real.common import (
    CropBox,
    FileIndex,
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

NATIVE_SIZE = (1024, 2048)
#: How far (frames) the camera json of another frame of the same sequence may be.
MAX_CAMERA_OFFSET = 29
_PATH = re.compile(
    r"(?P<split>train|val|test)/(?P<city>[^/_\s]+)/(?P=city)_(?P<seq>\d{6})_(?P<frame>\d{6})_leftImg8bit\.png"
)
_CAMERA = re.compile(r"(?P<city>[^/_\s]+)_(?P<seq>\d{6})_(?P<frame>\d{6})_camera\.json")
EXPECTED = "'train|val|test/<city>/<city>_<6-digit seq>_<6-digit frame>_leftImg8bit.png'"


@dataclass(frozen=True)
class CityscapesLine:
    """A parsed split line."""

    split: str
    city: str
    seq: str
    frame: int
    path: str

    def name(self, frame: int, kind: str, ext: str = "png") -> str:
        return f"{self.city}_{self.seq}_{frame:06d}_{kind}.{ext}"


def parse_split_line(line: str) -> CityscapesLine:
    """Parse one Cityscapes split line; ValueError if it has another format.

    >>> parse_split_line("train/aachen/aachen_000116_000024_leftImg8bit.png").frame
    24
    """
    m = match_split_line(line, _PATH, expected=EXPECTED)
    return CityscapesLine(m["split"], m["city"], m["seq"], int(m["frame"]), m.string)


@dataclass(frozen=True)
class CityscapesCamera:
    """What a camera json gives: ``K`` ``(3, 3)`` at 1024x2048 and the stereo baseline in metres."""

    K: np.ndarray
    baseline: float


def read_camera(path: Path) -> CityscapesCamera:
    """Parse a ``*_camera.json``."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        intr, baseline = data["intrinsic"], float(data["extrinsic"]["baseline"])
        fx, fy, u0, v0 = (float(intr[k]) for k in ("fx", "fy", "u0", "v0"))
    except OSError:
        raise DataError(f"cityscapes: cannot read camera file {path}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(
            f"cityscapes: {path}: expected JSON with intrinsic.fx/fy/u0/v0 and extrinsic.baseline ({exc!r})"
        ) from None
    if not (fx > 0 and fy > 0 and baseline > 0):
        raise DataError(f"cityscapes: {path}: fx, fy and baseline must be > 0")
    return CityscapesCamera(np.array([[fx, 0.0, u0], [0.0, fy, v0], [0.0, 0.0, 1.0]]), baseline)


def find_camera_file(folder: Path, rec: CityscapesLine, files: FileIndex) -> Path | None:
    """The target's camera json, else the nearest-numbered one of its sequence (<= 29 frames away)."""
    own = folder / rec.name(rec.frame, "camera", "json")
    if files.exists(own):
        return own
    best: tuple[int, str] | None = None
    for name in files.names(folder):
        m = _CAMERA.fullmatch(name)
        if m and (m["city"], m["seq"]) == (rec.city, rec.seq):
            offset = abs(int(m["frame"]) - rec.frame)
            if offset <= MAX_CAMERA_OFFSET and (best is None or (offset, name) < best):
                best = (offset, name)
    return folder / best[1] if best else None


def disparity_to_depth(png: np.ndarray, fx: float, baseline: float) -> np.ndarray:
    """Cityscapes disparity PNG -> float32 depth in metres (0 = invalid).

    >>> disparity_to_depth(np.array([[0, 1, 257, 2561]], dtype=np.uint16), fx=2000.0, baseline=0.2).tolist()
    [[0.0, 0.0, 400.0, 40.0]]
    """
    d = (png.astype(np.float64) - 1.0) / 256.0
    valid = png > 1
    depth = np.divide(baseline * fx, d, out=np.zeros_like(d), where=valid)
    return depth.astype(np.float32)


class CityscapesTask(RealTask):
    """Cityscapes split (module docstring); GT handle: ``(disparity path, fx, baseline)``."""

    def read_gt(self, sample: RealSample, box: CropBox, size: tuple[int, int]) -> np.ndarray:
        path, fx, baseline = sample.gt
        depth = disparity_to_depth(read_png16(path, sample.native_size), fx, baseline)
        return crop_resize_dense_depth(depth, box, size)


def load_cityscapes_task(
    root: str | Path,
    split_file: str | Path,
    split: str,
    task_id: int,
    size: tuple[int, int],
    *,
    crop_bottom: float = 0.25,
    image_dir: str = "leftImg8bit_sequence",
    native_size: tuple[int, int] = NATIVE_SIZE,
    gt_size: tuple[int, int] | None = None,
    missing_sources: str | None = None,
    max_samples: int | None = None,
    num_workers: int | None = None,
    eval_settings: EvalSettings | None = None,
) -> CityscapesTask:
    """The Cityscapes task of a split file (module docstring).

    Args:
        root: the folder holding ``leftImg8bit_sequence/``, ``camera/`` and ``disparity/``.
        split_file: a split list in the CUDE format.
        split: ``"train"`` or ``"test"``.
        task_id: the task's position in the CL sequence.
        size: output ``(H, W)``.
        crop_bottom: fraction of rows removed at the bottom (the ego-car bonnet) before the aspect crop.
        image_dir: the image folder under ``root`` (``leftImg8bit`` works for test splits: no sources there).
        native_size: ``(H0, W0)`` every image must have (1024x2048).
        gt_size, missing_sources, max_samples, num_workers, eval_settings: as
            :func:`~minidepthcl.data.real.kitti.load_kitti_task`.
    """
    root, split_file = Path(root), Path(split_file)
    H0, W0 = native = check_size_arg("native_size", native_size)
    if not (isinstance(crop_bottom, int | float) and 0 <= crop_bottom < 1):
        raise DataError(f"cityscapes: crop_bottom: expected a fraction in [0, 1), got {crop_bottom!r}")
    cut = int(np.floor(crop_bottom * H0 + 0.5))
    region = (0, 0, H0 - cut, W0) if cut else None
    collector = SampleCollector("cityscapes", split_file, split, missing_sources)
    cameras: dict[Path, CityscapesCamera] = {}
    for line_no, rec in collector.records(parse_split_line):
        camera_dir = root / "camera" / rec.split / rec.city
        camera_path = find_camera_file(camera_dir, rec, collector.files)
        if camera_path is None:
            raise DataError(
                f"{collector.where(line_no)}: no camera file for {rec.path}: neither "
                f"{camera_dir / rec.name(rec.frame, 'camera', 'json')} nor one of sequence "
                f"{rec.city}_{rec.seq} within {MAX_CAMERA_OFFSET} frames"
            )
        if camera_path not in cameras:
            cameras[camera_path] = read_camera(camera_path)
        camera = cameras[camera_path]
        gt = None
        if collector.with_depth:
            gt = (_disparity_file(collector, root, rec, line_no), float(camera.K[0, 0]), camera.baseline)
        target = root / image_dir / rec.path
        prev, nxt = neighbour_frames(target, rec.frame, partial(rec.name, kind="leftImg8bit"))
        collector.add(line_no, target, prev, nxt, K=camera.K, native_size=native, region=region, gt=gt)
    settings = eval_settings or EVAL_SETTINGS["cityscapes"]
    return CityscapesTask.from_collector(
        collector, task_id, size, settings, gt_size, num_workers, max_samples
    )


def _disparity_file(collector: SampleCollector, root: Path, rec: CityscapesLine, line_no: int) -> Path:
    name = rec.name(rec.frame, "disparity")
    candidates = [
        root / folder / rec.split / rec.city / name for folder in ("disparity", "disparity_sequence")
    ]
    for path in candidates:
        if collector.files.exists(path):
            return path
    raise DataError(
        f"{collector.where(line_no)}: missing disparity file: looked for {' and '.join(map(str, candidates))}"
    )
