"""Run every notebook and write the executed copy, with its outputs and figures, to docs/notebooks/.

    python notebooks/render.py            # all of them
    python notebooks/render.py 03-urban   # one

The notebooks here are committed without outputs (they run in the tests); the copies in
``docs/notebooks/`` are the rendered ones, committed deliberately, for a reader who wants
to see the figures without running anything. Each copy records in its metadata when it was
run and with which avoidopt; ``tests/test_notebooks.py`` fails when a copy's code is no
longer its notebook's. Needs the ``notebooks`` or ``dev`` extra (nbclient, ipykernel).
"""

from __future__ import annotations

import datetime
import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "docs" / "notebooks"


def render(path: Path) -> Path:
    """Execute ``path`` in its folder and write the copy with outputs; the copy's path."""
    import avoidopt

    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    nb.metadata["avoidopt"] = {
        "rendered": datetime.date.today().isoformat(),
        "version": avoidopt.__version__,
        "source": f"notebooks/{path.name}",
    }
    OUT.mkdir(parents=True, exist_ok=True)
    target = OUT / path.name
    tmp = target.with_suffix(".tmp")
    nbformat.write(nb, tmp)
    tmp.replace(target)
    return target


def main(names: list[str]) -> None:
    """Render the notebooks named (stems), or all of them."""
    paths = sorted(HERE.glob("*.ipynb"))
    if names:
        paths = [p for p in paths if p.stem in names]
    for path in paths:
        print(f"{path.name} -> {render(path).relative_to(HERE.parent)}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
