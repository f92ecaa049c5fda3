"""Is the synthetic CUDE learnable from scratch on a laptop? Train each domain alone, for several seeds.

For every domain: the preset's per-task budget of plain training (the ``nct`` trainer on that one task), test
abs_rel / a1 after every epoch, next to three baselines on the same test set:

* constant depth (what an untrained network scores under median scaling),
* the per-pixel median of the training set's GT depth (a pure layout prior: beating it needs image-dependent
  depth),
* the GT-pose oracle's photometric floor (min-reprojection error when warping with GT depth and GT pose, next
  to the identity error of the unwarped sources).

Pose health on the test triplets after every epoch: cosine between predicted and GT translation for t-1 and
t+1 separately, rotation error (deg), GT/predicted translation ratio, and the predicted depth's median and the
fraction of pixels at the 0.1 m floor, so a collapsed or sideways-moving pose net is visible at once.
``--joint`` adds Joint training on all domains with the same total budget.

    python benchmarks/learnability.py --seeds 0 1 2 --joint --out benchmarks/results/learnability

Writes ``learnability.json``, ``learnability.md`` and ``learnability.png`` into ``--out``. ``--merge`` pools
reports of seeds run in separate processes; ``--compare`` sets the curves of recipe variants side by side:

    python benchmarks/learnability.py --domains nyuv2 --seeds 0 --out DIR \\
        --compare recipe=benchmarks/results/learnability/learnability.json variant-a.json variant-b.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minidepthcl.cli import ensure_data
from minidepthcl.config import SEQUENCES, build_config
from minidepthcl.continual.trainer import Trainer
from minidepthcl.data.synthetic import load_synthetic_task
from minidepthcl.data.tasks import TaskData
from minidepthcl.evaluation.evaluate import eval_mode, pose_errors, predict_depth, predict_poses
from minidepthcl.io import atomic_write_bytes, write_json_and_markdown
from minidepthcl.ops import photometric, warp
from minidepthcl.reference import metrics as ref_metrics


# ------------------------------------------------------------------------------------------------ baselines
def _scores(gt: np.ndarray, pred: np.ndarray, task: TaskData) -> dict[str, float]:
    e = ref_metrics.depth_errors(gt, pred, task.eval.min_depth, task.eval.max_depth, crop=task.eval.crop)
    return {"abs_rel": float(e["abs_rel"].mean()), "a1": float(e["a1"].mean())}


def baselines(train: TaskData, test: TaskData) -> dict[str, Any]:
    """Constant depth, per-pixel training median and the GT-pose photometric floor on ``test``."""
    gt = test.depth[test.index[:, 0], test.index[:, 1]].double().numpy()  # (N, 1, H, W)
    const = _scores(gt, np.ones_like(gt), test)
    d = train.depth.double().numpy()
    d = np.where(d > 0, d, np.nan).reshape(-1, *d.shape[2:])
    with warnings.catch_warnings():  # pixels never valid in training (always sky) take the global median
        warnings.filterwarnings("ignore", "All-NaN slice encountered", RuntimeWarning)
        median = np.nan_to_num(np.nanmedian(d, axis=0), nan=float(np.nanmedian(d)))
    layout = _scores(gt, np.broadcast_to(median, gt.shape).copy(), test)
    floor, identity = [], []
    for start in range(0, len(test), 16):
        b = test.batch(np.arange(start, min(start + 16, len(test))))
        frames = b["frames"].double() / 255
        target, sources = frames[:, 1], frames[:, [0, 2]]
        depth = b["depth"].double().clamp(min=1e-3)
        depth = torch.where(b["depth"] > 0, depth, torch.full_like(depth, 1e3))  # sky: far away
        warped = torch.stack(
            [
                warp.view_synthesis(sources[:, k], depth, b["K"].double(), b["gt_T"][:, k].double())
                for k in range(2)
            ],
            1,
        )
        loss, _ = photometric.min_reprojection(target, warped, sources)
        ident = torch.stack([photometric.photometric_error(target, sources[:, k]) for k in range(2)]).amin(0)
        floor.append(loss.mean((1, 2, 3)))
        identity.append(ident.mean((1, 2, 3)))
    return {
        "constant": const,
        "per_pixel_median": layout,
        "oracle_photometric": float(torch.cat(floor).mean()),
        "identity_photometric": float(torch.cat(identity).mean()),
    }


# ---------------------------------------------------------------------------------------------- pose health
@torch.no_grad()
def pose_health(model, test: TaskData, device: str = "cpu") -> dict[str, float]:
    """Translation cosine per source, rotation error, scale ratio, depth median and floor fraction."""
    predicted, gt = predict_poses(model, test, device)
    err = [pose_errors(predicted[:, k], gt[:, k]) for k in range(predicted.shape[1])]  # t-1, t+1
    med, floor = [], []
    with eval_mode(model):
        for start in range(0, len(test), 16):
            frames = test.batch(np.arange(start, min(start + 16, len(test))))["frames"]
            depth = predict_depth(model, frames[:, 1].to(device).float() / 255)
            med.append(depth.flatten(1).median(1).values.cpu())
            floor.append((depth < 0.11).float().mean((1, 2, 3)).cpu())

    def mean(x) -> float:
        return float(np.mean(x)) if len(x) else float("nan")

    ratio = np.concatenate([e["gt_over_pred"][e["moving"]] for e in err])
    return {
        "cos_t_minus": mean(err[0]["cos"][err[0]["moving"]]),
        "cos_t_plus": mean(err[1]["cos"][err[1]["moving"]]),
        "rot_err_deg": mean(np.concatenate([e["rot_deg"] for e in err])),
        "gt_over_pred_translation": float(np.median(ratio)) if len(ratio) else float("nan"),
        "depth_median": mean(torch.cat(med).numpy()),
        "depth_floor_fraction": mean(torch.cat(floor).numpy()),
    }


# ---------------------------------------------------------------------------------------------------- runs
def train_one(cfg, train: list[TaskData], test: list[TaskData], out_dir: Path) -> dict[str, Any]:
    """One run with per-epoch evaluation and pose health; returns its curves."""
    health: list[dict[str, Any]] = []

    def on_epoch_end(trainer: Trainer, task_idx: int, epoch: int) -> None:
        health.append({"epoch": epoch, **{t.name: pose_health(trainer.working, t, cfg.device) for t in test}})

    trainer = Trainer(cfg, train, test, out_dir, quiet=True, on_epoch_end=on_epoch_end)
    t0 = time.perf_counter()
    raw = trainer.run()
    seconds = time.perf_counter() - t0
    steps = sum(raw["timings"]["steps"])
    curve = [
        {"epoch": p["epoch"], **{t.name: p["metrics"][j] for j, t in enumerate(test)}}
        for p in raw["curves"]["working"]
    ]
    return {"curve": curve, "health": health, "seconds": seconds, "steps": steps, "losses": raw["losses"]}


def summarize(runs: list[dict[str, Any]], domain: str, epochs: list[int]) -> dict[str, Any]:
    """Median and range over seeds of abs_rel / a1 at the given epochs."""
    out: dict[str, Any] = {}
    for e in epochs:
        vals = np.array(
            [[p[domain]["abs_rel"], p[domain]["a1"]] for r in runs for p in r["curve"] if p["epoch"] == e]
        )
        if len(vals):
            out[str(e + 1)] = {
                "abs_rel": [float(np.median(vals[:, 0])), float(vals[:, 0].min()), float(vals[:, 0].max())],
                "a1": [float(np.median(vals[:, 1])), float(vals[:, 1].min()), float(vals[:, 1].max())],
            }
    return out


def plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(report["domains"])
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        dom = report["domains"][name]
        for label, runs, style in (("alone", dom["runs"], "-"), ("joint", report.get("joint_runs", []), ":")):
            for k, r in enumerate(runs):
                pts = [(p["epoch"] + 1, p[name]["abs_rel"]) for p in r["curve"] if name in p]
                if pts:
                    x, y = zip(*pts)
                    ax.plot(x, y, style, color=f"C{k}", label=f"{label} seed {r['seed']}")
        ax.axhline(dom["baselines"]["constant"]["abs_rel"], color="k", ls="--", lw=1, label="constant")
        ax.axhline(
            0.6 * dom["baselines"]["constant"]["abs_rel"],
            color="grey",
            ls="--",
            lw=0.8,
            label="0.6 x constant",
        )
        ax.axhline(
            dom["baselines"]["per_pixel_median"]["abs_rel"],
            color="r",
            ls="--",
            lw=1,
            label="per-pixel median",
        )
        ax.set_title(name)
        ax.set_xlabel("epoch")
        ax.set_ylabel("test abs_rel")
        ax.set_ylim(0, max(0.8, dom["baselines"]["constant"]["abs_rel"] * 1.3))
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(report: dict[str, Any]) -> str:
    lines = [
        f"Preset `{report['preset']}`, {report['steps_per_task']} steps per task "
        f"({report['epochs']} epochs), "
        f"seeds {report['seeds']}; median [min, max] over seeds; {report['seconds_per_step']:.3f} s/step.",
        "",
        "| domain | constant | per-pixel median | 0.6 x constant | oracle / identity photometric "
        "| abs_rel alone | a1 alone | abs_rel joint | cos t-1 / t+1 | rot err (deg) | depth median (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    last = str(report["epochs"])
    for name, dom in report["domains"].items():
        b = dom["baselines"]
        s = dom["summary"].get(last, {})
        j = report.get("joint_summary", {}).get(name, {}).get(str(report["epochs"]), {})
        h = [r["health"][-1][name] for r in dom["runs"] if r["health"]]

        def rng(v):
            return "--" if not v else f"{v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}]"

        hc = (
            np.median(
                [[x["cos_t_minus"], x["cos_t_plus"], x["rot_err_deg"], x["depth_median"]] for x in h], 0
            )
            if h
            else [np.nan] * 4
        )
        lines.append(
            f"| {name} | {b['constant']['abs_rel']:.3f} | {b['per_pixel_median']['abs_rel']:.3f} | "
            f"{0.6 * b['constant']['abs_rel']:.3f} | "
            f"{b['oracle_photometric']:.3f} / {b['identity_photometric']:.3f} | "
            f"{rng(s.get('abs_rel'))} | {rng(s.get('a1'))} | {rng(j.get('abs_rel'))} | "
            f"{hc[0]:.2f} / {hc[1]:.2f} | "
            f"{hc[2]:.2f} | {hc[3]:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="tiny")
    p.add_argument("--domains", nargs="+", default=list(SEQUENCES["cude4"]))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--joint", action="store_true", help="also train Joint on all domains (same total budget)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default="benchmarks/results/learnability")
    p.add_argument(
        "--merge",
        nargs="+",
        metavar="JSON",
        help="train nothing: combine learnability.json files of the same preset and --set (e.g. seeds run in "
        "parallel processes) and write the outputs for all of them into --out",
    )
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="[LABEL=]JSON",
        help="train nothing: plot and tabulate the curves of one domain (the first of --domains, seeds "
        "--seeds) of several learnability.json files, e.g. recipe variants (labels: LABEL or the file name), "
        "into --out",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.merge:
        return write_report(merge([json.loads(Path(f).read_text()) for f in args.merge]), out)
    if args.compare:
        pairs = [f.split("=", 1) if "=" in f else (Path(f).stem, f) for f in args.compare]
        reports = [json.loads(Path(f).read_text()) for _, f in pairs]
        rows = compare(reports, [label for label, _ in pairs], args.domains[0], args.seeds)
        return write_comparison(rows, args.domains[0], out)
    base = build_config(args.preset, "nct", sets=[f"data.tasks={json.dumps(args.domains)}", *args.set])
    root = ensure_data(base)
    report: dict[str, Any] = {"preset": args.preset, "seeds": args.seeds, "set": args.set, "domains": {}}
    secs, steps = 0.0, 0
    for name in args.domains:
        train = load_synthetic_task(root, name, "train", 0, base.data.n_train_sequences, with_depth=True)
        test = load_synthetic_task(root, name, "test", 0, base.data.n_test_sequences)
        dom = {"baselines": baselines(train, test), "runs": []}
        print(f"{name}: baselines {json.dumps(dom['baselines'])}", file=sys.stderr)
        for seed in args.seeds:
            cfg = build_config(
                args.preset,
                "nct",
                sets=[f'data.tasks=["{name}"]', f"seed={seed}", "eval.per_epoch=true", *args.set],
            )
            run = train_one(cfg, [train], [test], out / f"runs/{name}-seed{seed}")
            run["seed"] = seed
            dom["runs"].append(run)
            secs, steps = secs + run["seconds"], steps + run["steps"]
            last = run["curve"][-1][name]
            print(
                f"{name} seed {seed}: abs_rel {last['abs_rel']:.3f} a1 {last['a1']:.3f} "
                f"({run['seconds']:.0f} s, {run['steps']} steps) health {run['health'][-1][name]}",
                file=sys.stderr,
            )
        report["domains"][name] = dom
    epochs = base.train.epochs_per_task
    report["epochs"] = epochs
    report["steps_per_task"] = steps // max(1, len(args.domains) * len(args.seeds))
    report["seconds_per_step"] = secs / max(1, steps)
    for name, dom in report["domains"].items():
        dom["summary"] = summarize(dom["runs"], name, list(range(epochs)))
    if args.joint:
        tasks = [
            load_synthetic_task(root, n, s, i, getattr(base.data, f"n_{s}_sequences"))
            for s in ("train", "test")
            for i, n in enumerate(args.domains)
        ]
        train, test = tasks[: len(args.domains)], tasks[len(args.domains) :]
        report["joint_runs"] = []
        for seed in args.seeds:
            cfg = build_config(
                args.preset,
                "joint",
                sets=[
                    f"data.tasks={json.dumps(args.domains)}",
                    f"seed={seed}",
                    "eval.per_epoch=true",
                    *args.set,
                ],
            )
            run = train_one(cfg, train, test, out / f"runs/joint-seed{seed}")
            run["seed"] = seed
            report["joint_runs"].append(run)
            print(
                f"joint seed {seed}: "
                + " ".join(f"{n}={run['curve'][-1][n]['abs_rel']:.3f}" for n in args.domains),
                file=sys.stderr,
            )
        report["joint_summary"] = {
            n: summarize(report["joint_runs"], n, list(range(epochs))) for n in args.domains
        }
    return write_report(report, out)


def write_report(report: dict[str, Any], out: Path) -> int:
    """``learnability.json``, ``learnability.md`` and ``learnability.png`` into ``out``; prints the table."""
    md = table(report)
    write_json_and_markdown(out, "learnability", report, md)
    plot(report, out / "learnability.png")
    print(md)
    return 0


def compare(
    reports: list[dict[str, Any]], labels: list[str], domain: str, seeds: list[int]
) -> list[dict[str, Any]]:
    """One row per report (recipe variants, e.g. runs with different ``--set``) for ``domain``: the median
    over seeds of abs_rel after every epoch, its last value, and that value over the report's own constant
    baseline (variants of the synthetic data have test sets, and so baselines, of their own)."""
    rows = []
    for report, label in zip(reports, labels):
        if domain not in report["domains"]:
            raise SystemExit(
                f"--compare: {label} has no domain {domain!r} (it has {list(report['domains'])})"
            )
        dom = report["domains"][domain]
        runs = [r for r in dom["runs"] if r["seed"] in seeds]
        if not runs:
            raise SystemExit(f"--compare: {label} has no run of seeds {seeds} for {domain}")
        curves = [[p[domain]["abs_rel"] for p in r["curve"]] for r in runs]
        curve = np.median(np.array(curves), 0).tolist()  # a report's seeds share the epochs
        constant = dom["baselines"]["constant"]["abs_rel"]
        rows.append(
            {
                "label": label,
                "set": [x for x in report["set"] if x != "threads=1"],
                "seeds": [r["seed"] for r in runs],
                "curve": curve,
                "steps": [report["steps_per_task"] * (e + 1) // report["epochs"] for e in range(len(curve))],
                "abs_rel": curve[-1],
                "constant": constant,
                "per_pixel_median": dom["baselines"]["per_pixel_median"]["abs_rel"],
                "over_constant": curve[-1] / constant,
            }
        )
    return rows


def write_comparison(rows: list[dict[str, Any]], domain: str, out: Path) -> int:
    """``compare-<domain>.md`` and ``.png`` (abs_rel per epoch, and over each variant's constant baseline)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md = [
        f"{domain}: abs_rel after the last epoch (median over seeds) of each variant, and over its own "
        "constant baseline (the target: < 0.6).",
        "",
        "| variant | --set | seeds | abs_rel | constant | per-pixel median | abs_rel / constant |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sets = " ".join(f"`{x}`" for x in r["set"]) or "--"
        md.append(
            f"| {r['label']} | {sets} | {r['seeds']} | {r['abs_rel']:.3f} | {r['constant']:.3f} "
            f"| {r['per_pixel_median']:.3f} | {r['over_constant']:.2f} |"
        )
    text = "\n".join(md) + "\n"
    atomic_write_bytes(out / f"compare-{domain}.md", text.encode())
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for k, r in enumerate(rows):
        x = r["steps"]
        style = "-" if k < 10 else "--"
        axes[0].plot(x, r["curve"], style, color=f"C{k % 10}", label=r["label"])
        axes[1].plot(x, np.array(r["curve"]) / r["constant"], style, color=f"C{k % 10}", label=r["label"])
    axes[0].axhline(
        0.6 * rows[0]["constant"], color="grey", ls="--", lw=0.8, label=f"0.6 x constant ({rows[0]['label']})"
    )
    axes[1].axhline(0.6, color="grey", ls="--", lw=0.8, label="target 0.6")
    axes[0].set_ylabel("test abs_rel")
    axes[1].set_ylabel("test abs_rel / constant baseline")
    for ax in axes:
        ax.set_xlabel("training steps (evaluated after every epoch)")
        ax.set_title(domain)
    axes[0].legend(fontsize=6, loc="upper right", handles=axes[0].get_lines()[-1:])
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(out / f"compare-{domain}.png", dpi=110)
    plt.close(fig)
    print(text)
    return 0


def merge(reports: list[dict[str, Any]]) -> dict[str, Any]:
    """One report from several of the same preset and settings: runs pooled per domain, summaries redone."""
    first = reports[0]
    for r in reports[1:]:
        for key in ("preset", "set", "epochs"):
            if r[key] != first[key]:
                raise SystemExit(f"--merge: reports differ in {key!r}: {first[key]!r} vs {r[key]!r}")
    merged: dict[str, Any] = {k: first[k] for k in ("preset", "set", "epochs")}
    merged["domains"], merged["seeds"] = {}, []
    steps = secs = 0.0
    for r in reports:
        merged["seeds"] += [s for s in r["seeds"] if s not in merged["seeds"]]
        for name, dom in r["domains"].items():
            into = merged["domains"].setdefault(name, {"baselines": dom["baselines"], "runs": []})
            into["runs"] += dom["runs"]
            steps += sum(run["steps"] for run in dom["runs"])
            secs += sum(run["seconds"] for run in dom["runs"])
        if r.get("joint_runs"):
            merged.setdefault("joint_runs", []).extend(r["joint_runs"])
    epochs = list(range(merged["epochs"]))
    n_runs = sum(len(d["runs"]) for d in merged["domains"].values())
    merged["steps_per_task"] = int(steps // max(1, n_runs))
    merged["seconds_per_step"] = secs / max(1.0, steps)
    for name, dom in merged["domains"].items():
        dom["summary"] = summarize(dom["runs"], name, epochs)
    if merged.get("joint_runs"):
        names = [n for n in merged["domains"] if any(n in r["curve"][-1] for r in merged["joint_runs"])]
        merged["joint_summary"] = {n: summarize(merged["joint_runs"], n, epochs) for n in names}
    return merged


if __name__ == "__main__":
    sys.exit(main())
