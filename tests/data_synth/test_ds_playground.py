"""The pretraining domain ``playground``: not a CUDE task, a camera of its own per sequence, GT-warp
consistent, deterministic, short- and long-range scenes, motion scaled to depth; and the CUDE domains' outputs
unchanged."""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from data_synth import CUDE5, DOMAINS, PRETRAIN, get_domain, load_manifest, load_sequence, render_dataset
from data_synth.consistency import _checked_pixels, relative_pose, signal_bands, warp_check
from data_synth.io import KEYS, save_sequence
from data_synth.raycast import BOX, PID_GROUND, SPHERE
from data_synth.render import (
    DEFAULT_QUALITY,
    SceneTextures,
    build_scene,
    frame_rays,
    render_frame,
    render_sequence,
)
from data_synth.scene_playground import LAYOUTS, RATIO

PG = "playground"
ROOT = Path(__file__).resolve().parents[2]


def test_not_a_cude_task():
    assert PRETRAIN == (PG,) and PG in DOMAINS and PG not in CUDE5
    spec = get_domain(PG)
    assert spec.fx_rel_range == (0.45, 0.75) and spec.eval_max_depth == 80.0
    with pytest.raises(ValueError, match="no single K"):
        spec.K(48, 160)


def test_intrinsics_per_sequence(tiny):
    """fx / W is drawn per sequence within the documented range (square pixels, centred principal point) and
    the file's K is that sequence's camera."""
    spec = get_domain(PG)
    fx = np.array([build_scene(spec, 0, "train", i, 3)[0].fx_rel for i in range(24)])
    lo, hi = spec.fx_rel_range
    assert ((fx >= lo) & (fx <= hi)).all() and fx.std() > 0.05 and fx.max() - fx.min() > 0.15
    Ks = []
    for i in range(3):
        seq = tiny(PG, index=i)
        K = seq["K"]
        H, W = seq["depth"].shape[1:]
        assert lo <= K[0, 0] / W <= hi
        np.testing.assert_allclose(K, spec.K(H, W, K[0, 0] / W))
        assert K[0, 0] == pytest.approx(K[1, 1]) and K[0, 2] == pytest.approx((W - 1) / 2)
        assert K[1, 2] == pytest.approx((H - 1) / 2)
        Ks.append(K[0, 0])
    assert len(set(Ks)) == 3
    np.testing.assert_allclose(spec.K(192, 640, 0.5)[:2, :2], [[320, 0], [0, 320]])


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_gt_warp_reproduces_target(index, tiny):
    """As for the CUDE domains (test_ds_geometry): GT depth + pose + the sequence's own K reproduce frame t
    from t-1 / t+1 up to texture resampling. The geometry error is float32 rounding on planes; spheres and
    cylinders (a large part of some images) add ~1e-4-1e-3 at 24 x 80 because the check interpolates inverse
    depth bilinearly, which is exact on planes only (see test_gt_geometry_is_exact_on_planes)."""
    seq = tiny(PG, index=index)
    for t, s in ((2, 1), (2, 3)):
        r = warp_check(seq, t, s)
        assert r["fraction"] > 0.3, r
        assert r["geometry"] < 2e-3, r
        assert r["warp"] < 0.02, r
        assert r["warp"] < 0.5 * r["identity"], r


def test_gt_geometry_is_exact_on_planes(tiny):
    """On the ground and on boxes the GT 3D points agree across frames to float32 rounding."""
    spec = get_domain(PG)
    for index in (1, 2):
        seq = tiny(PG, index=index)
        scene, _ = build_scene(spec, 0, "test", index, 5)
        H, W = seq["depth"].shape[1:]
        fr = frame_rays(seq["K"], H, W, 1)
        _, depth, pid = render_frame(scene, SceneTextures(scene), 2, fr, DEFAULT_QUALITY)
        np.testing.assert_array_equal(depth, seq["depth"][2])
        planar = (pid == PID_GROUND) | ((pid >= 0) & (scene.prims.kind[np.maximum(pid, 0)] == BOX))
        for s in (1, 3):
            _, _, geo, judged = _checked_pixels(seq, 2, s)
            sel = judged & planar
            assert sel.sum() > 100 and np.median(geo[sel]) < 1e-6, np.median(geo[sel])


def test_determinism(tmp_path):
    a = render_sequence(PG, seed=2, split="train", index=5, size=(16, 48), frames=4)
    b = render_sequence(PG, seed=2, split="train", index=5, size=(16, 48), frames=4)
    assert save_sequence(tmp_path / "a.npz", a) == save_sequence(tmp_path / "b.npz", b)
    c = render_sequence(PG, seed=2, split="train", index=6, size=(16, 48), frames=4)
    assert save_sequence(tmp_path / "c.npz", c) != save_sequence(tmp_path / "a.npz", a)


def _sequences(n=12, frames=12):
    return [
        render_sequence(PG, seed=0, split="train", index=i, size=(24, 80), frames=frames) for i in range(n)
    ]


@pytest.fixture(scope="module")
def pg_train():
    return _sequences()


def test_depth_range_statistics(pg_train):
    """Short- and long-range scenes: per-sequence median depth from < 4 m to > 9 m, surfaces from < 1 m to
    > 40 m, never closer than the camera's clearance allows; sky in some sequences, not in others."""
    meds, near, far, sky = [], [], [], []
    for seq in pg_train:
        d, v = seq["depth"], seq["valid"]
        assert (d > 0.3).all()
        meds.append(np.median(d[v]))
        near.append(np.percentile(d[v], 1))
        far.append(np.percentile(d[v], 99))
        sky.append((d >= 1000).mean())
        assert v.mean() > 0.4
    assert min(meds) < 4.0 and max(meds) > 9.0, meds
    assert min(near) < 1.2 and max(far) > 40.0, (near, far)
    assert min(sky) == 0.0 and max(sky) > 0.1, sky


def test_motion_is_scaled_to_depth(pg_train):
    """Translation per frame / median depth in RATIO (clipping to a layout's speed range widens it a little),
    forward or diagonal motion, gentle rotation, camera height 0.5-2.5 m, some stops with exact zero
    motion."""
    ratios, stops = [], 0
    for seq in pg_train:
        P, d, v = seq["poses"], seq["depth"], seq["valid"]
        assert 0.5 <= -P[0, 1, 3] <= 2.55
        for t in range(len(P) - 1):
            if np.array_equal(P[t], P[t + 1]):  # a stop: exactly the same pose
                stops += 1
                continue
            T = relative_pose(P, t + 1, t)
            step = np.linalg.norm(T[:3, 3])
            ratios.append(step / np.median(d[t][v[t]]))
            assert T[2, 3] > 0.85 * step  # forward or diagonal (within ~30 deg)
            assert np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1))) < 2.0
    ratios = np.array(ratios)
    inside = (ratios > 0.6 * RATIO[0]) & (ratios < 1.6 * RATIO[1])
    assert inside.mean() > 0.85, np.percentile(ratios, [5, 50, 95])
    assert stops >= 3


def test_camera_keeps_clear_of_objects():
    """Every camera centre stays outside every standing object's footprint (by the layout's clearance, less
    the lateral sway) and inside halls and chambers."""
    spec = get_domain(PG)
    for index in range(10):
        scene, _ = build_scene(spec, 0, "train", index, 30)
        layout = LAYOUTS[scene.weather.split("/")[0]]
        c = scene.poses[:, :3, 3]
        P = scene.prims
        for i in np.flatnonzero(~P.moving):
            top, bottom = -(P.centre[i, 1] - P.half[i, 1]), -(P.centre[i, 1] + P.half[i, 1])
            if top - bottom < 0.05 or bottom > -c[:, 1].min() + 0.4 or top <= 0:
                continue  # flat patches, lintels overhead, buried
            if P.kind[i] == BOX:
                a = abs(np.cos(P.yaw[i])) * P.half[i, 0] + abs(np.sin(P.yaw[i])) * P.half[i, 2]
                b = abs(np.sin(P.yaw[i])) * P.half[i, 0] + abs(np.cos(P.yaw[i])) * P.half[i, 2]
            elif P.kind[i] == SPHERE and P.centre[i, 1] > 0:  # sunk: the cap's footprint
                a = b = np.sqrt(max(P.half[i, 0] ** 2 - P.centre[i, 1] ** 2, 0.0))
            else:
                a = b = P.half[i, 0]
            dx = np.maximum(np.abs(c[:, 0] - P.centre[i, 0]) - a, 0)
            dz = np.maximum(np.abs(c[:, 2] - P.centre[i, 2]) - b, 0)
            assert np.hypot(dx, dz).min() > layout.clearance - 0.05, (index, i)
        if scene.room is not None:
            lo, hi = np.array(scene.room.lo), np.array(scene.room.hi)
            assert (c[:, [0, 2]] > lo[[0, 2]] + 0.9).all() and (c[:, [0, 2]] < hi[[0, 2]] - 0.9).all()
            assert (c[:, 1] > lo[1] + 0.5).all()


def test_layouts_and_lights_vary():
    spec = get_domain(PG)
    kinds = [build_scene(spec, 0, "train", i, 3)[0].weather for i in range(40)]
    layouts, lights = {k.split("/")[0] for k in kinds}, {k.split("/")[1] for k in kinds}
    assert layouts == set(LAYOUTS), layouts
    assert len(lights) >= 3, lights


def test_signal_on_ground_and_objects():
    """Per band of 8 rows at 48 x 160 the identity error is well above the GT-warp error (README: >= 2 in
    every band over 8 sequences x 10 frames; two short sequences are noisier)."""
    total: dict = {}
    for index in (1, 2):
        r = signal_bands(render_sequence(PG, seed=0, split="test", index=index, size=(48, 160), frames=5))
        for k, v in r.items():
            total[k] = v if k == "rows" else total.get(k, 0) + v
    bands = np.flatnonzero(total["n"] > 300)
    assert len(bands) >= 4
    assert (total["identity"][bands] / total["warp"][bands] > 1.8).all(), total
    g = np.flatnonzero(total["ground"] > 300)
    assert len(g) >= 2 and (total["ground_identity"][g] / total["ground_warp"][g] > 1.2).all(), total
    assert total["ground_identity"][-2:].sum() / total["ground_warp"][-2:].sum() > 1.8, total  # near ground


def test_dataset_manifest_and_cli(tmp_path):
    """The manifest has no single K for the domain (None, plus the range); each file has its own; cached on a
    second call; the documented CLI command works."""
    m = render_dataset(tmp_path / "d", [PG], size=(16, 48), n_train=2, n_test=1, frames=3, workers=1)
    e = m["domains"][PG]
    assert e["K"] is None and e["fx_rel_range"] == [0.45, 0.75] and e["layout"] == PG
    Ks = [load_sequence(tmp_path / "d" / PG / rel)["K"] for rel in e["files"]]
    assert len({K[0, 0] for K in Ks}) == 3
    assert render_dataset(tmp_path / "d", [PG], size=(16, 48), n_train=2, n_test=1, frames=3, workers=1) == m
    args = ["render", "--domains", PG, "--size", "16x48", "--n-train", "1", "--n-test", "1", "--frames", "3"]
    r = subprocess.run(
        [sys.executable, "-m", "data_synth", *args, "--workers", "1", "--out", str(tmp_path / "cli")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "playground: 2 rendered" in r.stderr and "Warning" not in r.stderr, r.stderr
    assert load_manifest(tmp_path / "cli")["domains"][PG]["K"] is None


# ------------------------------------------------------------------ the CUDE domains' outputs are unchanged

#: sha256 over every array of ``render_sequence(domain, 0, split, index, (24, 80), 5)`` (name, dtype, shape,
#: bytes, in ``io.KEYS`` order), recorded from generator 1.2.0 (the arrays of every domain but nyuv2 are
#: those of 1.1.0, commit a1b8f03, from before the playground domain was added; the version is in ``meta``).
#: Regenerate with ``python tests/data_synth/test_ds_playground.py`` only for a deliberate change of the CUDE
#: domains (and bump GENERATOR_VERSION then).
CUDE_DIGESTS = {
    "vkitti2/test/0": "7f2b9ce5910aed80c54873da6b7324a9fbc901199aa80e059eb887ee057faa04",
    "vkitti2/train/3": "265ac9b56e333303efe794a267e16d9d6caf05bf1418d5c574e1158a890e3923",
    "kitti/test/0": "29ab8035c66945c37557f04b2ce0f918c133e0f1f603f3d5c7c4d760d272f58a",
    "kitti/train/3": "740ef36815abc0673a3a77ecf7b871e61c202762cfd7fa3c2d65a3e3c4acc687",
    "nyuv2/test/0": "c093f34c153e350a3602af4ef97217ed46be39b00a5fcc04b33d2f2c17bfe3f6",
    "nyuv2/train/3": "5eccd32907400d8207e5c94edd51dba6a3bffda7959aa5f04d5a5d732781ccf7",
    "cityscapes/test/0": "5620a7e72d40003d5ab2eeb1b170873336d7977b1bb40b7f051cec6db5584ed3",
    "cityscapes/train/3": "d06d6cb6a32a09af67e98a708fac246f9e09d3e591f99f4e3bd0940dc5a33fd5",
    "ddad/test/0": "a0d8b998eec53fa87eb15f4ce708d6f26d5c708e5b8fb50f1e9be227254ed650",
    "ddad/train/3": "98ce05816a7d367f9144a9d54cb1e3fc5efd72c64ea4ae9887fa2d4f7b03e101",
}
#: Where the digests were recorded: float32 transcendental functions (np.exp, np.sin, ...) and OpenCV's blur
#: may round differently with other NumPy / OpenCV builds or SIMD paths, so elsewhere the test is skipped.
DIGEST_PLATFORM = "numpy 2.4.6, opencv 5.1.0, x86_64, AVX512_SKX"


def _platform() -> str:
    import cv2
    from numpy._core._multiarray_umath import __cpu_features__ as cpu

    simd = "AVX512_SKX" if cpu.get("AVX512_SKX") else ("AVX2" if cpu.get("AVX2") else "baseline")
    return f"numpy {np.__version__}, opencv {cv2.__version__}, {platform.machine()}, {simd}"


def digest(seq: dict) -> str:
    h = hashlib.sha256()
    for k in KEYS:
        a = np.ascontiguousarray(seq[k])
        h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _cude_render(key: str, tiny) -> dict:
    domain, split, index = key.split("/")
    return tiny(domain, index=int(index), split=split)


@pytest.mark.parametrize("key", list(CUDE_DIGESTS))
def test_cude_outputs_unchanged(key, tiny):
    if _platform() != DIGEST_PLATFORM:
        pytest.skip(f"digests recorded with {DIGEST_PLATFORM}, this is {_platform()}")
    assert digest(_cude_render(key, tiny)) == CUDE_DIGESTS[key], (
        f"{key}: the CUDE domains' output changed (it must stay byte-identical unless GENERATOR_VERSION is "
        f"bumped on purpose)"
    )


if __name__ == "__main__":  # print the digests of this checkout

    def _render(domain, index, split):
        return render_sequence(domain, seed=0, split=split, index=index, size=(24, 80), frames=5)

    print(json.dumps({k: digest(_cude_render(k, _render)) for k in CUDE_DIGESTS}, indent=1))
    print(_platform())
