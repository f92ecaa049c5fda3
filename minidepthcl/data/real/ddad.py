"""DDAD (CUDE-5's fifth task "ddad"): optional, **not readable by this project** — the split file is
parsed and checked, then loading stops with :class:`DDADNotSupportedError` (a
:class:`~minidepthcl.errors.DataError`).

Why: DDAD (``DDAD.tar`` from TRI) ships in TRI's DGP format. As far as known (from DGP's documentation, not
checked against the files here): a scene is ``<root>/<scene>/scene_<sha1>.json``, a protobuf record serialised
as JSON whose samples reference per-datum files (images ``rgb/CAMERA_XX/<timestamp>.png``, LiDAR sweeps
``point_cloud/LIDAR/<timestamp>.npz``), a ``calibration/<sha1>.json`` with per-sensor intrinsics and
extrinsics, and per-datum poses. The ground-truth depth must be made by moving each LiDAR sweep into a camera
with those poses and projecting it. The authors read all this with TRI's ``dgp`` package
(``SynchronizedSceneDataset``), which cannot be installed here; without it (or the real files) the exact field
names, the point-cloud array layout and the pose chaining cannot be verified, and an adapter written from
memory could produce silently wrong depth, so this one refuses instead.

Split file (``ddad_cl.json``, the DGP dataset-json format): ``{"scene_splits": {"0": {"filenames": [...]},
"1": {"filenames": [...]}}}`` with ``<6-digit scene>/scene_<40 hex>.json`` names relative to the DDAD root;
split "0" (DGP's TRAIN) is the CUDE training set, "1" (VAL) the test set. Evaluation would be 200 m.

CUDE-4 (vkitti2 -> kitti -> nyuv2 -> cityscapes) needs no DDAD.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from minidepthcl.errors import DataError

#: DGP split ids of the CUDE splits.
SPLIT_IDS = {"train": "0", "test": "1"}
_SCENE = re.compile(r"\d{6}/scene_[0-9a-f]{40}\.json")
EXPECTED = "'<6-digit scene>/scene_<40 hex digits>.json'"


class DDADNotSupportedError(DataError, NotImplementedError):
    """DDAD's native format cannot be read without TRI's dgp package (module docstring)."""


def parse_split_file(split_file: str | Path) -> dict[str, list[str]]:
    """``{"train": [...], "test": [...]}`` scene json names of a ``ddad_cl.json``-style split file."""
    split_file = Path(split_file)
    try:
        data = json.loads(split_file.read_text(encoding="utf-8"))
        splits = data["scene_splits"]
        out = {name: list(splits[sid]["filenames"]) for name, sid in SPLIT_IDS.items()}
    except OSError as exc:
        raise DataError(f"ddad: cannot read split file {split_file}: {exc}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(
            f"ddad: {split_file}: expected JSON "
            f"{{'scene_splits': {{'0': {{'filenames': [...]}}, '1': ...}}}} ({exc!r})"
        ) from None
    for name, files in out.items():
        for i, f in enumerate(files):
            if not isinstance(f, str) or not _SCENE.fullmatch(f):
                raise DataError(
                    f"ddad: {split_file}: split {name!r}, filename #{i}: got {f!r}, expected {EXPECTED}"
                )
    return out


def load_ddad_task(
    root: str | Path,
    split_file: str | Path,
    split: str,
    task_id: int,
    size: tuple[int, int],
    **options: object,
) -> None:
    """Check the split file and the scene files it lists, then raise :class:`DDADNotSupportedError`."""
    scenes = parse_split_file(split_file)[split]
    missing = [s for s in scenes if not (Path(root) / s).is_file()]
    found = (
        f"{len(scenes) - len(missing)} of {len(scenes)} scene files of the {split} split found under {root}"
    )
    raise DDADNotSupportedError(
        f"ddad: {found}, but DDAD's DGP format (protobuf scene json, calibration json, LiDAR .npz, poses) "
        "cannot be read without TRI's dgp package, which this installation lacks, so the LiDAR ground truth "
        "cannot be generated reliably; DDAD is optional (CUDE-5): run CUDE-4 without it "
        "(docs/real_datasets.md)"
    )
