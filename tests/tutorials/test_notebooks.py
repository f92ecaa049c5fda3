"""The tutorials run top to bottom, are committed with their outputs, and are linked from the README.

Every notebook is executed with nbclient in the ``small`` budget (``MINIDEPTHCL_TUTORIAL_BUDGET=small`` in
the kernel's environment: the smoke preset, seconds per training notebook), from a copy of ``tutorials/`` in
a temporary directory so that the committed outputs are left untouched. Any cell error fails the test. The
synthetic data is rendered into the usual cache (``$MINIDEPTHCL_DATA``, default ``~/.cache/minidepthcl/data``)
and reused by later runs.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TUTORIALS = REPO / "tutorials"
NOTEBOOKS = (
    "01_camera_and_view_synthesis.ipynb",
    "02_photometric_loss_and_automasking.ipynb",
    "03_monodepth_on_one_domain.ipynb",
    "04_continual_learning_and_forgetting.ipynb",
    "05_reproduce_the_paper_table.ipynb",
)
CELL_TIMEOUT_S = 300  # per cell; the small budget needs a few seconds


def _kernel_env() -> dict[str, str]:
    env = dict(os.environ)
    env["MINIDEPTHCL_TUTORIAL_BUDGET"] = "small"
    env["OMP_NUM_THREADS"] = "1"  # tiny tensors: one thread is fastest and leaves the other cores alone
    env["MKL_NUM_THREADS"] = "1"
    env.pop("MINIDEPTHCL_REPRODUCE_DIR", None)  # notebook 05 must not pick up a user's saved runs here
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    return env


def test_the_five_tutorials_exist():
    present = sorted(p.name for p in TUTORIALS.glob("*.ipynb"))
    assert present == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_in_the_small_budget(name, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    work = tmp_path / "tutorials"
    shutil.copytree(TUTORIALS, work)
    nb = nbformat.read(work / name, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(work)}},
    )
    client.execute(env=_kernel_env())  # raises CellExecutionError on the first failing cell
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_committed_with_outputs(name):
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(TUTORIALS / name, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{name}: no code cells"
    assert all(c.execution_count is not None for c in code), f"{name}: not executed top to bottom"
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"], f"{name}: committed with an error output"
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images, f"{name}: committed without figures (execute it with the full budget)"
    budget = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "budget: full" in budget, f"{name}: committed outputs are not from the full budget"


def test_readme_links_every_tutorial():
    readme = (REPO / "README.md").read_text()
    section = readme.split("## Tutorials", 1)
    assert len(section) == 2, "README.md has no '## Tutorials' section"
    links = re.findall(r"\]\((tutorials/[^)]+\.ipynb)\)", section[1])
    for name in NOTEBOOKS:
        assert f"tutorials/{name}" in links, f"README.md does not link tutorials/{name}"
        assert (REPO / "tutorials" / name).is_file()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-v"]))
