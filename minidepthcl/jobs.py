"""``minidepthcl reproduce``'s runs on a few processes: shared first tasks, longest run first.

Two levers, neither of which changes a number:

* a run whose first task is trained exactly as another's (``shares_first_task`` in ``continual.trainer``:
  MonoDepthCL and ER, because the STC waits for the second task) starts at its second task from the other
  run's end-of-first-task checkpoint instead of training that task again;
* whenever a process is free it takes the longest run that can start (longest-processing-time first), so the
  MonoDepthCL run, the longest, is not left for last.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from minidepthcl.config import RunConfig, to_dict
from minidepthcl.continual.trainer import CHECKPOINT, shares_first_task

#: The end-of-first-task checkpoint a donor run keeps in its directory.
FIRST_TASK = "first-task.pt"


@dataclass
class Job:
    """One training run of a reproduce call.

    Attributes:
        cfg: its configuration.
        out: its run directory.
        root: the synthetic dataset's directory (None for real data).
        quiet: no progress bars or log lines.
        donor: the run directory whose first-task checkpoint this run starts from, or None.
        keep_first_task: write ``out/first-task.pt`` (another job's donor).
    """

    cfg: RunConfig
    out: Path
    root: str | None = None
    quiet: bool = True
    donor: Path | None = None
    keep_first_task: bool = False

    @property
    def start_from(self) -> Path | None:
        """The checkpoint to start from: the donor's first task, unless this run has a checkpoint."""
        if self.donor is None or (self.out / CHECKPOINT).exists():
            return None
        return self.donor / FIRST_TASK

    @property
    def cost(self) -> float:
        """Relative training time: samples per step (times 1.25 with the STC) over the tasks it trains."""
        m, t = self.cfg.method, self.cfg.train
        rows = t.batch_size + (t.memory_batch_size if m.replay else 0)
        n_tasks = len(self.cfg.data.tasks)
        tasks = n_tasks - (1 if self.donor is not None else 0)
        return tasks * rows * (1.25 if m.beta > 0 else 1.0)


def share_first_tasks(jobs: list[Job]) -> None:
    """Give every job whose first task an earlier job of the list trains identically that job as donor.

    Only runs of more than one task that would train (not finished, no checkpoint of their own) take a donor.
    """
    for i, job in enumerate(jobs):
        if len(job.cfg.data.tasks) < 2 or job.cfg.method.joint or (job.out / CHECKPOINT).exists():
            continue
        for other in jobs[:i]:
            if other.donor is None and shares_first_task(to_dict(other.cfg), to_dict(job.cfg)):
                job.donor, other.keep_first_task = other.out, True
                break


@contextmanager
def _environment(variables: dict[str, str]) -> Iterator[None]:
    """Set environment variables for the processes started meanwhile; restore the old values after."""
    old = {k: os.environ.get(k) for k in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def worker_environment(threads: int) -> dict[str, str]:
    """What a worker process must find in its environment to run ``threads`` threads (unless the user set it).

    OpenMP sizes its thread pool when torch is imported; ``torch.set_num_threads`` later does not stop the
    spare threads from taking turns on the other workers' cores. Measured with two ``tiny`` ER training loops
    on 2 cores: 605-627 ms per step each without ``OMP_NUM_THREADS=1``, 525-545 ms with it; the numbers
    computed are the same.
    """
    return {k: os.environ.get(k, str(threads)) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}


def run_jobs(
    jobs: list[Job],
    workers: int,
    run_one: Callable[[Job], str],
    log: Callable[[str], None],
    poll_s: float = 2.0,
    worker_env: dict[str, str] | None = None,
) -> None:
    """Run ``jobs`` on ``workers`` processes (in this process when 1), longest startable job first.

    A job with a donor can start once the donor's ``first-task.pt`` exists; if the donor is done (or was never
    part of this call) without one, it trains its first task itself. A failed job raises here, after the
    running ones have finished. ``first-task.pt`` files are deleted once every job has finished. The worker
    processes start with ``worker_env`` added to this process's environment.
    """
    with _environment((worker_env or {}) if workers > 1 else {}):
        _run_jobs(jobs, workers, run_one, log, poll_s)
    for job in jobs:
        if job.keep_first_task:
            (job.out / FIRST_TASK).unlink(missing_ok=True)


def _run_jobs(
    jobs: list[Job], workers: int, run_one: Callable[[Job], str], log: Callable[[str], None], poll_s: float
) -> None:
    pending, running = list(jobs), {}
    active = {job.out for job in jobs}

    def startable(job: Job) -> bool:
        if job.donor is None:
            return True
        if (job.donor / FIRST_TASK).exists():
            return True
        if job.donor not in active:  # the donor finished (or was not run) without one: train task 1 too
            job.donor = None
            return True
        return False

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) if workers > 1 else None
    try:
        while pending or running:
            while len(running) < workers:
                ready = [job for job in pending if startable(job)]  # anew: a finished job frees others
                if not ready:
                    break
                job = max(ready, key=lambda j: j.cost)  # max keeps the first of equals: the list order
                pending.remove(job)
                log(f"running {job.out}" + (f" (first task from {job.donor})" if job.donor else ""))
                if pool is None:
                    _finish(job, run_one(job), active, log)
                else:
                    running[pool.submit(run_one, job)] = job
            if not running:
                if pending and not any(startable(job) for job in pending):  # a donor that never runs
                    raise RuntimeError(f"jobs: none of {[str(j.out) for j in pending]} can start")
                continue
            done, _ = wait(list(running), timeout=poll_s, return_when=FIRST_COMPLETED)
            for future in done:
                job = running.pop(future)
                _finish(job, future.result(), active, log)  # result() re-raises the worker's exception
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _finish(job: Job, done: str, active: set[Path], log: Callable[[str], None]) -> None:
    active.discard(job.out)
    log(f"finished {done}")
