"""The house: no import cycles, rooms small enough to read whole, a verifier on its own.

The checks take a package folder, so that each is also shown failing on a small package
made to break it.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "avoidopt"


MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 120


def _modules(root: Path = ROOT) -> dict[str, Path]:
    out = {}
    for f in root.rglob("*.py"):
        parts = f.relative_to(root.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Every avoidopt module each module imports, at module level or inside functions.

    ``from package import name`` depends on the package's ``__init__`` unless ``name`` is
    a submodule; ``import package.module`` on the module only (that the package's
    ``__init__`` runs first is Python's doing, not a dependency back).
    """
    edges: dict[str, set[str]] = {}
    for name, f in mods.items():
        targets = set()
        for node in ast.walk(ast.parse(f.read_text())):
            found = []
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in mods
                         else node.module for a in node.names]
            for t in found:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name:
                    targets.add(t)
        edges[name] = targets
    return edges


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each back edge a depth-first walk of the graph meets."""
    state: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                found.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    return found


def _oversized(mods: dict[str, Path]) -> list[str]:
    """Modules over :data:`MAX_MODULE_LINES` lines, functions over :data:`MAX_FUNCTION_LINES`."""
    out = []
    for name, f in sorted(mods.items()):
        text = f.read_text()
        if (n := len(text.splitlines())) > MAX_MODULE_LINES:
            out.append(f"{name}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    out.append(f"{name}.{node.name}: {n} lines")
    return out


def test_no_import_cycles():
    cycles = _cycles(_imports(_modules()))
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


ORCHESTRATOR_MAX_LINES = 300
"""``problem.py`` holds the solves only; the model's state is ``compiled.py``'s."""


def test_no_module_or_function_too_long_to_read_whole():
    assert not _oversized(_modules())
    assert len((ROOT / "problem.py").read_text().splitlines()) <= ORCHESTRATOR_MAX_LINES


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_the_checks_fail_on_a_package_made_to_break_them(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    root = _package(tmp_path, {
        # the cycle that hid here: a package's __init__ importing a module that imports
        # a name back from that __init__, one of them inside a function
        "__init__.py": "from pkg.solver import register\n__version__ = '1'\n",
        "solver.py": "def register():\n    from pkg import __version__\n",
        "sub/__init__.py": "",
        "sub/a.py": "import pkg.sub.b\n",
        "sub/b.py": "from pkg.sub import a\n",
        "big.py": "x = 1\n" * (MAX_MODULE_LINES + 1),
        "long.py": f"def f():\n{body}\n",
    })
    mods = _modules(root)
    cycles = {" -> ".join(c) for c in _cycles(_imports(mods))}
    assert cycles == {"pkg -> pkg.solver -> pkg", "pkg.sub.a -> pkg.sub.b -> pkg.sub.a"}
    assert _oversized(mods) == [f"pkg.big: {MAX_MODULE_LINES + 1} lines",
                                f"pkg.long.f: {MAX_FUNCTION_LINES + 1} lines"]
    # a package's own __init__ run before its submodule is no dependency back
    ok = _package(tmp_path / "ok", {"__init__.py": "", "m.py": "import pkg.n\n", "n.py": ""})
    assert not _cycles(_imports(_modules(ok)))


def test_verifier_shares_nothing_with_the_optimiser():
    edges = _imports(_modules())
    banned = ("avoidopt.ocp", "avoidopt.nlp", "avoidopt.shapes", "avoidopt.problem",
              "avoidopt.aircraft.dynamics", "avoidopt.aircraft.simulate")
    for m, targets in edges.items():
        if m.startswith("avoidopt.verify"):
            assert not [t for t in targets if t.startswith(banned)], m
