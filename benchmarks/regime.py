"""The replay regime of a configuration next to the paper's (issue 20): samples, steps, buffer share, replays
per slot, context-model updates and EMA lag (``minidepthcl.regime``).

    python benchmarks/regime.py --preset tiny --buffers 50 200           # paper | this configuration
    python benchmarks/regime.py --preset tiny --set method.nu=1.0
    python benchmarks/regime.py --presets                               # paper | tiny | tiny-paper-regime

Nothing is trained or rendered: the numbers follow from the configuration (``--set`` as for ``train``).
"""

from __future__ import annotations

import argparse
import sys

from minidepthcl.config import build_config
from minidepthcl.errors import MiniDepthCLError
from minidepthcl.paper_tables import PAPER_BUFFERS, equivalent_buffer
from minidepthcl.regime import PAPER, ratios_to_paper, regime_of, regime_table


def presets_table() -> str:
    """paper | ``tiny`` at the paper's literal buffer counts | ``tiny-paper-regime`` at the paper's buffers
    translated by share of the training data (2 / 8 / 21), with each ratio to the paper's."""
    tiny = regime_of(build_config("tiny", "monodepthcl"), PAPER_BUFFERS)
    cfg = build_config("tiny-paper-regime", "monodepthcl")
    regime = regime_of(cfg, tuple(equivalent_buffer(p, cfg) for p in PAPER_BUFFERS))
    lines = [regime_table({"paper": PAPER, "tiny": tiny, "tiny-paper-regime": regime}), ""]
    lines.append("| ratio to the paper's | tiny | tiny-paper-regime |")
    lines.append("|---|---|---|")
    rt, rp = ratios_to_paper(tiny), ratios_to_paper(regime)
    lines += [f"| {k} | {rt[k]:.2f} | {rp[k]:.2f} |" for k in rp]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="tiny")
    p.add_argument("--method", default="monodepthcl")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--buffers", type=int, nargs="+", help="buffer sizes (default: the config's)")
    p.add_argument("--presets", action="store_true", help="paper | tiny | tiny-paper-regime")
    args = p.parse_args(argv)
    try:
        if args.presets:
            print(presets_table(), end="")
            return 0
        cfg = build_config(args.preset, args.method, sets=args.set)
        reg = regime_of(cfg, args.buffers)
        label = " ".join([args.preset, *(f"--set {s}" for s in args.set)])
        print(regime_table({"paper": PAPER, label: reg}), end="")
    except MiniDepthCLError as exc:
        print(f"regime: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
