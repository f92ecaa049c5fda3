"""benchmarks/camera_motion.py: hand-derived relative motion and summaries, and the tool on rendered smoke
data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from bench_loader import load_benchmark
from scipy.spatial.transform import Rotation

from minidepthcl.errors import DataError

cm = load_benchmark("camera_motion")


def _trajectory(rel: np.ndarray, frames: int, start: np.ndarray) -> np.ndarray:
    """Camera-to-world poses that move by the same ``rel`` (in the current camera's frame) every frame."""
    poses = [start]
    for _ in range(frames - 1):
        poses.append(poses[-1] @ rel)
    return np.stack(poses)


def test_frame_motion_recovers_a_constant_motion_in_the_camera_frame():
    rel = np.eye(4)
    rel[:3, :3] = Rotation.from_rotvec(np.radians([0.5, 1.0, -0.25])).as_matrix()
    rel[:3, 3] = [0.1, 0.0, 1.0]
    start = np.eye(4)
    start[:3, :3] = Rotation.from_euler("y", 70, degrees=True).as_matrix()  # a world frame of its own
    start[:3, 3] = [5.0, -1.0, 3.0]
    rot, trans = cm.frame_motion(_trajectory(rel, 5, start))
    assert rot.shape == trans.shape == (4, 3)
    np.testing.assert_allclose(rot, np.tile([0.5, 1.0, -0.25], (4, 1)), atol=1e-12)
    np.testing.assert_allclose(trans, np.tile([0.1, 0.0, 1.0], (4, 1)), atol=1e-12)


def test_motion_summary_by_hand():
    rot = np.array([[1.0, -2.0, 0.0], [-3.0, 4.0, 1.0]])
    trans = np.array([[0.0, 0.1, 1.0], [0.2, -0.1, 3.0]])
    s = cm.motion_summary(rot, trans, fx=np.array([100.0, 100.0]), fy=np.array([50.0, 50.0]))
    assert s["pairs"] == 2
    assert s["pitch_deg_median"] == 2.0 and s["yaw_deg_median"] == 3.0 and s["roll_deg_median"] == 0.5
    assert s["pitch_deg_p90"] == pytest.approx(2.8)  # linear interpolation between 1 and 3
    assert (s["tx_m_median"], s["ty_m_median"], s["tz_m_median"]) == pytest.approx((0.1, 0.1, 2.0))
    # f theta: pitch 1 and 3 deg with fy 50 -> median 50 * radians(2); yaw 2 and 4 deg with fx 100
    assert s["pitch_px_median"] == pytest.approx(50 * np.pi / 90)
    assert s["yaw_px_median"] == pytest.approx(100 * np.pi / 60)


def test_frame_motion_rejects_bad_poses():
    with pytest.raises(DataError, match="poses: expected"):
        cm.frame_motion(np.eye(4)[None])
    with pytest.raises(DataError, match="poses: expected"):
        cm.frame_motion(np.zeros((3, 3, 3)))


def test_the_tool_on_rendered_smoke_data(tmp_path, smoke_data, monkeypatch, capsys, expect_clean_errors):
    monkeypatch.setenv("MINIDEPTHCL_DATA", str(smoke_data))
    out = tmp_path / "out"
    assert cm.main(["--preset", "smoke", "--tasks", "vkitti2", "--out", str(out)]) == 0
    report = json.loads((out / "camera_motion.json").read_text())
    s = report["domains"]["vkitti2"]
    assert s["pairs"] == 5  # smoke: 1 test sequence of 6 frames
    assert s["tz_m_median"] > 0.1 and np.isfinite(s["yaw_px_median"])
    assert (
        "| vkitti2 | 5 |" in (out / "camera_motion.md").read_text()
        and "| vkitti2 | 5 |" in capsys.readouterr().out
    )
    # a dataset of vkitti2 alone: the smoke root's manifest without its other domains
    root = Path(report["root"])
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["domains"] = {"vkitti2": manifest["domains"]["vkitti2"]}
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "manifest.json").write_text(json.dumps(manifest))
    (alone / "vkitti2").symlink_to(root / "vkitti2")
    expect_clean_errors(
        cm.main,
        [
            (["--preset", "smoke", "--tasks", "vkitti2,atlantis"], "unknown domain 'atlantis'"),
            (["--data-root", str(alone), "--tasks", "nyuv2"], "lists no domain 'nyuv2'"),
            (["--data-root", str(tmp_path / "none")], "no manifest"),
            (["--preset", "nope"], "unknown preset 'nope'"),
        ],
    )
