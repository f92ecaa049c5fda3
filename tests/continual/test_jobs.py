"""reproduce's job runner: longest startable run first, shared first tasks, donors before dependants."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from minidepthcl.config import build_config
from minidepthcl.jobs import FIRST_TASK, Job, run_jobs, share_first_tasks

TASKS = ['data.tasks=["vkitti2","nyuv2","kitti"]']


def _jobs(tmp_path: Path, *methods: str) -> list[Job]:
    return [Job(build_config("smoke", m, sets=TASKS), tmp_path / m) for m in methods]


def test_monodepthcl_takes_er_as_donor_and_nothing_else_shares(tmp_path):
    jobs = _jobs(tmp_path, "joint", "nct", "er", "monodepthcl", "monodepthcl-nowarmup-nocrop")
    share_first_tasks(jobs)
    donors = {job.out.name: job.donor and job.donor.name for job in jobs}
    assert donors == {
        "joint": None,
        "nct": None,
        "er": None,
        "monodepthcl": "er",
        "monodepthcl-nowarmup-nocrop": None,
    }
    assert [job.keep_first_task for job in jobs] == [False, False, True, False, False]
    assert jobs[3].start_from == tmp_path / "er" / FIRST_TASK
    # costs: samples per step over the tasks trained, the STC 1.25x; the shared task is not counted
    assert [job.cost for job in jobs] == [3 * 2, 3 * 2, 3 * 4, 2 * 4 * 1.25, 3 * 4 * 1.25]


def test_a_run_with_its_own_checkpoint_takes_no_donor(tmp_path):
    jobs = _jobs(tmp_path, "er", "monodepthcl")
    (tmp_path / "monodepthcl").mkdir()
    (tmp_path / "monodepthcl" / "checkpoint.pt").write_bytes(b"")
    share_first_tasks(jobs)
    assert jobs[1].donor is None and not jobs[0].keep_first_task


def test_one_process_runs_donors_first_then_the_longest(tmp_path):
    jobs = _jobs(tmp_path, "joint", "nct", "monodepthcl", "er")
    jobs.insert(0, jobs.pop(2))  # the dependant first in the list: it still waits for its donor
    share_first_tasks(jobs)
    assert jobs[0].donor is None  # listed before ER: it trains its first task itself
    jobs = _jobs(tmp_path, "joint", "nct", "er", "monodepthcl")
    share_first_tasks(jobs)
    order = []

    def fake_run(job: Job) -> str:
        order.append(job.out.name)
        if job.keep_first_task:
            job.out.mkdir(parents=True, exist_ok=True)
            (job.out / FIRST_TASK).write_bytes(b"checkpoint")
        if job.donor is not None:
            assert job.start_from is not None and job.start_from.is_file()
        return str(job.out)

    lines = []
    run_jobs(jobs, 1, fake_run, lines.append)
    assert order == ["er", "monodepthcl", "joint", "nct"]
    assert any("first task from" in line for line in lines)
    assert not (tmp_path / "er" / FIRST_TASK).exists()  # removed once every job is done


def test_a_donor_that_ends_without_its_checkpoint_lets_the_dependant_train_task_one(tmp_path):
    jobs = _jobs(tmp_path, "er", "monodepthcl")
    share_first_tasks(jobs)
    seen = []
    run_jobs(jobs, 1, lambda job: seen.append((job.out.name, job.donor)) or str(job.out), lambda line: None)
    assert seen == [("er", None), ("monodepthcl", None)]


def test_a_failing_job_raises(tmp_path):
    def boom(job: Job) -> str:
        raise FloatingPointError("training diverged")

    with pytest.raises(FloatingPointError, match="diverged"):
        run_jobs(_jobs(tmp_path, "nct"), 1, boom, lambda line: None)


def test_worker_environment_fixes_openmp_threads_unless_the_user_did(monkeypatch):
    from minidepthcl import jobs

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    assert jobs.worker_environment(1) == {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "3"}
    with jobs._environment({"OMP_NUM_THREADS": "1"}):
        assert os.environ["OMP_NUM_THREADS"] == "1"
    assert "OMP_NUM_THREADS" not in os.environ  # restored


def _report_env(job: Job) -> str:  # top level: pickled into the worker processes
    return os.environ.get("OMP_NUM_THREADS", "unset")


def test_worker_processes_start_with_the_worker_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    lines = []
    run_jobs(
        _jobs(tmp_path, "nct", "joint"), 2, _report_env, lines.append, worker_env={"OMP_NUM_THREADS": "1"}
    )
    assert sorted(line for line in lines if line.startswith("finished")) == ["finished 1", "finished 1"]
    assert "OMP_NUM_THREADS" not in os.environ
