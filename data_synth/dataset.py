"""Render whole datasets: ``<root>/<domain>/<split>/seq_NNNN.npz`` plus ``<root>/manifest.json``.

The manifest (one per dataset root) records, per domain: the render parameters (seed, size, frames, quality,
generator version), the camera and evaluation range, the counts and, per file, its sha256 and weather. A
sequence is re-used when its file exists, its manifest entry was made with the same parameters and the hash
matches, so a second call renders nothing and a corrupted file is detected and re-rendered. Sequence i of a
split depends only on (domain, seed, split, i, size, frames, quality): results are identical for any worker
count or call order.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

from data_synth.domains import CUDE4, check_size, get_domain
from data_synth.io import (
    FORMAT,
    DataSynthError,
    DataSynthWriteError,
    load_manifest,
    save_sequence,
    sha256_file,
    write_manifest,
)
from data_synth.raycast import SKY_DEPTH
from data_synth.render import GENERATOR_VERSION, SPLITS, Quality, render_sequence

#: Defaults of the ``tiny`` preset: 4 domains x (12 + 4) sequences x 30 frames at 48 x 160.
TINY = {"size": (48, 160), "n_train": 12, "n_test": 4, "frames": 30}
_SEQ = re.compile(r"^seq_(\d{4,})\.npz$")


def default_quality(size: tuple[int, int]) -> Quality:
    """:class:`Quality` defaults at every size (see its docstring for the measurement behind k = 1)."""
    return Quality()


def _positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DataSynthError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return value


def _check_writable(root: Path) -> None:
    try:
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=root):
            pass
    except OSError as e:
        raise DataSynthWriteError(f"{root}: output directory is not writable ({e.strerror or e})") from None


def _render_job(job: tuple) -> tuple[str, str, str, int, str, float]:
    root, domain, seed, split, index, size, frames, quality = job
    t0 = time.perf_counter()
    seq = render_sequence(domain, seed, split, index, size, frames, quality)
    rel = f"{split}/seq_{index:04d}.npz"
    path = Path(root) / domain / rel
    sha = save_sequence(path, seq)
    weather = json.loads(str(seq["meta"]))["weather"]
    return domain, rel, sha, path.stat().st_size, weather, time.perf_counter() - t0


def render_dataset(
    root: str | Path,
    domains: list[str] | tuple[str, ...] = CUDE4,
    size: tuple[int, int] = TINY["size"],
    seed: int = 0,
    n_train: int = TINY["n_train"],
    n_test: int = TINY["n_test"],
    frames: int = TINY["frames"],
    workers: int | None = None,
    quality: Quality | None = None,
    verbose: bool = False,
    n_val: int = 0,
) -> dict:
    """Render (or re-use) ``n_train`` + ``n_test`` (+ ``n_val``) sequences of ``frames`` frames per domain;
    return the manifest.

    Args:
        root: dataset root; created if needed.
        domains: names from :data:`data_synth.domains.DOMAINS` (default CUDE-4).
        size: ``(H, W)``, positive multiples of 16.
        seed: dataset seed.
        n_train, n_test, frames: counts (>= 1; frames >= 3 so that every split has a triplet).
        n_val: validation sequences (>= 0): scenes of their own seed stream (``render.seed_sequence`` takes
            the split name), disjoint from train and test, which are the same files with or without them.
        workers: processes (default ``min(2, cpu_count)``); the output does not depend on it.
        quality: renderer quality (default :func:`default_quality`).
        verbose: print one line per domain to stderr.
    """
    domains = list(domains) if not isinstance(domains, str) else [domains]
    if not domains:
        raise DataSynthError("domains: expected at least one domain")
    for d in domains:
        get_domain(d)
    size = check_size(size)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise DataSynthError(f"seed: expected an integer >= 0, got {seed!r}")
    _positive_int("n_train", n_train)
    _positive_int("n_test", n_test)
    _positive_int("frames", frames, 3)
    _positive_int("n_val", n_val, 0)
    workers = min(2, os.cpu_count() or 1) if workers is None else _positive_int("workers", workers)
    quality = default_quality(size) if quality is None else quality
    root = Path(root)
    _check_writable(root)

    try:
        manifest = load_manifest(root)
    except DataSynthError:
        manifest = {"format": FORMAT, "domains": {}}
    params = {
        "seed": seed,
        "size": list(size),
        "frames": frames,
        "supersample": quality.supersample,
        "footprint": quality.footprint,
        "generator_version": GENERATOR_VERSION,
    }
    jobs, entries = [], {}
    for d in domains:
        old = manifest["domains"].get(d, {})
        reuse = old.get("params") == params
        files = {}
        for split, count in zip(SPLITS, (n_train, n_test, n_val)):
            for i in range(count):
                rel = f"{split}/seq_{i:04d}.npz"
                path = root / d / rel
                info = old.get("files", {}).get(rel) if reuse else None
                if info and path.is_file() and sha256_file(path) == info["sha256"]:
                    files[rel] = info
                else:
                    jobs.append((str(root), d, seed, split, i, size, frames, quality))
            _remove_stale(root / d / split, count)
        spec = get_domain(d)
        entries[d] = {
            "domain": d,
            "params": params,
            "n_train": n_train,
            "n_test": n_test,
            "n_val": n_val,
            "layout": spec.layout,
            "K": None if spec.fx_rel_range else spec.K(*size).tolist(),  # None: per sequence (its file)
            "eval_min_depth": spec.eval_min_depth,
            "eval_max_depth": spec.eval_max_depth,
            "sky_depth": SKY_DEPTH,
            "summary": spec.summary,
            "files": files,
        }
        if spec.fx_rel_range:
            entries[d]["fx_rel_range"] = list(spec.fx_rel_range)
    t0 = time.perf_counter()
    try:
        if workers == 1 or len(jobs) <= 1:
            results = map(_render_job, jobs)
            _collect(results, entries)
        else:
            _collect(_render_parallel(jobs, min(workers, len(jobs))), entries)
    finally:
        for d, e in entries.items():
            e["files"] = dict(sorted(e["files"].items()))
            manifest["domains"][d] = e
        manifest["generator_version"] = GENERATOR_VERSION
        write_manifest(root, manifest)
    if verbose:
        rendered = {d: sum(j[1] == d for j in jobs) for d in domains}
        for d in domains:
            print(
                f"data_synth: {d}: {rendered[d]} rendered, {n_train + n_test + n_val - rendered[d]} cached",
                file=sys.stderr,
            )
        print(
            f"data_synth: {len(jobs)} sequences in {time.perf_counter() - t0:.1f} s -> {root}",
            file=sys.stderr,
        )
    return manifest


def _render_parallel(jobs: list[tuple], workers: int):
    """Yield the results of ``jobs`` rendered by ``workers`` processes, keeping each process on one domain.

    Each process builds the texture atlas of every domain it renders (``render.domain_atlas``, ~10 % of the
    tiny preset's time), so a plain ``pool.map`` over the domain-major job list, which hands every domain to
    every process, builds ``workers x domains`` atlases. Here exactly ``workers`` jobs are in flight: the
    process that just finished a job is the idle one, so the next job comes from the domain it was on (when
    that one is done: the domain with the most jobs left, preferably one no other process is on). Only the
    speed depends on this assignment, never the output.
    """
    left: dict[str, list[tuple]] = {}
    for job in jobs:
        left.setdefault(job[1], []).append(job)
    domain_of = {}  # running future -> its job's domain

    def submit(pool: ProcessPoolExecutor, domain: str | None) -> None:
        if domain not in left:
            busy = set(domain_of.values())
            domain = max(left, key=lambda d: (d not in busy, len(left[d])))
        domain_of[pool.submit(_render_job, left[domain].pop(0))] = domain
        if not left[domain]:
            del left[domain]

    with ProcessPoolExecutor(max_workers=workers) as pool:
        for _ in range(workers):
            submit(pool, None)
        while domain_of:
            done, _ = wait(domain_of, return_when=FIRST_COMPLETED)
            for future in done:
                domain = domain_of.pop(future)
                if left:
                    submit(pool, domain)
                yield future.result()


def _collect(results, entries: dict) -> None:
    for domain, rel, sha, nbytes, weather, _ in results:
        entries[domain]["files"][rel] = {"sha256": sha, "bytes": nbytes, "weather": weather}


def _remove_stale(split_dir: Path, count: int) -> None:
    """Delete ``seq_NNNN.npz`` files beyond the requested count (left over from a larger earlier render)."""
    if not split_dir.is_dir():
        return
    for f in split_dir.iterdir():
        m = _SEQ.match(f.name)
        if m and int(m.group(1)) >= count:
            f.unlink()
