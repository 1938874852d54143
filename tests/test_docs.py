"""The Python guide's snippets run, in order, as a reader would paste them."""

import re

from tests.conftest import ROOT

GUIDE = ROOT / "docs" / "guide" / "python.md"


def snippets(text: str) -> list[str]:
    """The page's ``python`` code blocks, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_every_python_guide_snippet_runs_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = snippets(GUIDE.read_text(encoding="utf-8"))
    assert len(blocks) >= 9  # load, edit, solve, table, save, verify, plot, move, extend
    scope: dict = {}
    for k, code in enumerate(blocks):
        try:
            exec(compile(code, f"{GUIDE.name} snippet {k + 1}", "exec"), scope)  # noqa: S102
        except Exception as exc:
            raise AssertionError(f"snippet {k + 1} failed:\n{code}") from exc
    assert (tmp_path / "results" / "wider" / "result.json").is_file()
    assert (tmp_path / "wider.png").stat().st_size > 10_000
    assert scope["cert"]["passed"] and scope["sol"].is_feasible
    assert scope["high"].is_feasible and scope["high"].x[-1, 2] >= 320.0 - 1e-4
