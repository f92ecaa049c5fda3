"""Tiny dataset trees in the real layouts of KITTI, VKITTI2, NYUv2 and Cityscapes, written by the tests.

Every frame is one flat colour that encodes its frame number (:func:`frame_value`), so a batch shows which
file each slot came from even after JPEG compression and resizing.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np


def frame_value(frame: int) -> int:
    """The red level of frame ``frame`` (distinct for 23 consecutive frames, JPEG-safe, inside uint8)."""
    return 20 + 10 * (frame % 23)


def write_image(path: Path, size: tuple[int, int], value: int) -> Path:
    """A flat RGB image ``(H, W)`` of grey level ``value`` (PNG or JPEG by suffix)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.full((*size, 3), value, dtype=np.uint8)
    image[..., 2] = 255 - value  # a colour, so that an RGB/BGR swap shows
    assert cv2.imwrite(str(path), image[..., ::-1])
    return path


def write_png16(path: Path, data: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), data.astype(np.uint16))
    return path


def write_split(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------------- KITTI
KITTI_DATE = "2011_09_26"
KITTI_DRIVE = f"{KITTI_DATE}_drive_0001_sync"
KITTI_NATIVE = (15, 40)  # (H0, W0): taller than 10/3, so the aspect crop keeps 12 rows from row 1
#: P_rect_02: fx = fy = 20, cx = 19.5, cy = 7, and a baseline term -fx * 0.5 in the 4th column.
KITTI_P2 = np.array([[20.0, 0, 19.5, -10.0], [0, 20.0, 7.0, 0], [0, 0, 1.0, 0]])
KITTI_P3 = np.array([[22.0, 0, 19.0, -30.0], [0, 22.0, 7.5, 0], [0, 0, 1.0, 0]])
#: Velodyne (x forward, y left, z up) -> camera (x right, y down, z forward), then T.
KITTI_VELO_R = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])
KITTI_VELO_T = np.array([0.1, 0.2, 0.3])


def kitti_line(frame: int, camera: int = 2, pair: int | None = None) -> str:
    path = f"{KITTI_DATE}/{KITTI_DRIVE}/image_0{camera}/data/{frame:010d}.png"
    other = f"{KITTI_DATE}/{KITTI_DRIVE}/image_0{pair or camera}/data/{frame:010d}.png"
    return f"{path} {other}"


def make_kitti(root: Path, frames: int = 5, R_rect: np.ndarray | None = None) -> Path:
    """Drive 0001 of 2011_09_26 with ``frames`` frames per camera, calibration and Velodyne scans."""
    date_dir = root / KITTI_DATE
    date_dir.mkdir(parents=True, exist_ok=True)
    R_rect = np.eye(3) if R_rect is None else R_rect
    H0, W0 = KITTI_NATIVE

    def row(values: np.ndarray) -> str:
        return " ".join(f"{v:.12e}" for v in np.ravel(values))

    (date_dir / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        f"S_02: 1.392000e+03 5.120000e+02\nR_rect_00: {row(R_rect)}\n"
        f"S_rect_02: {W0} {H0}\nP_rect_02: {row(KITTI_P2)}\n"
        f"S_rect_03: {W0} {H0}\nP_rect_03: {row(KITTI_P3)}\n"
    )
    (date_dir / "calib_velo_to_cam.txt").write_text(
        f"calib_time: 15-Mar-2012 11:37:16\nR: {row(KITTI_VELO_R)}\nT: {row(KITTI_VELO_T)}\n"
        "delta_f: 0.000000e+00 0.000000e+00\ndelta_c: 0.000000e+00 0.000000e+00\n"
    )
    drive = date_dir / KITTI_DRIVE
    for f in range(frames):
        for cam in (2, 3):
            write_image(drive / f"image_0{cam}" / "data" / f"{f:010d}.png", KITTI_NATIVE, frame_value(f))
        write_velodyne(drive / "velodyne_points" / "data" / f"{f:010d}.bin", KITTI_POINTS)
    return root


#: Velodyne points (x, y, z, reflectance); in camera 0 (before rectification) they are
#: A = (1, 0.5, 10): u = (20 + 195 - 10) / 10 = 20.5, v = (10 + 70) / 10 = 8 -> output pixel (row 3, col 10);
#: B = (2, 1, 20): u = 21, v = 8, the same output pixel, farther (must lose);
#: C: behind the camera (z = -5); D = (0, -3.4, 10): v = 0.2, in row 0, which the aspect crop removes.
KITTI_POINTS = np.array(
    [[9.7, -0.9, -0.3, 0.5], [19.7, -1.9, -0.8, 0.5], [-5.3, 0.0, 0.0, 0.5], [9.7, 0.1, 3.6, 0.5]],
    dtype=np.float32,
)


def write_velodyne(path: Path, points: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    points.astype(np.float32).tofile(path)
    return path


# -------------------------------------------------------------------------------------------------- VKITTI2
VK_NATIVE = (12, 40)
VK_K = (30.0, 31.0, 19.5, 5.5)  # fx, fy, cx, cy


def vkitti2_line(frame: int, variation: str = "clone") -> str:
    return f"Scene01/{variation}/frames/rgb/Camera_0/rgb_{frame:05d}.jpg"


def make_vkitti2(root: Path, frames: int = 4, variation: str = "clone") -> Path:
    scene = root / "Scene01" / variation
    rows = ["frame cameraID K[0,0] K[1,1] K[0,2] K[1,2]"]
    for f in range(frames):
        for cam in (0, 1):
            write_image(
                scene / "frames" / "rgb" / f"Camera_{cam}" / f"rgb_{f:05d}.jpg", VK_NATIVE, frame_value(f)
            )
            rows.append(f"{f} {cam} " + " ".join(f"{v:g}" for v in VK_K))
        depth = np.full(VK_NATIVE, 1000, dtype=np.uint16)  # 10 m
        depth[:, :4] = 65535  # sky
        depth[1, 1 + 4] = 150  # 1.5 m at (row 1, col 5) -> output (0, 2) when halving
        write_png16(scene / "frames" / "depth" / "Camera_0" / f"depth_{f:05d}.png", depth)
    (scene / "intrinsic.txt").write_text("\n".join(rows) + "\n")
    return root


# ---------------------------------------------------------------------------------------------------- NYUv2
NYU_NATIVE = (48, 64)  # a 1/10 copy of 480x640


def make_nyuv2(
    root: Path, scene: str = "living_room_0022", frames: int = 3, test_ids: tuple[int, ...] = (1, 7)
):
    for f in range(frames):
        write_image(root / "training" / scene / f"{f:06d}.jpg", NYU_NATIVE, frame_value(f))
    for i in test_ids:
        write_image(root / "testing" / "color" / f"{i:04d}.png", NYU_NATIVE, frame_value(i))
        depth = np.full(NYU_NATIVE, 2500, dtype=np.uint16)  # 2.5 m
        depth[:, :8] = 0  # invalid band
        write_png16(root / "testing" / "depth" / f"{i:04d}.png", depth)
    return root


# ----------------------------------------------------------------------------------------------- Cityscapes
CS_NATIVE = (16, 40)  # crop_bottom=0.25 keeps rows 0..11: exactly 10/3
CS_CAMERA = {"fx": 20.0, "fy": 21.0, "u0": 19.5, "v0": 7.5, "baseline": 0.2}


def cityscapes_line(frame: int, split: str = "train", city: str = "aachen", seq: str = "000116") -> str:
    return f"{split}/{city}/{city}_{seq}_{frame:06d}_leftImg8bit.png"


def make_cityscapes(
    root: Path,
    split: str = "train",
    city: str = "aachen",
    seq: str = "000116",
    frames: range = range(17, 21),
    camera_frames: tuple[int, ...] = (19,),
    disparity_dir: str = "disparity",
) -> Path:
    for f in frames:
        name = f"{city}_{seq}_{f:06d}"
        write_image(
            root / "leftImg8bit_sequence" / split / city / f"{name}_leftImg8bit.png",
            CS_NATIVE,
            frame_value(f),
        )
        disp = np.zeros(CS_NATIVE, dtype=np.uint16)
        disp[1, 1] = 257  # d = 1 -> depth 0.2 * 20 / 1 = 4 m, at output (0, 0) when halving
        disp[3, 5] = 1  # zero disparity: invalid
        disp[1, 3] = 2561  # d = 10 -> 0.4 m, output (0, 1)
        disp[13, :] = 257  # bonnet rows (cut by crop_bottom)
        write_png16(root / disparity_dir / split / city / f"{name}_disparity.png", disp)
    for f in camera_frames:
        path = root / "camera" / split / city / f"{city}_{seq}_{f:06d}_camera.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        cam = CS_CAMERA
        path.write_text(
            json.dumps(
                {
                    "extrinsic": {
                        "baseline": cam["baseline"],
                        "pitch": 0.04,
                        "roll": 0.0,
                        "x": 1.7,
                        "y": 0.1,
                    },
                    "intrinsic": {k: cam[k] for k in ("fx", "fy", "u0", "v0")},
                }
            )
        )
    return root
