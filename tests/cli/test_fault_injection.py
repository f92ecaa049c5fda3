"""Fault injection through ``minidepthcl`` (issue 24): corrupt, truncate, stray, race, fill the disk.

Every case asserts what a user relies on: a non-zero exit, one line naming the file or key, no traceback, and
nothing previously written lost. The commands run in process (``cli.main`` is the console script; an escaping
exception would fail the test), one case through the console. One smoke run, trained once by ``reproduce``,
is copied for every case that needs a finished run.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from minidepthcl import cli
from minidepthcl.config import build_config

SMOKE = ["--preset", "smoke", "--tasks", "vkitti2", "--quiet", "--threads", "1"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """``(reproduce_dir, data_root)``: ``reproduce`` of NCT on one smoke task, and the data it rendered."""
    base = tmp_path_factory.mktemp("faults")
    old = os.environ.get("MINIDEPTHCL_DATA")
    os.environ["MINIDEPTHCL_DATA"] = str(base / "cache")
    try:
        assert cli.main(["reproduce", *SMOKE, "--methods", "nct", "--out", str(base / "repro")]) == 0
        root = cli.data_root(build_config("smoke", "nct", sets=['data.tasks="vkitti2"']))
        yield base / "repro", root
    finally:
        if old is None:
            os.environ.pop("MINIDEPTHCL_DATA", None)
        else:
            os.environ["MINIDEPTHCL_DATA"] = old


@pytest.fixture
def run_dir(trained, tmp_path):
    """A copy of the finished run."""
    return Path(shutil.copytree(trained[0] / "nct-seed0", tmp_path / "run"))


@pytest.fixture
def data_copy(trained, tmp_path):
    """A copy of the rendered data root, free to damage."""
    return Path(shutil.copytree(trained[1], tmp_path / "data"))


def fails(capsys, argv: list[str], *needles: str) -> str:
    """``main(argv)`` exits 2 with one stderr line (no traceback) that contains every needle."""
    code = cli.main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err and lines[0].startswith("minidepthcl "), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and p.name != ".lock"}


def member_data(path: Path, name: str) -> tuple[int, int]:
    """``(offset, size)`` of a stored (uncompressed) member's bytes inside a zip file."""
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(name)
    with open(path, "rb") as f:
        f.seek(info.header_offset)
        header = f.read(30)
    n_name, n_extra = struct.unpack("<HH", header[26:30])
    return info.header_offset + 30 + n_name + n_extra, info.file_size


def flip(path: Path, offset: int, mask: int = 0x01) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


def train(run: Path, *extra: str) -> list[str]:
    return ["train", *SMOKE, "--method", "nct", "--out", str(run), *extra]


# ----------------------------------------------------------------------------------------------- corrupt
def test_a_flipped_bit_in_a_stored_tensor_is_refused_naming_the_member(run_dir, capsys):
    ckpt = run_dir / "checkpoint.pt"
    with zipfile.ZipFile(ckpt) as archive:
        tensor = max((i for i in archive.infolist() if "/data/" in i.filename), key=lambda i: i.file_size)
    offset, size = member_data(ckpt, tensor.filename)
    flip(ckpt, offset + size // 2, 0x10)  # a bit of one float in the middle of the largest tensor
    before = snapshot(run_dir)
    fails(capsys, train(run_dir, "--resume"), str(ckpt), "corrupt", tensor.filename, "CRC-32")
    assert snapshot(run_dir) == before


def test_a_flipped_bit_in_the_saved_config_is_corrupt_not_a_different_configuration(run_dir, capsys):
    ckpt = run_dir / "checkpoint.pt"
    at = ckpt.read_bytes().index(b"weight_decay")  # the config's text, pickled in data.pkl
    flip(ckpt, at, 0x20)  # "weight_decay" -> "Weight_decay"
    line = fails(capsys, train(run_dir, "--resume"), str(ckpt), "corrupt", "data.pkl")
    assert "different configuration" not in line


def test_a_truncated_checkpoint_is_refused(run_dir, capsys):
    ckpt = run_dir / "checkpoint.pt"
    ckpt.write_bytes(ckpt.read_bytes()[: ckpt.stat().st_size // 2])
    before = snapshot(run_dir)
    fails(capsys, train(run_dir, "--resume"), str(ckpt), "corrupt or truncated")
    assert snapshot(run_dir) == before


def test_resume_with_a_changed_setting_names_the_key(run_dir, capsys):
    before = snapshot(run_dir)
    fails(capsys, train(run_dir, "--resume", "--set", "train.lr=5e-3"), "train.lr is 0.0001 there, 0.005 now")
    assert snapshot(run_dir) == before


# ------------------------------------------------------------------------------------------- reproduce
def test_reproduce_refuses_a_finished_run_of_another_configuration(trained, capsys):
    out = trained[0]
    before = snapshot(out / "nct-seed0")
    argv = ["reproduce", *SMOKE, "--methods", "nct", "--out", str(out)]
    fails(capsys, [*argv, "--set", "train.lr=5e-3"], str(out / "nct-seed0"), "train.lr", "--overwrite")
    assert snapshot(out / "nct-seed0") == before
    assert cli.main(argv) == 0  # the same command reuses it
    assert "0 runs trained" in capsys.readouterr().err


@pytest.mark.slow  # trains once more (~10 s)
def test_reproduce_overwrite_retrains_a_changed_run(trained, tmp_path, capsys):
    out = Path(shutil.copytree(trained[0], tmp_path / "repro"))
    argv = ["reproduce", *SMOKE, "--methods", "nct", "--out", str(out), "--set", "train.lr=5e-3"]
    assert cli.main([*argv, "--overwrite"]) == 0
    assert "1 runs trained" in capsys.readouterr().err
    assert json.loads((out / "nct-seed0" / "results.json").read_text())["config"]["train"]["lr"] == 5e-3


# ------------------------------------------------------------------------------------------------ strays
def test_a_stray_sequence_file_changes_nothing_and_verify_reports_it(data_copy, capsys):
    from data_synth.cli import main as data_synth_main
    from minidepthcl.data.synthetic import sequence_files

    train_dir = data_copy / "vkitti2" / "train"
    listed = sequence_files(data_copy, "vkitti2", "train")
    assert [p.name for p in listed] == ["seq_0000.npz", "seq_0001.npz"]
    shutil.copy(train_dir / "seq_0000.npz", train_dir / "seq_0000_backup.npz")
    assert sequence_files(data_copy, "vkitti2", "train") == listed  # the glob took seq_0000 twice
    assert data_synth_main(["verify", "--root", str(data_copy)]) == 1
    captured = capsys.readouterr()
    assert "seq_0000_backup.npz: not listed in the manifest" in captured.err and "1 problem" in captured.out


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda m: {**m, "domains": list(m["domains"])}, "'domains' must be an object"),
        (lambda m: {**m, "domains": {"vkitti2": {"files": []}}}, "domains.vkitti2.files must be"),
        (
            lambda m: {**m, "domains": {"vkitti2": {"files": {"../../etc/passwd": {"sha256": "0"}}}}},
            "'../../etc/passwd'",
        ),
    ],
)
def test_a_structurally_wrong_manifest_is_named(data_copy, capsys, tmp_path, damage, needle):
    from data_synth.cli import main as data_synth_main

    manifest = data_copy / "manifest.json"
    manifest.write_text(json.dumps(damage(json.loads(manifest.read_text()))))
    fails(capsys, [*train(tmp_path / "out"), "--data-root", str(data_copy)], str(manifest), needle)
    assert not (tmp_path / "out").exists()
    assert data_synth_main(["verify", "--root", str(data_copy)]) == 2
    err = capsys.readouterr().err
    assert "malformed manifest" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "edit, needle",
    [
        (lambda s: s["K"].__setitem__((0, 0), 0.0), "focal lengths fx, fy must be > 0"),
        (lambda s: s["K"].__setitem__((1, 1), -50.0), "focal lengths fx, fy must be > 0"),
        (lambda s: s["poses"].__setitem__(slice(None), 0.0), "poses: expected homogeneous rigid"),
    ],
)
def test_a_data_file_with_bad_intrinsics_or_poses_is_named(data_copy, capsys, tmp_path, edit, needle):
    from data_synth.io import load_sequence, save_sequence

    path = data_copy / "vkitti2" / "train" / "seq_0001.npz"
    seq = load_sequence(path)
    edit(seq)
    sha = save_sequence(path, seq)  # a well-formed file, listed with its new hash: only its values are bad
    manifest = json.loads((data_copy / "manifest.json").read_text())
    manifest["domains"]["vkitti2"]["files"]["train/seq_0001.npz"]["sha256"] = sha
    (data_copy / "manifest.json").write_text(json.dumps(manifest))
    fails(capsys, [*train(tmp_path / "out"), "--data-root", str(data_copy)], str(path), needle)
    assert not (tmp_path / "out").exists()  # a run that failed before writing anything leaves no folder


def test_a_failed_run_keeps_a_folder_it_did_not_create(data_copy, capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (data_copy / "manifest.json").write_text("{not json")
    fails(capsys, [*train(out), "--data-root", str(data_copy)], "manifest.json")
    assert out.is_dir()  # the user's folder stays (with the lock file)


# ------------------------------------------------------------------------------------------------- races
# Another process holding the run directory's lock the way io.run_lock takes it (flock on <dir>/.lock, its pid
# inside), without importing torch: a quick start.
HOLD = """import fcntl, os, sys, time
fd = os.open(os.path.join(sys.argv[1], ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
os.write(fd, f"pid {os.getpid()}\\n".encode())
print("held", flush=True)
time.sleep(60)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="the holder process uses fcntl")
def test_a_second_writer_of_a_run_directory_fails_and_a_dead_ones_lock_is_taken_over(run_dir, capsys):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        before = snapshot(run_dir)
        fails(capsys, train(run_dir, "--resume"), str(run_dir), "in use by another", f"pid {holder.pid}")
    finally:
        holder.kill()  # SIGKILL: the lock file stays behind, with the dead pid in it
        holder.wait()
    assert snapshot(run_dir) == before and (run_dir / ".lock").is_file()
    assert cli.main(train(run_dir, "--resume")) == 0  # the stale lock does not block; the run is finished
    capsys.readouterr()


@pytest.mark.slow  # two real trainings (~20 s)
def test_two_trainings_on_one_out_directory(trained, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "minidepthcl", *train(out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    first = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / ".lock").exists() and time.time() < deadline:
        time.sleep(0.05)
    second = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert first.wait(timeout=300) == 0
    assert second.returncode == 2 and "Traceback" not in second.stderr
    assert "in use by another" in second.stderr or "already holds a run" in second.stderr
    assert json.loads((out / "results.json").read_text())["method"] == "nct"


# ------------------------------------------------------------------------------------------- disk full
def _small_tmpfs(path: Path) -> bool:
    """Mount a 1 MiB tmpfs at ``path`` (root on Linux only); False where the machine does not allow it."""
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    path.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(path)], capture_output=True)
    return proc.returncode == 0


def test_a_full_disk_is_named_and_leaves_no_temporary_file(trained, tmp_path, capsys):
    disk = tmp_path / "disk"
    if not _small_tmpfs(disk):
        pytest.skip("cannot mount a tmpfs here (test_a_failing_write_keeps_the_previous_file patches one)")
    try:
        out = disk / "run"
        fails(capsys, train(out), f"cannot write {out / 'checkpoint.pt'}", "No space left on device")
        assert not out.exists()  # no half-written file, no .tmp, no empty run folder
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_a_failing_write_keeps_the_previous_file_and_removes_its_temporary(run_dir, capsys, monkeypatch):
    import minidepthcl.io as mio

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(mio.os, "fsync", full)  # every atomic write now fails as on a full disk
    before = snapshot(run_dir)
    fails(capsys, train(run_dir, "--resume"), f"cannot write {run_dir / 'results.json'}", "[ENOSPC]", "kept")
    assert snapshot(run_dir) == before  # results.json and the rest as they were, no temporary file


def test_stale_temporaries_of_a_killed_writer_are_removed_by_the_next_run(run_dir, capsys):
    stale = run_dir / ".checkpoint.pt.k9x_2abc.tmp"
    stale.write_bytes(b"half a checkpoint")
    keep = run_dir / "notes.tmp"  # not one of ours
    keep.write_text("mine")
    assert cli.main(train(run_dir, "--resume")) == 0
    capsys.readouterr()
    assert not stale.exists() and keep.read_text() == "mine"


# --------------------------------------------------------------------------------------- named failures
def test_out_naming_an_existing_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("precious")
    fails(capsys, train(f), str(f), "is a file")
    fails(capsys, ["reproduce", *SMOKE, "--methods", "nct", "--out", str(f)], str(f), "is a file")
    assert f.read_text() == "precious"


def test_render_data_root_naming_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("precious")
    fails(capsys, ["render", "--preset", "smoke", "--data-root", str(f)], str(f), "is a file")
    assert f.read_text() == "precious"


def test_render_failures_of_data_synth_are_named(tmp_path, capsys):
    """data_synth's own failures (a size it cannot render, an unwritable root) become the one-line error."""
    fails(capsys, ["render", "--preset", "smoke", "--set", "model.image_height=56"], "multiples of 16")
    f = tmp_path / "file"
    f.write_text("precious")
    below = f / "sub"  # a directory inside a file
    fails(capsys, ["render", "--preset", "smoke", "--data-root", str(below)], str(below), "not writable")
    assert f.read_text() == "precious"


def test_an_absurd_learning_rate_is_refused_by_the_config(tmp_path, capsys):
    fails(capsys, train(tmp_path / "out", "--set", "train.lr=1e30"), "train.lr: expected a number in (0, 1]")
    assert not (tmp_path / "out").exists()


def test_divergence_is_named_with_the_step_and_the_knob(trained, tmp_path, capsys, monkeypatch):
    import torch

    from minidepthcl.continual import oracle

    original = oracle.compute_losses  # the method's objective, as objective_for hands it to the trainer

    def diverging(*args, **kwargs):
        losses = original(*args, **kwargs)
        return {**losses, "total": losses["total"] * torch.tensor(float("nan"))}

    monkeypatch.setattr(oracle, "compute_losses", diverging)
    fails(capsys, train(tmp_path / "out"), "training diverged", "step 0", "train.lr")


def test_a_bug_keeps_its_traceback(tmp_path, monkeypatch):
    def bug(*args, **kwargs):
        raise ValueError("a programming error, not the user's")

    monkeypatch.setattr(cli, "ensure_data", bug)
    with pytest.raises(ValueError, match="programming error"):
        cli.main(train(tmp_path / "out"))


@pytest.mark.slow  # a fresh interpreter importing torch: 5 s on an idle machine, much more on a busy one
def test_through_the_console_a_corrupt_checkpoint_is_one_line_and_exit_2(run_dir):
    ckpt = run_dir / "checkpoint.pt"
    offset, _ = member_data(ckpt, "archive/data.pkl")
    flip(ckpt, offset + 40)
    proc = subprocess.run(
        [sys.executable, "-m", "minidepthcl", *train(run_dir, "--resume")],
        capture_output=True,
        text=True,
        timeout=120,
        env=os.environ,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert str(ckpt) in proc.stderr and "CRC-32" in proc.stderr


def test_the_loader_itself_refuses_a_zero_focal_length(data_copy):
    """The loader's own check (not only the CLI's): a DataError naming the file."""
    from data_synth.io import load_sequence
    from minidepthcl.data.synthetic import read_sequence
    from minidepthcl.errors import DataError

    path = data_copy / "vkitti2" / "test" / "seq_0000.npz"
    seq = load_sequence(path)
    seq["K"][0, 0] = 0.0  # fx = 0: the old loader checked only that K is finite
    np.savez(data_copy / "bad.npz", **seq)
    with pytest.raises(DataError, match=r"bad\.npz.*focal lengths"):
        read_sequence(data_copy / "bad.npz")


def test_asking_for_more_sequences_than_the_manifest_lists_is_refused(data_copy):
    """Before, ``[:max_sequences]`` of the files found trained on fewer sequences without a word."""
    from minidepthcl.data.synthetic import load_synthetic_task
    from minidepthcl.errors import DataError

    with pytest.raises(DataError, match=r"lists 2 train sequences of vkitti2, 5 are asked for"):
        load_synthetic_task(data_copy, "vkitti2", "train", max_sequences=5)


def test_a_corrupt_results_file_is_named_by_report_and_reproduce(tmp_path, capsys):
    run = tmp_path / "runs" / "nct-seed0"
    run.mkdir(parents=True)
    (run / "results.json").write_text('{"format": ')
    fails(capsys, ["report", str(run)], f"results: cannot read {run / 'results.json'}", "rerun the run")
    out = ["reproduce", *SMOKE, "--methods", "nct", "--out", str(tmp_path / "runs")]
    fails(capsys, out, f"results: cannot read {run / 'results.json'}")
