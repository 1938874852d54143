"""Every notebook runs top to bottom (nbclient), as a user would open it."""

import json

import nbformat
import pytest
from nbclient import NotebookClient

from tests.conftest import ROOT
from tests.experiments.test_fig12 import check_phenomenon

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

CHECKS = {"04-warm-starts-and-the-trap": ("fig12.to_json()", check_phenomenon)}
"""What a notebook computed (an expression in its kernel) and the test it must pass: the
notebook's own reproduction of Fig. 12 (drawn by the cell that makes it) is the one held to
the paper's phenomenon."""


def test_there_are_at_least_four_notebooks():
    assert len(NOTEBOOKS) >= 4
    assert set(CHECKS) <= {p.stem for p in NOTEBOOKS}  # a renamed notebook keeps its check


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path):
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
        "commit notebooks without outputs"
    checks = CHECKS.get(path.stem)
    if checks:  # one more cell prints what the notebook found, as JSON
        nb.cells.append(nbformat.v4.new_code_cell(
            f"import json; print(json.dumps({checks[0]}, default=float))"))
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors
    if checks:
        checks[1](json.loads("".join(o["text"] for o in nb.cells[-1].outputs
                                     if o.output_type == "stream" and o["name"] == "stdout")))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_rendered_copy_is_of_this_notebook(path):
    # docs/notebooks/ holds each notebook run with its outputs (notebooks/render.py): its
    # code must be the notebook's, so a changed notebook is rendered again
    copy = ROOT / "docs" / "notebooks" / path.name
    assert copy.is_file(), f"run python notebooks/render.py {path.stem}"
    nb, rendered = nbformat.read(path, as_version=4), nbformat.read(copy, as_version=4)
    assert [c.source for c in nb.cells] == [c.source for c in rendered.cells], \
        f"docs/notebooks/{path.name} is stale: run python notebooks/render.py {path.stem}"
    code = [c for c in rendered.cells if c.cell_type == "code"]
    assert all(c.get("outputs") is not None for c in code) and any(c.outputs for c in code)
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    assert rendered.metadata["avoidopt"]["source"] == f"notebooks/{path.name}"
