"""How well did a run with learned intrinsics (paper Tables 3 and 7) recover each domain's camera?

For every task of a run directory (``minidepthcl train --set model.learn_intrinsics=true``), with the final
weights of ``--model`` (working by default), on the test triplets of that task's synthetic domain: the median
relative focal error, the median principal-point error in pixels, and the mean learned and true ``fx, fy, cx,
cy`` (``minidepthcl/evaluation/intrinsics.py`` defines them). ``reproduce --experiment table3`` (and
``table7``) puts the working model's report of every run into its comparison by itself; this tool is for one
run, or for the context model.

    python benchmarks/intrinsics_error.py runs/table3/monodepthcl-buffer8-seed0 [--model context]

Writes ``intrinsics.json`` and ``intrinsics.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import sys

from minidepthcl.diagnostics import INTRINSICS, diagnostic_parser, intrinsics_report, run_diagnostic
from minidepthcl.report.intrinsics import run_markdown


def main(argv: list[str] | None = None) -> int:
    args = diagnostic_parser(__doc__).parse_args(argv)
    return run_diagnostic(
        args, INTRINSICS, lambda run, model: intrinsics_report(run, model, args.data_root), run_markdown
    )


if __name__ == "__main__":
    sys.exit(main())
