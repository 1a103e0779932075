"""The package's shape: module sizes and an import graph without circles."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ergosense"
MAX_LINES, MAX_CORE_LINES = 600, 450


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imported(name: str, path: Path, modules: dict) -> set[str]:
    """The package modules ``name`` imports at import time (statements at module level, not
    under ``if TYPE_CHECKING``), each resolved to the module it names (``from .x import y``:
    ``x.y`` where that is a module, else ``x``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            base = (f"{base}.{node.module}" if node.module else base) if node.level \
                else node.module
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                       for a in node.names]
        else:
            continue
        out |= {t for t in targets if t in modules and t != name}
    return out


def _cycle(graph: dict) -> list | None:
    """One import circle of ``graph`` (module -> imported modules), or ``None``."""
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                return stack[stack.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = "done"
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_module_is_over_its_line_limit():
    long = {}
    for name, path in _modules().items():
        limit = MAX_CORE_LINES if name.startswith("ergosense.core.") else MAX_LINES
        n = len(path.read_text().splitlines())
        if n > limit:
            long[name] = (n, limit)
    assert not long, f"modules over their line limit (lines, limit): {long}"


def test_no_import_circle_between_modules():
    """Edges into a package's ``__init__`` are left out (a package re-exporting its modules
    is not a circle); every module-to-module import is kept."""
    modules = _modules()
    packages = {n for n, p in modules.items() if p.name == "__init__.py"}
    graph = {n: {m for m in _imported(n, p, modules) if m not in packages}
             for n, p in modules.items() if n not in packages}
    assert _cycle(graph) is None, f"import circle: {' -> '.join(_cycle(graph))}"


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, None),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, ["a", "b", "c", "a"]),
])
def test_the_circle_finder_finds_circles(graph, expected):
    assert _cycle(graph) == expected


def _fresh_process(code: str) -> list[str]:
    """What ``code`` prints in a new Python process (imports there start from nothing), split
    into words."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.split()


def test_importing_the_package_leaves_its_slow_optional_imports_for_first_use():
    """pymoo (NSGA-II candidates), scipy.optimize (quota assignment) and matplotlib's figures
    cost about 1.5 s of every process start together; importing the package, its maps and the
    app's job runner must not load them, and using them still works."""
    code = ("import sys, ergosense, ergosense.maps, ergosense.experiment.job\n"
            "print(sorted(m for m in ('pymoo', 'scipy.optimize', 'matplotlib.figure')"
            " if m in sys.modules))\n"
            "from ergosense.combine import hypervolume\n"
            "from ergosense.sampling.quotas import assign_quotas\n"
            "import numpy as np\n"
            "print(assign_quotas(np.ones((1, 2, 1)), np.array([1])).sum())\n"
            "print(type(ergosense.maps.plot_maps(np.ones((2, 4, 4)))).__name__)\n")
    assert _fresh_process(code) == ["[]", "1", "Figure"]


def test_an_eager_solve_leaves_dynamo_unimported():
    """Importing ``torch._dynamo`` costs ~1.2 s, which a fresh process's first eager solve
    used to pay (constructing ``torch.optim.Adam`` imports it, and the fused-kernel probe did);
    an eager solve of every kind (plain, MO-SS-E with polish) must not import it, and the
    probe must answer as torch's ``Adam(fused=True)`` does."""
    code = ("import sys, numpy as np, torch, ergosense as es\n"
            "from ergosense.maps import synthetic_maps\n"
            "p = es.make_problem(synthetic_maps(2, 3, 16, seed=0), np.ones((1, 3), bool), 0.25,"
            " K=4, T=12)\n"
            "es.solve(p, 'mosse_systematic_polish', es.SolverSettings(iterations=6))\n"
            "es.optimise_plain(p, es.SolverSettings(iterations=6))\n"
            "print('torch._dynamo' in sys.modules, 'torch._inductor' in sys.modules)\n")
    assert _fresh_process(code) == ["False", "False"]
    import torch

    from ergosense.core.step import _fused_supported

    for dtype in (torch.float32, torch.float64):
        try:
            torch.optim.Adam([torch.zeros(1, dtype=dtype)], fused=True)
            expected = True
        except (RuntimeError, TypeError):
            expected = False
        assert _fused_supported(dtype, torch.device("cpu")) == expected
