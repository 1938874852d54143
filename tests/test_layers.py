"""The package's import graph: no cycles, and the verifier imports nothing of the optimiser."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "avoidopt"


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Every avoidopt module each module imports, at module level or inside functions."""
    edges: dict[str, set[str]] = {}
    for name, f in mods.items():
        targets = set()
        for node in ast.walk(ast.parse(f.read_text())):
            found = []
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for t in found:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                # importing a submodule runs its package __init__ first: not a dependency back
                if t and t != name and not name.startswith(t + "."):
                    targets.add(t)
        edges[name] = targets
    return edges


def test_no_import_cycles():
    edges = _imports(_modules())
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            assert state.get(t) != 1, "import cycle: " + " -> ".join(
                stack[stack.index(t):] + [t])
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)


def test_verifier_shares_nothing_with_the_optimiser():
    edges = _imports(_modules())
    banned = ("avoidopt.ocp", "avoidopt.nlp", "avoidopt.shapes", "avoidopt.problem",
              "avoidopt.aircraft.dynamics", "avoidopt.aircraft.simulate")
    for m, targets in edges.items():
        if m.startswith("avoidopt.verify"):
            assert not [t for t in targets if t.startswith(banned)], m
