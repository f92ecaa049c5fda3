"""Run configuration: dataclasses, presets, methods, and ``--set key=value`` overrides.

A run is ``RunConfig = preset (data size, image size, network width, step budget) + method (which CL
mechanisms are on)``. Every method of a preset shares the same hyper-parameters (the paper's, scaled to the
preset); a method only switches mechanisms on and off (docs/design.md, "One trainer").
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from minidepthcl.errors import ConfigError
from minidepthcl.models import ModelConfig, get_preset

#: Task sequences by name (paper, Framework and Supplementary).
SEQUENCES: dict[str, tuple[str, ...]] = {
    "cude4": ("vkitti2", "kitti", "nyuv2", "cityscapes"),
    "cude5": ("vkitti2", "kitti", "nyuv2", "cityscapes", "ddad"),
    "cude4-swapped": ("vkitti2", "kitti", "cityscapes", "nyuv2"),
}
#: ``diagnostics.oracle_pose`` values: which part of the pose the ground truth replaces.
ORACLE_POSE = ("off", "pose", "rotation", "translation")
#: ``method.context_bn`` / ``method.stc_pass`` values: today's (the default), then the authors' code's.
CONTEXT_BN = ("eval", "train")
STC_PASS = ("shared", "memory")
DOMAINS = ("vkitti2", "kitti", "nyuv2", "cityscapes", "ddad", "playground")
#: The pretraining domain (data_synth's playground, disjoint from every CUDE task): never a CUDE task itself.
PRETRAIN_DOMAIN = "playground"


#: Config keys that moved (old -> new). A saved configuration (results.json, checkpoint) is read with the
#: new key (:func:`upgrade_saved`); a user's ``--set`` / ``--config`` naming the old one is told the new one.
MOVED_KEYS = {
    "train.oracle_pose": "diagnostics.oracle_pose",
    "train.oracle_depth": "diagnostics.oracle_depth",
}


def default_data_root() -> Path:
    """Where rendered synthetic data is cached: ``$MINIDEPTHCL_DATA`` or ``~/.cache/minidepthcl/data``."""
    env = os.environ.get("MINIDEPTHCL_DATA")
    return Path(env) if env else Path.home() / ".cache" / "minidepthcl" / "data"


@dataclass
class DataConfig:
    """Which tasks, at which size, from where, and how they are augmented."""

    tasks: tuple[str, ...] = SEQUENCES["cude4"]
    root: str = ""  # "" = default_data_root() / <size>
    render_seed: int = 0  # seed of the synthetic scenes (fixed across training seeds: the benchmark)
    n_train_sequences: int = 12
    n_test_sequences: int = 4
    # Validation sequences per synthetic task (scenes of their own, disjoint from train and test): every
    # recipe choice is made on them. 0 = none (the default of configs saved before the split existed).
    n_val_sequences: int = 0
    frames: int = 30
    jitter: bool = True  # colour jitter on network inputs only (monodepth2 / authors)
    flip: bool = True  # horizontal flip of all frames of a sample (and K)
    # Real datasets instead of the synthetic CUDE: one entry per task, in order, each a dict
    # {"domain", "root", "train_split", "test_split", "options": {adapter options}} (docs/real_datasets.md).
    real: tuple = ()


@dataclass
class TrainConfig:
    """Optimisation of the working model (Supplementary, Architecture and Hyperparameters)."""

    epochs_per_task: int = 20
    steps_per_epoch: int = 0  # 0 = one pass over the task's training samples
    batch_size: int = 8
    memory_batch_size: int = 8
    lr: float = 1e-4
    pose_lr_scale: float = 1.0  # the pose network's lr is pose_lr_scale x lr (schedule and warm-up alike)
    lr_decay_at: float = 0.75  # fraction of a task's epochs after which lr *= lr_decay (15 of 20)
    lr_decay: float = 0.1
    warmup_steps: int = 0  # linear lr warm-up at the start of every task
    grad_clip: float = 0.0  # max global grad norm; 0 = off
    weight_decay: float = 0.0
    rho: float = 0.85
    smoothness_weight: float = 1e-3
    min_depth: float = 0.1
    max_depth: float = 100.0
    padding: str = "zeros"
    automask: bool = True
    # Scale-normalised depth (not in the paper; ops.objective.normalise_depth_scale): 0 warps with the
    # predicted depth; d > 0 rescales each predicted depth map to mean inverse depth 1 / d before warping.
    depth_scale: float = 0.0
    amp: str = (
        "off"  # mixed precision of the networks: "off", "bf16" (CPU or GPU), "fp16" (GPU, loss scaling)
    )


@dataclass
class MethodConfig:
    """The CL mechanisms. Presets in :data:`METHODS`."""

    name: str = "nct"
    joint: bool = False  # train on the union of all tasks as one task (upper bound)
    replay: bool = False  # reservoir memory + memory batch X_M
    buffer_size: int = 200
    context_model: bool = False  # EMA context model CM (eq. ema)
    alpha: float = 0.999
    nu: float = 0.05
    ema_horizon: float = (
        0.0  # > 0: alpha derived so CM's time constant is this fraction of a task (see below)
    )
    beta: float = 0.0  # weight of L_STC (eq. total_general_loss)
    stc_warmup: bool = True  # STC only after the first task
    stc_crop: bool = True  # Algorithm 1's random crops
    # The context model's BatchNorm (errata 27): "eval" keeps it in eval mode with running statistics EMA'd
    # from the working model; "train" is the authors' code: train mode (the memory batch's own statistics)
    # on every memory batch, running statistics from those passes, the EMA averaging parameters only.
    context_bn: str = "eval"
    # The working model's STC targets (errata 29): "shared" reuses its rows of the combined X_B u X_M pass;
    # "memory" is the authors' code: a second forward pass on X_M alone (memory-only BatchNorm statistics,
    # its own flip), on every memory batch of a method with beta > 0 (the ER trainer has none).
    stc_pass: str = "shared"
    evaluate: tuple[str, ...] = ("working",)  # models evaluated: "working" and/or "context"
    report: str = "working"  # the model whose numbers are the method's result


@dataclass
class EvalConfig:
    per_epoch: bool = False  # evaluate all test sets after every epoch too (learning curves, Fig. 4)
    batch_size: int = 16


@dataclass
class DiagnosticsConfig:
    """Ground-truth diagnostics, never a recipe (``continual/oracle.py``; data with ground truth, no replay).

    They replace the method's objective: ``oracle_pose`` warps with the ground-truth pose (``"pose"``), or
    only its ``"rotation"`` / ``"translation"``, in place of the pose network's; ``oracle_depth`` trains the
    depth network on the ground-truth depth (scale-invariant log loss) instead of self-supervised.
    """

    oracle_pose: str = "off"
    oracle_depth: bool = False


@dataclass
class RunConfig:
    preset: str = "tiny"
    seed: int = 0
    device: str = "cpu"
    threads: int = 0  # torch threads; 0 = leave torch's default
    # torch.compile the depth and pose networks (models/compiled.py; eager with one line where it cannot).
    # Like device and threads it changes the rounding, not the computation: not compared on resume.
    compile: bool = False
    checkpoint_every: int = 200  # steps; task ends always checkpoint
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    diagnostics: DiagnosticsConfig = field(default_factory=DiagnosticsConfig)


#: Top-level keys that say how a run executes, not what it computes: never compared between configurations.
EXECUTION_KEYS = ("device", "threads", "compile")


def without_inert_keys(config: dict[str, Any]) -> dict[str, Any]:
    """A saved config (``to_dict``) without the method keys that cannot change its run, for comparing runs.

    ``method.stc_pass`` selects how the STC's targets are computed; without the STC (``beta`` 0: NCT, Joint,
    ER) no pass runs and no random stream is drawn either way, so an ER run is the same run under both
    values (``tests/continual/test_context_options.py`` trains both and compares every number and weight).
    """
    method = config.get("method")
    if not isinstance(method, dict) or method.get("beta", 0) > 0 or "stc_pass" not in method:
        return config
    return {**config, "method": {k: v for k, v in method.items() if k != "stc_pass"}}


def _method(name: str, **kw: Any) -> MethodConfig:
    return MethodConfig(name=name, **kw)


#: The methods of paper Table 2 and Table 5 as configurations of the one trainer.
METHODS: dict[str, MethodConfig] = {
    "nct": _method("nct"),
    "joint": _method("joint", joint=True),
    # ER and ContextDepth are the working and the context model of ONE run (replay + EMA, no STC).
    "er": _method("er", replay=True, context_model=True, evaluate=("working", "context"), report="working"),
    "contextdepth": _method(
        "contextdepth", replay=True, context_model=True, evaluate=("working", "context"), report="context"
    ),
    "monodepthcl": _method(
        "monodepthcl", replay=True, context_model=True, beta=0.1, evaluate=("working", "context")
    ),
    "monodepthcl-nocrop": _method(
        "monodepthcl-nocrop",
        replay=True,
        context_model=True,
        beta=0.1,
        stc_crop=False,
        evaluate=("working", "context"),
    ),
    "monodepthcl-nowarmup-nocrop": _method(
        "monodepthcl-nowarmup-nocrop",
        replay=True,
        context_model=True,
        beta=0.1,
        stc_crop=False,
        stc_warmup=False,
        evaluate=("working", "context"),
    ),
}


def _preset_tiny() -> dict[str, Any]:
    # The recipe of benchmarks/learnability.py (the model side in models/presets.py); how each value was
    # chosen and what it measured: docs/learnability.md. lr 3e-4 with a 50-step warm-up shortens the
    # inverted-depth phases seen at 1e-4; scale-normalised depth (harmonic mean 3 m) brought nyuv2 alone below
    # its bar; weight decay (Adam's L2; not in the paper) closes Joint's generalisation gap on the nyuv2 test
    # rooms.
    return {
        "data": {"n_train_sequences": 12, "n_test_sequences": 4, "n_val_sequences": 4, "frames": 30},
        "train": {
            "epochs_per_task": 12,
            "lr": 3e-4,
            "warmup_steps": 50,
            "depth_scale": 3.0,
            "weight_decay": 3e-4,
        },
        "method": {"ema_horizon": 0.67},
        "checkpoint_every": 200,
    }


def _preset_tiny_paper_regime() -> dict[str, Any]:
    # The tiny recipe in the paper's replay regime (issue 20, docs/regime.md; `python benchmarks/regime.py
    # --presets` prints the table). 18 training sequences per task (tiny's 12 plus 6: the first 12 files are
    # tiny's) for 8 epochs keep tiny's 504 steps per task; a buffer of 8 (≈ paper 200) holds 0.40 % of the
    # training data (paper 0.42 %) and replays each slot 504 times per task (paper 1,200); nu = 1 gives 504
    # context-model updates per task (paper 1,500). The EMA horizon is 0.1 of a task, not the paper's 0.67:
    # chosen on validation (docs/regime.md, 2026-12-23) because this student is still improving fast at the
    # end of a task, and at 0.67 its teacher lags it by up to 0.049 abs_rel on earlier tasks (0.1: <= 0.004).
    # The STC's working-model targets come from the authors' memory-only pass (errata 29): validation did
    # not show it hurts beyond seed noise; their context-model BatchNorm in train mode (errata 27) did, so
    # that stays "eval". stc_pass changes nothing for methods without the STC (beta = 0).
    p = _preset_tiny()
    p["data"] = {**p["data"], "n_train_sequences": 18}
    p["train"] = {**p["train"], "epochs_per_task": 8}
    p["method"] = {**p["method"], "buffer_size": 8, "nu": 1.0, "ema_horizon": 0.1, "stc_pass": "memory"}
    return p


def _preset_smoke() -> dict[str, Any]:
    return {
        "data": {"n_train_sequences": 2, "n_test_sequences": 1, "n_val_sequences": 1, "frames": 6},
        "train": {"epochs_per_task": 2, "steps_per_epoch": 2, "batch_size": 2, "memory_batch_size": 2},
        "method": {"buffer_size": 4, "ema_horizon": 0.67, "nu": 0.5},
        "eval": {"batch_size": 4},
        "checkpoint_every": 3,
    }


def _preset_paper() -> dict[str, Any]:
    # Supplementary: 12,000 / 600 samples per task, 20 epochs, lr 1e-4 decayed x0.1 after 15, batch 8 + 8.
    return {"train": {"epochs_per_task": 20}, "method": {"alpha": 0.999, "nu": 0.05}}


PRESETS = {
    "smoke": _preset_smoke,
    "tiny": _preset_tiny,
    "tiny-paper-regime": _preset_tiny_paper_regime,
    "paper": _preset_paper,
}
#: The network preset of a run preset (``models.presets``), where it is not the run preset's own name.
MODEL_PRESET = {"tiny-paper-regime": "tiny"}


def model_preset(preset: str) -> ModelConfig:
    """The network configuration of run preset ``preset``."""
    return get_preset(MODEL_PRESET.get(preset, preset))


#: ``minidepthcl pretrain``: self-supervised training on the playground domain, per preset (applied on top of
#: the preset, before the user's --set; the command also starts from random weights, ``cli.cmd_pretrain``).
#: Its weights are the ImageNet analogue (models/pretrained.py).
PRETRAIN: dict[str, dict[str, Any]] = {
    "smoke": {"data": {"tasks": [PRETRAIN_DOMAIN], "n_val_sequences": 0}},
    "tiny": {
        # minidepthcl/assets/playground-tiny.pt (docs/pretraining.md; trained before the tiny
        # recipe had scale-normalised depth and weight decay: both off here, so that the command still
        # reproduces those weights)
        "data": {
            "tasks": [PRETRAIN_DOMAIN],
            "n_train_sequences": 64,
            "n_test_sequences": 4,
            "n_val_sequences": 0,
            "frames": 30,
        },
        "train": {"epochs_per_task": 12, "depth_scale": 0.0, "weight_decay": 0.0},
    },
    "paper": {"data": {"tasks": [PRETRAIN_DOMAIN], "n_train_sequences": 400, "frames": 32}},
}


def build_config(
    preset: str = "tiny",
    method: str = "nct",
    overrides: dict[str, Any] | None = None,
    sets: list[str] | None = None,
) -> RunConfig:
    """Preset, then method, then a config dict (``--config``), then ``--set key=value`` strings."""
    if preset not in PRESETS:
        raise ConfigError(f"preset: unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    if method not in METHODS:
        raise ConfigError(f"method: unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    cfg = RunConfig(preset=preset, model=model_preset(preset), method=dataclasses.replace(METHODS[method]))
    # presets set hyper-parameters (sizes, budgets, EMA horizon), never a method's switches
    apply_dict(cfg, PRESETS[preset]())
    if overrides:
        apply_dict(cfg, overrides)
    for item in sets or []:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError(f"--set: expected key=value, got {item!r}")
        apply_dict(cfg, _nest(key.strip(), _parse_value(raw.strip())))
    validate(cfg)
    return cfg


def _nest(key: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _parse_value(raw: str) -> Any:
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw  # a bare string such as cpu or zeros


def apply_dict(obj: Any, values: dict[str, Any], prefix: str = "") -> Any:
    """Set dataclass fields from a nested dict; unknown keys raise with the list of valid ones.

    Returns ``obj`` (updated in place) or, for a frozen dataclass such as ``ModelConfig``, a validated copy.
    """
    valid = {f.name: f for f in fields(obj)}
    changes: dict[str, Any] = {}
    for key, value in values.items():
        path = f"{prefix}{key}"
        if key not in valid and path in MOVED_KEYS:
            raise ConfigError(f"config key {path!r} moved: it is {MOVED_KEYS[path]!r} now")
        if key not in valid:
            raise ConfigError(f"unknown config key {path!r}; valid keys here: {', '.join(sorted(valid))}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: expected a section (dict), got {value!r}")
            changes[key] = apply_dict(current, value, prefix=f"{path}.")
        else:
            changes[key] = _coerce(path, current, value)
    if type(obj).__dataclass_params__.frozen:
        try:
            return dataclasses.replace(obj, **changes)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None
    for key, value in changes.items():
        setattr(obj, key, value)
    return obj


def _coerce(path: str, current: Any, value: Any) -> Any:
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if isinstance(current, int) and not isinstance(current, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if isinstance(current, tuple):
        if isinstance(value, str):
            value = [v for v in value.split(",") if v]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        return tuple(value)
    if isinstance(current, str) and not isinstance(value, str):
        raise ConfigError(f"{path}: expected a string, got {value!r}")
    return value


def resolve_tasks(tasks: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """A sequence name (``cude4``, ``cude5``, ``cude4-swapped``) or a list / comma list of domains."""
    if isinstance(tasks, str):
        if tasks in SEQUENCES:
            return SEQUENCES[tasks]
        tasks = [t for t in tasks.split(",") if t]
    out = tuple(tasks)
    if len(out) == 1 and out[0] in SEQUENCES:
        return SEQUENCES[out[0]]
    for t in out:
        if t not in DOMAINS:
            raise ConfigError(
                f"tasks: unknown domain {t!r}; valid: sequences {', '.join(SEQUENCES)} or domains "
                f"{', '.join(DOMAINS)}"
            )
    if not out:
        raise ConfigError("tasks: expected at least one task")
    return out


def _one_of(values: tuple[str, ...]) -> str:
    return f"one of {', '.join(repr(v) for v in values)}"


def validate(cfg: RunConfig) -> None:
    """Reject values the trainer cannot run with, naming the key."""
    cfg.data.tasks = resolve_tasks(cfg.data.tasks)
    checks = [
        ("data.n_train_sequences", cfg.data.n_train_sequences >= 1, "an integer >= 1"),
        ("data.n_test_sequences", cfg.data.n_test_sequences >= 1, "an integer >= 1"),
        ("data.n_val_sequences", cfg.data.n_val_sequences >= 0, "an integer >= 0 (0 = no validation split)"),
        ("data.frames", cfg.data.frames >= 3, "an integer >= 3 (triplets)"),
        ("train.epochs_per_task", cfg.train.epochs_per_task >= 1, "an integer >= 1"),
        ("train.steps_per_epoch", cfg.train.steps_per_epoch >= 0, "an integer >= 0"),
        ("train.batch_size", cfg.train.batch_size >= 1, "an integer >= 1"),
        ("train.memory_batch_size", cfg.train.memory_batch_size >= 0, "an integer >= 0"),
        # Adam moves every weight by about lr per step: beyond 1 a run diverges in its first steps
        ("train.lr", 0 < cfg.train.lr <= 1, "a number in (0, 1] (Adam's step size)"),
        ("train.pose_lr_scale", cfg.train.pose_lr_scale > 0, "a number > 0"),
        ("train.lr_decay_at", 0 < cfg.train.lr_decay_at <= 1, "a fraction in (0, 1]"),
        ("train.lr_decay", 0 < cfg.train.lr_decay <= 1, "a factor in (0, 1]"),
        ("train.warmup_steps", cfg.train.warmup_steps >= 0, "an integer >= 0"),
        ("train.weight_decay", cfg.train.weight_decay >= 0, "a number >= 0 (Adam's L2 coefficient)"),
        ("train.grad_clip", cfg.train.grad_clip >= 0, "a number >= 0"),
        ("train.rho", 0 <= cfg.train.rho <= 1, "a number in [0, 1]"),
        ("train.smoothness_weight", cfg.train.smoothness_weight >= 0, "a number >= 0"),
        ("train.depth_scale", cfg.train.depth_scale >= 0, "0 (off) or a depth > 0 in metres"),
        ("train.min_depth", 0 < cfg.train.min_depth < cfg.train.max_depth, "0 < min_depth < max_depth"),
        ("train.padding", cfg.train.padding in ("zeros", "border"), "'zeros' or 'border'"),
        ("train.amp", cfg.train.amp in ("off", "bf16", "fp16"), "'off', 'bf16' or 'fp16'"),
        ("method.buffer_size", cfg.method.buffer_size >= 0, "an integer >= 0"),
        ("method.alpha", 0 <= cfg.method.alpha <= 1, "a number in [0, 1]"),
        ("method.nu", 0 < cfg.method.nu <= 1, "a probability in (0, 1]"),
        ("method.ema_horizon", cfg.method.ema_horizon >= 0, "a number >= 0"),
        ("method.beta", cfg.method.beta >= 0, "a number >= 0"),
        ("method.context_bn", cfg.method.context_bn in CONTEXT_BN, _one_of(CONTEXT_BN)),
        ("method.stc_pass", cfg.method.stc_pass in STC_PASS, _one_of(STC_PASS)),
        (
            "method.report",
            cfg.method.report in cfg.method.evaluate,
            f"one of method.evaluate {cfg.method.evaluate}",
        ),
        ("eval.batch_size", cfg.eval.batch_size >= 1, "an integer >= 1"),
        ("checkpoint_every", cfg.checkpoint_every >= 1, "an integer >= 1"),
        ("seed", cfg.seed >= 0, "an integer >= 0"),
        ("data.render_seed", cfg.data.render_seed >= 0, "an integer >= 0"),
        ("threads", cfg.threads >= 0, "an integer >= 0 (0 = torch's default)"),
        ("device", cfg.device == "cpu" or cfg.device.startswith("cuda"), "'cpu' or 'cuda[:N]'"),
    ]
    for key, ok, expected in checks:
        if not ok:
            raise ConfigError(f"{key}: expected {expected}")
    _validate_real(cfg)
    for m in cfg.method.evaluate:
        if m not in ("working", "context"):
            raise ConfigError(f"method.evaluate: unknown model {m!r}; valid: working, context")
    if "context" in cfg.method.evaluate and not cfg.method.context_model:
        raise ConfigError("method.evaluate: 'context' needs method.context_model = true")
    if cfg.method.beta > 0 and not (cfg.method.replay and cfg.method.context_model):
        raise ConfigError("method.beta: STC (beta > 0) needs method.replay and method.context_model")
    if cfg.method.replay and cfg.method.buffer_size < 1:
        raise ConfigError("method.buffer_size: replay needs a buffer of at least 1 sample")
    _validate_diagnostics(cfg)


def _validate_diagnostics(cfg: RunConfig) -> None:
    d = cfg.diagnostics
    if d.oracle_pose not in ORACLE_POSE:
        raise ConfigError(
            f"diagnostics.oracle_pose: expected one of {', '.join(repr(o) for o in ORACLE_POSE)}"
        )
    for key, on in (("oracle_pose", d.oracle_pose != "off"), ("oracle_depth", d.oracle_depth)):
        if on and cfg.method.replay:
            raise ConfigError(
                f"diagnostics.{key}: needs the ground truth of every row, and the replay buffer keeps none: "
                "use a method without replay (nct, joint)"
            )
    if cfg.train.depth_scale > 0 and d.oracle_pose in ("pose", "translation"):
        raise ConfigError(
            "diagnostics.oracle_pose: the ground-truth translation is metric and scale-normalised depth "
            "(train.depth_scale > 0) has no metric scale; use oracle_pose 'rotation' or depth_scale 0"
        )
    if d.oracle_depth and d.oracle_pose != "off":
        raise ConfigError(
            "diagnostics.oracle_pose: diagnostics.oracle_depth trains no pose; leave oracle_pose 'off'"
        )


REAL_KEYS = ("domain", "root", "train_split", "test_split", "options")


def _validate_real(cfg: RunConfig) -> None:
    if not cfg.data.real:
        return
    for i, entry in enumerate(cfg.data.real):
        if not isinstance(entry, dict):
            raise ConfigError(
                f"data.real[{i}]: expected a dict with keys {', '.join(REAL_KEYS)}, got {entry!r}"
            )
        unknown = sorted(set(entry) - set(REAL_KEYS))
        missing = [k for k in ("domain", "root", "train_split", "test_split") if k not in entry]
        if unknown or missing:
            raise ConfigError(
                f"data.real[{i}]: unknown keys {unknown}, missing keys {missing}; valid keys: "
                f"{', '.join(REAL_KEYS)}"
            )
        if entry["domain"] not in DOMAINS:
            raise ConfigError(
                f"data.real[{i}].domain: unknown domain {entry['domain']!r}; valid: {', '.join(DOMAINS)}"
            )
        if not isinstance(entry.get("options", {}), dict):
            raise ConfigError(f"data.real[{i}].options: expected a dict of adapter options")
    cfg.data.tasks = tuple(e["domain"] for e in cfg.data.real)


def parse_real_task(spec: str) -> dict[str, Any]:
    """``DOMAIN=ROOT:TRAIN_SPLIT[:TEST_SPLIT]`` (the CLI form) -> a ``data.real`` entry.

    Without ``TEST_SPLIT`` the train split's file name with ``train`` replaced by ``test`` is used (the
    authors' ``kitti_train_cl.txt`` / ``kitti_test_cl.txt`` naming); a ``.json`` split file (DDAD's
    ``ddad_cl.json``) holds both splits and is used for both.
    """
    domain, sep, rest = spec.partition("=")
    parts = rest.split(":")
    if not sep or len(parts) not in (2, 3) or not all(parts):
        raise ConfigError(f"--tasks: expected DOMAIN=ROOT:TRAIN_SPLIT[:TEST_SPLIT], got {spec!r}")
    train = parts[1]
    test = (
        parts[2] if len(parts) == 3 else str(Path(train).with_name(Path(train).name.replace("train", "test")))
    )
    if test == train and Path(train).suffix != ".json":
        raise ConfigError(f"--tasks: cannot derive the test split from {train!r}; give it as a third field")
    return {"domain": domain, "root": parts[0], "train_split": train, "test_split": test, "options": {}}


def upgrade_saved(values: dict[str, Any]) -> dict[str, Any]:
    """A configuration saved by :func:`to_dict`, perhaps by an earlier version, with every key of
    :data:`MOVED_KEYS` at its new place (a new dict; ``values`` is left as it is)."""
    out = copy.deepcopy(values)
    for old, new in MOVED_KEYS.items():
        (old_section, old_key), (new_section, new_key) = old.split("."), new.split(".")
        section = out.get(old_section)
        if isinstance(section, dict) and old_key in section:
            out.setdefault(new_section, {})[new_key] = section.pop(old_key)
    return out


def from_dict(values: dict[str, Any]) -> RunConfig:
    """The configuration saved by :func:`to_dict` (in results.json and checkpoints), validated again."""
    values = upgrade_saved(values)
    preset = values.get("preset", "tiny")
    cfg = RunConfig(preset=preset, model=model_preset(preset) if preset in PRESETS else ModelConfig())
    cfg = apply_dict(cfg, values)
    validate(cfg)
    return cfg


def to_dict(cfg: RunConfig) -> dict[str, Any]:
    """JSON-ready nested dict (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def config_differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, value in a, value in b)`` of every leaf where two :func:`to_dict` configs differ, in
    key order; a key missing on one side has the value ``"<missing>"`` there."""
    out = []
    for key in sorted(set(a) | set(b), key=lambda k: (k not in a, list(a).index(k) if k in a else 0)):
        va, vb = a.get(key, "<missing>"), b.get(key, "<missing>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += config_differences(va, vb, f"{prefix}{key}.")
        elif va != vb:
            out.append((f"{prefix}{key}", va, vb))
    return out
