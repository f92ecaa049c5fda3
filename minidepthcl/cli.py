"""The ``minidepthcl`` command: ``train``, ``reproduce``, ``report``, ``render``.

This is the one module that wires everything together (docs/design.md): it renders the synthetic CUDE with
``data_synth`` on first use, builds the configuration, runs the trainer and writes the outputs.

One error boundary: every expected failure (bad options, config keys, data, checkpoints, a full disk, a run
directory in use, a diverging run) is raised as a :class:`~minidepthcl.errors.MiniDepthCLError` where it is
detected, and :func:`main` prints exactly those as one line on stderr with exit code 2, no traceback. Any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from minidepthcl import paper_tables
from minidepthcl.config import (
    METHODS,
    PRESETS,
    PRETRAIN,
    PRETRAIN_DOMAIN,
    SEQUENCES,
    RunConfig,
    build_config,
    default_data_root,
    parse_real_task,
)
from minidepthcl.continual import distributed
from minidepthcl.continual.trainer import CHECKPOINT
from minidepthcl.errors import ConfigError, DataError, MiniDepthCLError, WriteError
from minidepthcl.jobs import FIRST_TASK, Job, run_jobs, share_first_tasks, worker_environment

#: Test hook (documented in tests/): stop a ``train`` run after this global step, as if killed.
STOP_ENV = "MINIDEPTHCL_STOP_AFTER_STEP"


# ------------------------------------------------------------------------------------------------------ data
def data_root(cfg: RunConfig) -> Path:
    """The dataset root of a configuration: ``data.root`` or a cache folder named after every render setting.

    One folder per (size, seed, counts, frames), so that presets never re-render each other's data. The
    validation count is part of the name when there is a validation split (``-val4``); a folder without it
    holds none (the train and test files are the same either way).
    """
    if cfg.data.root:
        return Path(cfg.data.root)
    d = cfg.data
    name = (
        f"synth-{cfg.model.image_height}x{cfg.model.image_width}-seed{d.render_seed}-train{d.n_train_sequences}"
        f"-test{d.n_test_sequences}{f'-val{d.n_val_sequences}' if d.n_val_sequences else ''}-frames{d.frames}"
    )
    return default_data_root() / name


def ensure_data(cfg: RunConfig, quiet: bool = False, render: bool = False) -> Path | None:
    """The synthetic dataset root of ``cfg`` (None for real data), rendered into the cache dir if needed.

    A user-given ``data.root`` (``--data-root``) is read as it is and must exist, unless ``render`` (the
    ``render`` subcommand) asks to write it.
    """
    if cfg.data.real:
        return None
    root = data_root(cfg)
    if root.exists() and not root.is_dir():
        raise DataError(f"--data-root: {root} is a file; expected a dataset directory")
    if cfg.data.root and not render:
        if not root.is_dir():
            raise DataError(
                f"--data-root: missing data directory {root} (write it with `minidepthcl render "
                f"--data-root {root}`)"
            )
        return root
    import data_synth  # the only place minidepthcl imports the generator

    t0 = time.perf_counter()
    try:
        data_synth.render_dataset(
            root,
            domains=list(dict.fromkeys(cfg.data.tasks)),
            size=(cfg.model.image_height, cfg.model.image_width),
            seed=cfg.data.render_seed,
            n_train=cfg.data.n_train_sequences,
            n_test=cfg.data.n_test_sequences,
            frames=cfg.data.frames,
            n_val=cfg.data.n_val_sequences,
        )
    except data_synth.DataSynthWriteError as exc:
        raise WriteError(f"data: cannot render into {root}: {exc}") from None
    except data_synth.DataSynthError as exc:  # its expected failures: arguments, a malformed file
        raise DataError(f"data: {exc}") from None
    if not quiet and time.perf_counter() - t0 > 1.0:
        print(f"rendered synthetic data into {root} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return root


# ----------------------------------------------------------------------------------------------- arguments
def _config_from_args(
    args: argparse.Namespace, method: str | None = None, overrides: dict[str, Any] | None = None
) -> RunConfig:
    base = overrides or {}
    overrides = {}
    if getattr(args, "config", None):
        try:
            overrides = json.loads(Path(args.config).read_text())
        except FileNotFoundError:
            raise ConfigError(f"--config: no file {args.config}") from None
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"--config: cannot read {args.config}: {exc}") from None
        if not isinstance(overrides, dict):
            raise ConfigError("--config: expected a JSON object of config sections")
    sets = list(args.set or [])
    if args.tasks and any("=" in t for t in args.tasks):
        sets.append("data.real=" + json.dumps([parse_real_task(t) for t in args.tasks]))
    elif args.tasks:
        sets.append("data.tasks=" + json.dumps(args.tasks if len(args.tasks) > 1 else args.tasks[0]))
    if getattr(args, "buffer", None) is not None:
        if args.buffer < 0:
            raise ConfigError(f"--buffer: expected a size >= 0, got {args.buffer}")
        sets.append(f"method.buffer_size={args.buffer}")
    if getattr(args, "seed", None) is not None:
        sets.append(f"seed={args.seed}")
    if args.device:
        sets.append(f"device={json.dumps(args.device)}")
    if getattr(args, "per_epoch", False):
        sets.append("eval.per_epoch=true")
    if getattr(args, "data_root", None):
        sets.append(f"data.root={json.dumps(str(args.data_root))}")
    if getattr(args, "threads", None):
        sets.append(f"threads={args.threads}")
    if getattr(args, "compile", False):
        sets.append("compile=true")
    cfg = build_config(args.preset, method or args.method, _merge(base, overrides), sets)
    if cfg.device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ConfigError(f"--device: {cfg.device} requested but CUDA is not available on this machine")
    return cfg


def _merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Nested dict merge, ``b`` wins."""
    out = dict(a)
    for key, value in b.items():
        out[key] = (
            _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
        )
    return out


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--preset", default="tiny", help=f"size/budget preset: {', '.join(PRESETS)} (default tiny)"
    )
    p.add_argument(
        "--tasks",
        nargs="+",
        help=f"a sequence ({', '.join(SEQUENCES)}), a list of synthetic domains, "
        "or real datasets as DOMAIN=ROOT:TRAIN_SPLIT[:TEST_SPLIT] (docs/real_datasets.md)",
    )
    p.add_argument("--device", help="cpu (default) or cuda[:N]")
    p.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a config value, e.g. train.lr=2e-4"
    )
    p.add_argument("--config", help="JSON file of config sections to override")
    p.add_argument("--data-root", help="dataset root (default: rendered into the cache dir on first use)")
    p.add_argument("--threads", type=int, help="torch threads per run")
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the networks (inductor; eager, with one line, where it cannot compile)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="minidepthcl",
        description="Continual unsupervised monocular depth: the CUDE benchmark and MonoDepthCL.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train one method over a task sequence and evaluate after every task")
    _add_common(p)
    p.add_argument("--method", default="monodepthcl", help=f"{', '.join(METHODS)} (default monodepthcl)")
    p.add_argument("--buffer", type=int, help="replay buffer size (samples)")
    p.add_argument("--seed", type=int, help="seed of every random stream (default 0)")
    p.add_argument("--out", required=True, help="run directory (results.json, table.md, figures, checkpoint)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted run in --out")
    p.add_argument("--per-epoch", action="store_true", help="evaluate after every epoch (curves.png)")

    p = sub.add_parser("reproduce", help="Joint, NCT, ER/ContextDepth and MonoDepthCL: the paper's Table 2")
    _add_common(p)
    p.add_argument(
        "--buffers", type=int, nargs="+", help="buffer sizes (default: the preset's, 200 for tiny)"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (default 0)")
    p.add_argument(
        "--methods",
        nargs="+",
        help="methods to run (default joint nct er monodepthcl, or the experiment's; er also gives "
        "ContextDepth)",
    )
    p.add_argument(
        "--experiment",
        help="one of the paper's tables: its methods, task sequence and buffers (as the paper's share of the "
        f"training data; --buffers overrides): {', '.join(paper_tables.EXPERIMENTS)} (docs/paper-tables.md)",
    )
    p.add_argument("--out", help="output directory (default runs/reproduce, or runs/EXPERIMENT)")
    p.add_argument("--jobs", type=int, default=1, help="runs trained in parallel processes (default 1)")
    p.add_argument("--per-epoch", action="store_true", help="evaluate after every epoch (curves)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="retrain the run folders in --out that hold another configuration's run (replacing their "
        "files); without it such a folder is refused with the first key that differs",
    )

    p = sub.add_parser("report", help="rebuild tables and figures from saved results")
    p.add_argument("runs", nargs="+", help="run directories or results.json files")
    p.add_argument(
        "--out", help="where to write the comparison of several runs (default: the first's parent)"
    )
    p.add_argument(
        "--split",
        choices=["test", "val"],
        default="test",
        help="print the test-set tables (default) or the validation-set ones (comparison_val.md)",
    )

    p = sub.add_parser(
        "pretrain",
        help="self-supervised pretraining on the playground domain (the ImageNet "
        "analogue): writes OUT/pretrained.pt",
    )
    _add_common(p)
    p.add_argument("--seed", type=int, help="seed (default 0)")
    p.add_argument("--out", required=True, help="run directory; the weights go to OUT/pretrained.pt")
    p.add_argument("--resume", action="store_true", help="continue an interrupted pretraining run in --out")

    p = sub.add_parser("render", help="render (or check the cache of) the synthetic tasks of a preset")
    _add_common(p)
    p.add_argument("--method", default="nct", help=argparse.SUPPRESS)
    return parser


# ------------------------------------------------------------------------------------------------ commands
def cmd_train(args: argparse.Namespace) -> int:
    from minidepthcl.experiment import check_run_dir, writing_run

    cfg = _config_from_args(args)
    out = Path(args.out)
    check_run_dir(out, args.resume)  # before rendering or loading anything
    with writing_run(out, args.resume):  # one writer per run directory, from before the data is rendered
        return _train(args, cfg, out)


def _train(args: argparse.Namespace, cfg: RunConfig, out: Path) -> int:
    from minidepthcl.experiment import load_tasks, load_val_tasks, train_run

    info = distributed.init(cfg.device)  # a no-op unless launched by torchrun
    try:
        if info.is_main:
            root = ensure_data(cfg, args.quiet)
        distributed.barrier(info)
        if not info.is_main:  # rank 0 rendered (or found) the data: read it, never write it concurrently
            root = None if cfg.data.real else data_root(cfg)
        train, test = load_tasks(cfg, root)
        stop = os.environ.get(STOP_ENV)
        results = train_run(
            cfg,
            out,
            train,
            test,
            resume=args.resume,
            quiet=args.quiet,
            stop_after_step=int(stop) if stop else None,
            log=_printer(args.quiet),
            val_tasks=load_val_tasks(cfg, root),
        )
    finally:
        distributed.shutdown(info)
    if not info.is_main:
        return 0
    s = results["models"][results["report_model"]]["summary"]
    print(
        f"{results['method']}: mu_final abs_rel {s['abs_rel']['final']:.3f}, a1 {s['a1']['final']:.3f}"
        f" -> {out}"
    )
    return 0


def _printer(quiet: bool):
    return (lambda line: None) if quiet else (lambda line: print(line, file=sys.stderr))


def _run_one(job: Job) -> str:
    """Worker of ``reproduce`` (top level so that process pools can pickle it)."""
    from minidepthcl.experiment import load_tasks, load_val_tasks, train_run

    train, test = load_tasks(job.cfg, job.root)
    train_run(
        job.cfg,
        job.out,
        train,
        test,
        resume=(job.out / CHECKPOINT).exists(),
        quiet=job.quiet,
        log=_printer(job.quiet),
        first_task_out=job.out / FIRST_TASK if job.keep_first_task else None,
        start_from=job.start_from,
        val_tasks=load_val_tasks(job.cfg, job.root),
    )
    return str(job.out)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from minidepthcl.experiment import discard_run, existing_run
    from minidepthcl.io import remove_stale_temporaries, run_lock

    if args.jobs < 1:
        raise ConfigError(f"--jobs: expected an integer >= 1, got {args.jobs}")
    for b in args.buffers or []:
        if b < 1:
            raise ConfigError(f"--buffers: expected sizes >= 1, got {b}")
    exp = paper_tables.experiment(args.experiment) if args.experiment else None
    if exp is not None:  # the experiment's methods, sequence and settings; the user's options still win
        args.methods = args.methods or list(exp.methods)
        args.tasks = args.tasks or [exp.tasks]
        args.set = [*exp.sets, *(args.set or [])]
    args.methods = args.methods or ["joint", "nct", "er", "monodepthcl"]
    out = Path(args.out or (f"runs/{args.experiment}" if exp else "runs/reproduce"))
    args.buffer, args.seed = None, args.seeds[0]
    base = _config_from_args(args, "er")
    paper_sizes: dict[int, list[int]] = {}  # buffer -> the paper's sizes it stands for (small data: several)
    if exp is not None and not args.buffers:
        for p in exp.paper_buffers:
            paper_sizes.setdefault(paper_tables.equivalent_buffer(p, base), []).append(p)
        args.buffers = list(paper_sizes)
    preset_buffer = base.method.buffer_size
    jobs, dirs, plan = [], [], []
    root = None
    for seed in args.seeds:
        for method in args.methods:
            if method not in METHODS:
                raise ConfigError(
                    f"--methods: unknown method {method!r}; valid methods: {', '.join(METHODS)}"
                )
            buffers = (args.buffers or [preset_buffer]) if METHODS[method].replay else [None]
            for b in buffers:
                args.buffer, args.seed = b, seed
                cfg = _config_from_args(args, method)
                if args.jobs > 1 and not cfg.threads:
                    cfg.threads = max(1, (os.cpu_count() or 1) // args.jobs)
                name = f"{method}-seed{seed}" if b is None else f"{method}-buffer{b}-seed{seed}"
                plan.append((cfg, out / name))
    with run_lock(out):  # one reproduce per output directory; each run also locks its own
        remove_stale_temporaries(out)  # of a killed comparison write
        # Every existing run folder is compared with this command's configuration before anything trains.
        states = [existing_run(d, cfg, args.overwrite) for cfg, d in plan]
        for (cfg, d), state in zip(plan, states):
            root = root or ensure_data(cfg, args.quiet)
            dirs.append(d)
            if state == "finished":
                continue  # finished earlier with this configuration: reproduce is resumable run by run
            if state == "changed":
                discard_run(d)
            jobs.append(Job(cfg, d, root, quiet=args.quiet or args.jobs > 1))
        notes = ""
        if paper_sizes:
            share = ", ".join(
                paper_tables.buffer_label(b, ", ".join(map(str, p))) for b, p in paper_sizes.items()
            )
            notes += f"Buffers {share}: the paper's share of all training samples.\n\n"
        if exp is not None:
            notes += paper_tables.paper_table(args.experiment)
        return _reproduce(args, out, jobs, dirs, notes)


def _reproduce(args: argparse.Namespace, out: Path, jobs: list[Job], dirs: list[Path], notes: str) -> int:
    from minidepthcl.diagnostics import attach_learned_intrinsics
    from minidepthcl.experiment import read_results, write_comparison

    share_first_tasks(jobs)
    t0 = time.perf_counter()
    threads = jobs[0].cfg.threads if jobs else 0
    env = worker_environment(threads) if threads > 0 else None
    run_jobs(jobs, min(args.jobs, max(1, len(jobs))), _run_one, _printer(False), worker_env=env)
    runs = [read_results(d) for d in dirs]
    attach_learned_intrinsics(runs, dirs, args.data_root)  # Tables 3 and 7: how well K was learned
    md = write_comparison(runs, out, notes)
    if all("validation" in r for r in runs):  # the recipe's choices are read from this one
        write_comparison(runs, out, notes, split="val")
    print(md)
    print(
        f"{len(jobs)} runs trained in {time.perf_counter() - t0:.0f} s; tables in {out}/comparison.md",
        file=sys.stderr,
    )
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from minidepthcl.experiment import read_results, write_comparison, write_outputs

    runs, dirs = [], []
    for path in args.runs:
        res = read_results(path)
        run_dir = Path(path) if Path(path).is_dir() else Path(path).parent
        write_outputs(res, run_dir)
        runs.append(res)
        dirs.append(run_dir)
    if len(runs) > 1:
        from minidepthcl.diagnostics import attach_learned_intrinsics

        attach_learned_intrinsics(runs, dirs, compute=False)  # the reports the runs' folders hold
        out = Path(args.out) if args.out else Path(args.runs[0]).resolve().parent
        print(write_comparison(runs, out, split=args.split))
    else:
        from minidepthcl.report.summary import split_view
        from minidepthcl.report.tables import run_table

        print(run_table(split_view(runs[0], args.split)))
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    """Self-supervised pretraining on the playground domain; writes ``OUT/pretrained.pt``."""
    from minidepthcl.experiment import check_run_dir, writing_run

    if args.preset not in PRETRAIN:
        raise ConfigError(
            f"--preset: no pretraining budget for {args.preset!r}; valid: {', '.join(PRETRAIN)}"
        )
    if args.tasks:
        raise ConfigError("--tasks: pretraining always uses the playground domain (disjoint from CUDE)")
    args.tasks = None
    # From random weights: the tiny preset's model starts from the weights this command makes, and pretraining
    # from them would fine-tune the shipped file instead of reproducing it (a --set can still choose a start).
    overrides = {**PRETRAIN[args.preset], "model": {"pretrained": ""}}
    cfg = _config_from_args(args, "nct", overrides=overrides)
    out = Path(args.out)
    check_run_dir(out, args.resume)
    with writing_run(out, args.resume):
        return _pretrain(args, cfg, out)


def _pretrain(args: argparse.Namespace, cfg: RunConfig, out: Path) -> int:
    from minidepthcl.experiment import load_tasks, train_run
    from minidepthcl.io import load_checkpoint
    from minidepthcl.models import DepthPoseModel
    from minidepthcl.models.pretrained import save_pretrained

    root = ensure_data(cfg, args.quiet)
    train, test = load_tasks(cfg, root)
    results = train_run(cfg, out, train, test, resume=args.resume, quiet=args.quiet, log=_printer(args.quiet))
    model = DepthPoseModel.from_config(cfg.model.replace(pretrained=""))
    model.load_state_dict(load_checkpoint(out / CHECKPOINT)["working"])
    summary = results["models"]["working"]["summary"]
    info = {
        "command": "minidepthcl " + " ".join(sys.argv[1:]) if sys.argv[1:] else "minidepthcl pretrain",
        "preset": args.preset,
        "seed": cfg.seed,
        "data": {k: getattr(cfg.data, k) for k in ("tasks", "render_seed", "n_train_sequences", "frames")},
        "steps": sum(results["timings"]["steps"]),
        "playground_test": {"abs_rel": summary["abs_rel"]["final"], "a1": summary["a1"]["final"]},
    }
    save_pretrained(model, cfg.model, out / "pretrained.pt", info)
    print(
        f"pretrained {info['steps']} steps on {PRETRAIN_DOMAIN}: "
        f"test abs_rel {summary['abs_rel']['final']:.3f}"
        f" -> {out / 'pretrained.pt'} (use it with --set model.pretrained={out / 'pretrained.pt'})"
    )
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    cfg = _config_from_args(args)
    root = ensure_data(cfg, args.quiet, render=True)
    print(root)
    return 0


COMMANDS = {
    "train": cmd_train,
    "reproduce": cmd_reproduce,
    "report": cmd_report,
    "render": cmd_render,
    "pretrain": cmd_pretrain,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``minidepthcl`` and ``python -m minidepthcl``."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except MiniDepthCLError as exc:  # the expected failures, raised where detected; anything else is a bug
        print(f"minidepthcl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"minidepthcl {args.command}: interrupted (resume with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
