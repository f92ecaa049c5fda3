"""The paper's experiments as data: which methods, buffers and task sequence each table ran, and its numbers.

``minidepthcl reproduce --experiment NAME`` runs one of :data:`EXPERIMENTS` on any preset. Buffer sizes are
given in the paper's units (50 / 200 / 500 slots for 48,000 training samples in CUDE-4) and translated to the
preset's data by the buffer's **share of all training samples** (:func:`equivalent_buffer`), the first ratio
of the paper's regime that a scaled-down benchmark must keep (docs/paper-tables.md). The paper's own numbers
(:data:`PAPER`) are printed next to each comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

from minidepthcl.config import RunConfig
from minidepthcl.errors import ConfigError

#: Supplementary: "we fix the training set size to 12,000 images ... for each task".
PAPER_TRAIN_SAMPLES_PER_TASK = 12_000
#: The buffer sizes of the paper's Table 2.
PAPER_BUFFERS = (50, 200, 500)


@dataclass(frozen=True)
class Experiment:
    """One table of the paper.

    Attributes:
        table: where it is in the paper.
        methods: ``reproduce --methods`` (``er`` also gives the ContextDepth row).
        paper_buffers: the paper's buffer sizes, translated to the preset by :func:`equivalent_buffer`.
        tasks: the task sequence (a key of ``config.SEQUENCES``).
        sets: extra ``--set`` overrides of every run (before the user's own).
    """

    table: str
    methods: tuple[str, ...]
    paper_buffers: tuple[int, ...]
    tasks: str
    sets: tuple[str, ...] = ()


EXPERIMENTS: dict[str, Experiment] = {
    "table2": Experiment(
        "Table 2, Figs. 4-5", ("joint", "nct", "er", "monodepthcl"), (50, 200, 500), "cude4"
    ),
    "table3": Experiment(
        "Table 3 (learned intrinsics)",
        ("joint", "nct", "monodepthcl"),
        (200,),
        "cude4",
        ("model.learn_intrinsics=true",),
    ),
    "table4": Experiment(
        "Table 4 (STC ablations)",
        ("monodepthcl", "monodepthcl-nocrop", "monodepthcl-nowarmup-nocrop"),
        (200,),
        "cude4",
    ),
    "table6": Experiment("Table 6 (CUDE-5)", ("joint", "nct", "er", "monodepthcl"), (200,), "cude5"),
    "table7": Experiment(
        "Table 7 (CUDE-5, learned intrinsics)",
        ("joint", "nct", "monodepthcl"),
        (200,),
        "cude5",
        ("model.learn_intrinsics=true",),
    ),
    "table8": Experiment("Table 8 (nyuv2 last)", ("nct", "monodepthcl"), (50, 200, 500), "cude4-swapped"),
}

_COLS = [(s, m) for s in ("final", "overall", "spto") for m in ("abs_rel", "rmse", "a1")]


def _row(*values: float | None) -> dict[tuple[str, str], float | None]:
    """Nine Table-2 cells (mu_final, mu_overall, SPTO x abs_rel, RMSE, a1); three values = mu_final only."""
    padded = list(values) + [None] * (9 - len(values))
    return dict(zip(_COLS, padded))


#: The paper's numbers: ``PAPER[experiment][(paper buffer or "--", row label)]`` -> cells, as printed.
PAPER: dict[str, dict[tuple[str, str], dict[tuple[str, str], float | None]]] = {
    "table2": {
        ("--", "Joint"): _row(0.177, 5.408, 0.759),
        ("--", "NCT"): _row(0.272, 7.397, 0.639, 0.315, 8.253, 0.580, 0.238, 6.313, 0.648),
        ("50", "ER"): _row(0.289, 7.421, 0.619, 0.310, 7.770, 0.580, 0.266, 6.422, 0.625),
        ("50", "ContextDepth"): _row(0.274, 7.310, 0.631, 0.290, 7.669, 0.594, 0.242, 6.287, 0.644),
        ("50", "MonoDepthCL"): _row(0.249, 6.774, 0.647, 0.265, 7.168, 0.618, 0.237, 5.987, 0.652),
        ("200", "ER"): _row(0.248, 6.995, 0.666, 0.238, 6.852, 0.679, 0.228, 6.047, 0.673),
        ("200", "ContextDepth"): _row(0.286, 7.177, 0.644, 0.296, 7.368, 0.621, 0.265, 6.271, 0.644),
        ("200", "MonoDepthCL"): _row(0.228, 6.583, 0.673, 0.237, 6.753, 0.663, 0.223, 5.832, 0.676),
        ("500", "ER"): _row(0.261, 6.879, 0.680, 0.236, 6.586, 0.691, 0.242, 6.033, 0.678),
        ("500", "ContextDepth"): _row(0.252, 6.695, 0.677, 0.239, 6.585, 0.677, 0.242, 5.932, 0.672),
        ("500", "MonoDepthCL"): _row(0.228, 6.278, 0.693, 0.219, 6.239, 0.701, 0.222, 5.573, 0.693),
    },
    "table3": {
        ("--", "Joint"): _row(0.180, 5.455, 0.752),
        ("--", "NCT"): _row(0.264, 7.280, 0.640),
        ("200", "MonoDepthCL"): _row(0.252, 7.237, 0.663),
    },
    # Rows: no crop and no warm-up / no crop with warm-up / both (= MonoDepthCL of Table 2).
    "table4": {
        ("200", "monodepthcl-nowarmup-nocrop"): _row(
            0.306, 7.679, 0.625, 0.333, 8.187, 0.597, 0.290, 6.837, 0.621
        ),
        ("200", "monodepthcl-nocrop"): _row(0.237, 6.623, 0.669, 0.239, 6.707, 0.663, 0.231, 5.869, 0.669),
        ("200", "MonoDepthCL"): _row(0.228, 6.583, 0.673, 0.237, 6.753, 0.663, 0.223, 5.832, 0.676),
    },
    "table6": {
        ("--", "Joint"): _row(0.182, 7.413, 0.755),
        ("--", "NCT"): _row(0.316, 9.966, 0.631, 0.317, 8.788, 0.597, 0.255, 7.571, 0.640),
        ("200", "ER"): _row(0.289, 9.618, 0.637, 0.264, 7.782, 0.649, 0.255, 7.388, 0.637),
        ("200", "ContextDepth"): _row(0.293, 9.666, 0.635, 0.282, 8.026, 0.631, 0.264, 7.439, 0.631),
        ("200", "MonoDepthCL"): _row(0.246, 8.626, 0.664, 0.242, 7.353, 0.656, 0.237, 6.773, 0.655),
    },
    "table7": {
        ("--", "Joint"): _row(0.185, 7.699, 0.751),
        ("--", "NCT"): _row(0.315, 9.868, 0.614),
        ("200", "MonoDepthCL"): _row(0.252, 7.237, 0.663),
    },
    "table8": {
        ("--", "NCT"): _row(0.512, 12.930, 0.318, 0.364, 11.008, 0.525, 0.328, 9.542, 0.350),
        ("50", "MonoDepthCL"): _row(0.303, 8.595, 0.543, 0.255, 8.618, 0.637, 0.255, 8.266, 0.604),
        ("200", "MonoDepthCL"): _row(0.260, 7.544, 0.633, 0.268, 8.561, 0.655, 0.255, 8.160, 0.664),
        ("500", "MonoDepthCL"): _row(0.225, 6.795, 0.672, 0.209, 7.592, 0.704, 0.208, 7.419, 0.704),
    },
}


def experiment(name: str) -> Experiment:
    """The experiment called ``name``, or a :class:`ConfigError` that lists the valid names."""
    if name not in EXPERIMENTS:
        raise ConfigError(f"--experiment: unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def training_samples(cfg: RunConfig) -> int | None:
    """Training triplets of the whole sequence of a synthetic config; None for real data (the paper's sizes).

    A synthetic sequence of ``frames`` frames gives ``frames - 2`` triplets (data/synthetic.py).
    """
    if cfg.data.real:
        return None
    return len(cfg.data.tasks) * cfg.data.n_train_sequences * (cfg.data.frames - 2)


def equivalent_buffer(paper_size: int, cfg: RunConfig) -> int:
    """The buffer that holds the same share of all training samples as ``paper_size`` does in the paper.

    The paper's buffers hold ``paper_size / (12,000 x n_tasks)`` of the training data (200 slots: 0.42 % of
    CUDE-4); the same share of this config's samples, rounded, at least 1. Real data: the paper's size.
    """
    n = training_samples(cfg)
    if n is None:
        return paper_size
    share = paper_size / (PAPER_TRAIN_SAMPLES_PER_TASK * len(cfg.data.tasks))
    return max(1, round(share * n))


def buffer_label(size: int, paper_size: int | str) -> str:
    """``"6 (≈ paper 200)"``: a buffer as a count and as the paper's equivalent (``"50, 200"`` where one count
    stands for several of the paper's sizes), for every table."""
    return f"{size} (≈ paper {paper_size})"


def run_buffer_label(cfg: RunConfig) -> str:
    """The buffer of a run as a count and as the paper's equivalent, for report tables.

    ``"8 (≈ paper 200)"`` where :func:`equivalent_buffer` maps one of the paper's sizes to this count, else
    the unrounded equivalent (``"200 (≈ paper 7,143)"`` for ``tiny``'s 1,344 samples); real data holds the
    paper's own sizes, so its label is the count alone.
    """
    size, n = cfg.method.buffer_size, training_samples(cfg)
    if n is None:
        return str(size)
    sizes = [p for p in PAPER_BUFFERS if equivalent_buffer(p, cfg) == size]
    if sizes:
        return buffer_label(size, ", ".join(map(str, sizes)))
    return buffer_label(size, f"{size * PAPER_TRAIN_SAMPLES_PER_TASK * len(cfg.data.tasks) / n:,.0f}")


def paper_table(name: str) -> str:
    """Markdown of the paper's numbers for experiment ``name`` (the rows it reports)."""
    head = "| Buffer (paper) | Method | " + " | ".join(f"{s} {m}" for s, m in _COLS) + " |"
    lines = [f"Paper, {EXPERIMENTS[name].table}:", "", head, "|---" * (len(_COLS) + 2) + "|"]
    for (buffer, label), cells in PAPER[name].items():
        vals = ["--" if cells[c] is None else f"{cells[c]:.3f}" for c in _COLS]
        lines.append(f"| {buffer} | {label} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"
