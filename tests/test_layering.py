"""The dependency rules of docs/design.md, read from the import graph of the source.

Every module of ``tb_explore`` is parsed with ``ast``; every ``import`` / ``from ... import``
statement counts, wherever it sits (module level, inside ``try`` / ``if``, inside functions
and methods), and so does ``importlib.import_module("literal")``. Each import is one of:

- ``module``: runs when the module is imported (module level, class bodies included);
- ``function``: inside a function body, runs when the function is called;
- ``type``: under ``if TYPE_CHECKING:``, never runs.

Rules (all three kinds count: a type-only import still ties one layer to another's API):

1. ``tb_explore.core`` and ``tb_explore.msgs`` import neither ``tb_explore.sim``,
   ``tb_explore.viz``, ``tb_explore.trial`` nor pybullet / matplotlib;
2. ``tb_explore.control`` imports neither ``tb_explore.sim``, ``tb_explore.viz``,
   ``tb_explore.world.truth`` nor ``tb_explore.trial``; its navigation stack,
   ``tb_explore.control.nav`` (move_base's half), imports neither the exploration
   (``tb_explore.control.explore``) nor the strategies (``tb_explore.control.strategies``);
3. only ``tb_explore.sim`` imports pybullet (``pybullet``, ``pybullet_data``,
   ``pybullet_utils``);
4. only ``tb_explore.viz`` imports matplotlib (``matplotlib``, ``mpl_toolkits``).

Rules 1 and 2 are also checked through chains of module-level imports (what importing the
module really loads, the ``__init__`` of imported subpackages included), so
``core -> world -> sim`` fails as well as ``core -> sim``. A subprocess test checks what
importing core, msgs and control really puts in ``sys.modules``.

5. No import cycle among the package's modules through module-level imports. Function-level
   and type-only imports may close a loop (they run after both modules are loaded), so they
   do not count; nor does the implicit loading of a module's parent packages (Python runs
   ``a/__init__`` before ``a.b`` by design), only imports written in the source.

6. A private module or name (leading underscore) is imported only inside the subpackage that
   owns it (``tb_explore.x`` and below).

Each rule is shown failing on a planted violation in a synthetic package (``tmp_path``).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

import tb_explore

PACKAGE = "tb_explore"
PACKAGE_DIR = Path(tb_explore.__file__).resolve().parent

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "tb_explore.core": ("tb_explore.sim", "tb_explore.viz", "tb_explore.trial")
    + ("pybullet", "pybullet_data", "pybullet_utils", "matplotlib", "mpl_toolkits"),
    "tb_explore.msgs": ("tb_explore.sim", "tb_explore.viz", "tb_explore.trial")
    + ("pybullet", "pybullet_data", "pybullet_utils", "matplotlib", "mpl_toolkits"),
    "tb_explore.control": (
        "tb_explore.sim",
        "tb_explore.viz",
        "tb_explore.world.truth",
        "tb_explore.trial",
    ),
    "tb_explore.control.nav": ("tb_explore.control.explore", "tb_explore.control.strategies"),
}
ONLY_IN: dict[str, str] = {  # third-party package -> the one layer that may import it
    "pybullet": "tb_explore.sim",
    "pybullet_data": "tb_explore.sim",
    "pybullet_utils": "tb_explore.sim",
    "matplotlib": "tb_explore.viz",
    "mpl_toolkits": "tb_explore.viz",
}


# --------------------------------------------------------------------------- the checker
@dataclass(frozen=True)
class Import:
    """One imported module name, as written in ``source``."""

    source: str  # the importing module (dotted)
    target: str  # the imported module (dotted, absolute)
    line: int
    kind: str  # "module" | "function" | "type"
    names: tuple[str, ...] = ()  # names taken from ``target`` that are not its submodules


def _within(name: str, prefix: str) -> bool:
    """True when dotted ``name`` is ``prefix`` or lies inside it."""
    return name == prefix or name.startswith(prefix + ".")


def _module_name(path: Path, root: Path, package: str) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


class _Collector(ast.NodeVisitor):
    """Imports of one module, each tagged with the context it runs in."""

    def __init__(self, module: str, is_package: bool, modules: set[str]) -> None:
        self.module = module
        self.package = module if is_package else module.rpartition(".")[0]
        self.modules = modules
        self.kind = "module"
        self.found: list[Import] = []

    def _add(self, target: str, line: int, names: tuple[str, ...] = ()) -> None:
        self.found.append(Import(self.module, target, line, self.kind, names))

    def _nested(self, node: ast.AST, kind: str) -> None:
        """Visit ``node``'s children as ``kind`` (type-only stays type-only)."""
        outer = self.kind
        if outer != "type":
            self.kind = kind
        self.generic_visit(node)
        self.kind = outer

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:  # noqa: N802
        self._nested(node, "function")

    def visit_AsyncFunctionDef(self, node: ast.AsyncFunctionDef) -> None:  # noqa: N802
        self._nested(node, "function")

    def visit_Lambda(self, node: ast.Lambda) -> None:  # noqa: N802
        self._nested(node, "function")

    def visit_If(self, node: ast.If) -> None:  # noqa: N802
        if not _is_type_checking(node.test):
            self.generic_visit(node)
            return
        outer, self.kind = self.kind, "type"
        for child in node.body:
            self.visit(child)
        self.kind = outer
        for child in node.orelse:  # the runtime branch
            self.visit(child)

    def visit_Import(self, node: ast.Import) -> None:  # noqa: N802
        for alias in node.names:
            self._add(alias.name, node.lineno)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:  # noqa: N802
        if node.level:
            base = self.package.split(".")
            base = base[: len(base) - (node.level - 1)]
            origin = ".".join(base + ([node.module] if node.module else []))
        else:
            origin = node.module or ""
        names = [a.name for a in node.names]
        submodules = [f"{origin}.{n}" for n in names if f"{origin}.{n}" in self.modules]
        for name in submodules:
            self._add(name, node.lineno)
        others = tuple(n for n in names if f"{origin}.{n}" not in self.modules)
        if others:  # names defined in the module itself
            self._add(origin, node.lineno, tuple(n for n in others if n != "*"))

    def visit_Call(self, node: ast.Call) -> None:  # noqa: N802
        func = node.func
        named = (isinstance(func, ast.Attribute) and func.attr == "import_module") or (
            isinstance(func, ast.Name) and func.id in ("import_module", "__import__")
        )
        arg = node.args[0] if node.args else None
        literal = isinstance(arg, ast.Constant) and isinstance(arg.value, str)
        if named and literal and not arg.value.startswith("."):  # relative: needs a package
            self._add(arg.value, node.lineno)
        self.generic_visit(node)


def scan_package(root: Path, package: str = PACKAGE) -> dict[str, list[Import]]:
    """Every module of the package under ``root`` with the imports it makes."""
    files = sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
    modules = {_module_name(p, root, package) for p in files}
    out: dict[str, list[Import]] = {}
    for path in files:
        name = _module_name(path, root, package)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        collector = _Collector(name, path.name == "__init__.py", modules)
        collector.visit(tree)
        out[name] = collector.found
    return out


def _ancestors(module: str) -> list[str]:
    """The packages enclosing ``module`` (outermost first), whose ``__init__`` runs first."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _loads(graph: dict[str, list[Import]], module: str) -> dict[str, list[str]]:
    """Modules that importing ``module`` loads through its own module-level imports, each
    with one chain from ``module`` to it. Importing ``a.b.c`` also runs ``a.b``'s
    ``__init__``; the root package and ``module``'s own packages are left out (every import
    runs them: they are checked as modules of their own)."""
    skip = set(_ancestors(module))
    chains: dict[str, list[str]] = {module: [module]}
    todo = [module]
    while todo:
        cur = todo.pop()
        targets = [i.target for i in graph.get(cur, []) if i.kind == "module"]
        for target in targets:
            for name in [*_ancestors(target)[1:], target]:
                if name not in chains and name not in skip:
                    chains[name] = [*chains[cur], name]
                    if name in graph:
                        todo.append(name)
    return chains


def layer_violations(graph: dict[str, list[Import]]) -> list[str]:
    """One line per broken rule 1-4 (see the module docstring), sorted."""
    out: set[str] = set()
    for module, imports in graph.items():
        for imp in imports:
            where = f"{module}:{imp.line} imports {imp.target} ({imp.kind})"
            for layer, banned in FORBIDDEN.items():
                if _within(module, layer) and any(_within(imp.target, b) for b in banned):
                    out.add(f"{where}: {layer} must not import it")
            for third, home in ONLY_IN.items():
                if _within(imp.target, third) and not _within(module, home):
                    out.add(f"{where}: only {home} may import {third}")
        for layer, banned in FORBIDDEN.items():
            if not _within(module, layer):
                continue
            for target, chain in _loads(graph, module).items():
                if len(chain) > 2 and any(_within(target, b) for b in banned):
                    out.add(f"{' -> '.join(chain)}: {layer} must not load it")
    return sorted(out)


def import_cycles(graph: dict[str, list[Import]]) -> list[list[str]]:
    """Cycles (strongly connected components of 2+ modules, or a module importing itself)
    through the module-level imports written between the package's modules (the implicit
    loading of a module's parent packages is no edge)."""
    edges = {
        m: sorted({i.target for i in imports if i.kind == "module" and i.target in graph})
        for m, imports in graph.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges[v]:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(found)


def _private_part(dotted: str, package: str) -> str | None:
    """The dotted name up to its first private (leading underscore) part, or None."""
    parts = dotted.split(".")
    for i, part in enumerate(parts[1:], start=1):
        if part.startswith("_") and not part.startswith("__"):
            return ".".join(parts[: i + 1]) if _within(dotted, package) else None
    return None


def private_imports(graph: dict[str, list[Import]], package: str = PACKAGE) -> list[str]:
    """Rule 6: one line per import of a private module or name (a leading underscore) from
    outside the subpackage that owns it (``tb_explore.x`` and everything below it)."""
    out: set[str] = set()

    def unit(name: str) -> str:
        return ".".join(name.split(".")[:2])

    for module, imports in graph.items():
        for imp in imports:
            for dotted in (imp.target, *(f"{imp.target}.{n}" for n in imp.names)):
                private = _private_part(dotted, package)
                if private and unit(private.rpartition(".")[0] or private) != unit(module):
                    out.add(f"{module}:{imp.line} imports private {private}")
    return sorted(out)


# --------------------------------------------------------------------------- the package
@pytest.fixture(scope="module")
def graph() -> dict[str, list[Import]]:
    return scan_package(PACKAGE_DIR)


def test_scan_sees_the_whole_package(graph):
    """The scan covers every layer and finds function-level and type-only imports."""
    for layer in ("core", "msgs", "control", "sim", "viz", "trial", "world", "cli"):
        assert any(_within(m, f"{PACKAGE}.{layer}") for m in graph), layer
    kinds = {i.kind for imports in graph.values() for i in imports}
    assert kinds == {"module", "function", "type"}
    sim_imports = {
        i.target for m, imps in graph.items() if _within(m, "tb_explore.sim") for i in imps
    }
    assert "pybullet" in sim_imports


def test_layers_keep_their_dependency_direction(graph):
    """Rules 1-4: core/msgs/control stay off sim, viz, run (control off world.truth), pybullet
    only in sim, matplotlib only in viz."""
    assert layer_violations(graph) == []


def test_no_import_cycles_at_module_level(graph):
    """Rule 5: no cycle of module-level imports between the package's modules."""
    assert import_cycles(graph) == []


def test_importing_core_msgs_control_loads_no_sim_viz_or_their_libraries(graph):
    """What ``import`` really loads: every core, msgs and control module, imported in a fresh
    interpreter, leaves pybullet, matplotlib, tb_explore.sim and tb_explore.viz unloaded."""
    pure = sorted(m for m in graph if any(_within(m, layer) for layer in FORBIDDEN))
    code = (
        "import importlib, sys\n"
        f"for m in {pure!r}:\n"
        "    importlib.import_module(m)\n"
        "bad = ('pybullet', 'matplotlib', 'tb_explore.sim', 'tb_explore.viz')\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in bad or m.startswith(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def test_no_imports_of_private_names_across_subpackages(graph):
    """Rule 6: nothing imports another subpackage's private (underscore) modules or names."""
    assert private_imports(graph) == []


# --------------------------------------------------------------------------- planted
def _write(root: Path, files: dict[str, str]) -> Path:
    """A synthetic ``tb_explore`` package under ``root`` from {relative path: source}."""
    pkg = root / PACKAGE
    base = {
        "__init__.py": "",
        "msgs.py": "import math\n",
        "core/__init__.py": "",
        "core/grid.py": "from tb_explore.msgs import math\n",
        "control/__init__.py": "",
        "control/motion.py": "from tb_explore.core import grid\n",
        "world/__init__.py": "",
        "world/truth.py": "import numpy\n",
        "sim/__init__.py": "",
        "sim/simulation.py": "import pybullet\nfrom tb_explore.world import truth\n",
        "viz/__init__.py": "",
        "viz/plots.py": "from matplotlib.figure import Figure\n",
        "trial/__init__.py": "",
        "trial/loop.py": (
            "from tb_explore.sim import simulation\nfrom tb_explore.viz import plots\n"
        ),
    }
    for rel, text in {**base, **files}.items():
        path = pkg / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return pkg


def test_synthetic_baseline_is_clean(tmp_path):
    """The synthetic package the planted cases start from breaks no rule."""
    g = scan_package(_write(tmp_path, {}))
    assert layer_violations(g) == [] and import_cycles(g) == []


PLANTED = [
    # (case, files replaced, a fragment every violation line of the case contains)
    (
        "core imports sim inside a function",
        {"core/grid.py": "def f():\n    from tb_explore.sim import simulation\n"},
        "tb_explore.core.grid:2 imports tb_explore.sim.simulation (function): tb_explore.core",
    ),
    (
        "core reaches sim through world",
        {
            "core/grid.py": "import tb_explore.world.stuff\n",
            "world/stuff.py": "from tb_explore.sim.simulation import Simulation\n",
        },
        "tb_explore.core.grid -> tb_explore.world.stuff -> tb_explore.sim.simulation",
    ),
    (
        "msgs imports viz",
        {"msgs.py": "from .viz.plots import Figure\n"},
        "tb_explore.msgs:1 imports tb_explore.viz.plots (module): tb_explore.msgs",
    ),
    (
        "msgs imports matplotlib under TYPE_CHECKING",
        {"msgs.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import matplotlib\n"},
        "tb_explore.msgs:3 imports matplotlib (type)",
    ),
    (
        "core imports run",
        {"core/grid.py": "from tb_explore import trial\n"},
        "tb_explore.core.grid:1 imports tb_explore.trial (module): tb_explore.core",
    ),
    (
        "control reads ground truth",
        {"control/motion.py": "from ..world.truth import ground_truth\n"},
        "tb_explore.control.motion:1 imports tb_explore.world.truth (module): tb_explore.control",
    ),
    (
        "control imports sim by importlib",
        {"control/motion.py": "import importlib\nimportlib.import_module('tb_explore.sim')\n"},
        "tb_explore.control.motion:2 imports tb_explore.sim (module): tb_explore.control",
    ),
    (
        "control imports viz inside a method",
        {"control/motion.py": "class A:\n    def f(self):\n        import tb_explore.viz.plots\n"},
        "tb_explore.control.motion:3 imports tb_explore.viz.plots (function)",
    ),
    (
        "control imports run",
        {
            "control/motion.py": (
                "try:\n    from tb_explore.trial.loop import x\nexcept ImportError:\n    pass\n"
            )
        },
        "tb_explore.control.motion:2 imports tb_explore.trial.loop (module): tb_explore.control",
    ),
    (
        "navigation imports exploration",
        {
            "control/nav/__init__.py": "",
            "control/nav/navigator.py": "def f():\n    from ..explore import goals\n",
            "control/explore/__init__.py": "",
            "control/explore/goals.py": "",
        },
        "tb_explore.control.nav.navigator:2 imports tb_explore.control.explore.goals (function)",
    ),
    (
        "navigation imports a strategy",
        {
            "control/nav/__init__.py": "",
            "control/nav/costmap.py": "from tb_explore.control.strategies import frontier\n",
            "control/strategies/__init__.py": "",
            "control/strategies/frontier.py": "",
        },
        "tb_explore.control.nav.costmap:1 imports tb_explore.control.strategies.frontier",
    ),
    (
        "pybullet outside sim",
        {"world/truth.py": "def f():\n    import pybullet_data\n"},
        "tb_explore.world.truth:2 imports pybullet_data (function): only tb_explore.sim",
    ),
    (
        "matplotlib outside viz",
        {"trial/loop.py": "import matplotlib.pyplot as plt\n"},
        "tb_explore.trial.loop:1 imports matplotlib.pyplot (module): only tb_explore.viz",
    ),
]


@pytest.mark.parametrize(
    ("files", "fragment"), [p[1:] for p in PLANTED], ids=[p[0] for p in PLANTED]
)
def test_planted_layer_violation_is_reported(tmp_path, files, fragment):
    """Each planted violation of rules 1-4 is reported, and nothing that does not involve the
    planted module."""
    found = layer_violations(scan_package(_write(tmp_path, files)))
    assert found, "the planted violation was missed"
    assert any(fragment in line for line in found), found
    source = fragment.split(":")[0].split(" ->")[0]  # the planted module
    assert all(source in line for line in found), found  # directly or on a chain through it


PLANTED_CYCLES: list[tuple[str, dict[str, str], list[list[str]]]] = [
    (
        "two modules",
        {
            "core/grid.py": "from tb_explore.core.frontier import f\n",
            "core/frontier.py": "from tb_explore.core import grid\n",
        },
        [["tb_explore.core.frontier", "tb_explore.core.grid"]],
    ),
    (
        "three modules through a package __init__",
        {
            "world/__init__.py": "from tb_explore.world.model import World\n",
            "world/model.py": "import tb_explore.world.sdf\n",
            "world/sdf.py": "from tb_explore.world import World\n",
        },
        [["tb_explore.world", "tb_explore.world.model", "tb_explore.world.sdf"]],
    ),
]


@pytest.mark.parametrize(
    ("files", "cycles"), [p[1:] for p in PLANTED_CYCLES], ids=[p[0] for p in PLANTED_CYCLES]
)
def test_planted_cycle_is_reported(tmp_path, files, cycles):
    """A planted cycle of module-level imports is reported with its members."""
    assert import_cycles(scan_package(_write(tmp_path, files))) == cycles


@pytest.mark.parametrize(
    "files",
    [
        {  # a function-level import closes the loop: allowed
            "core/grid.py": "from tb_explore.core.frontier import f\n",
            "core/frontier.py": "def f():\n    from tb_explore.core import grid\n",
        },
        {  # a type-only import closes the loop: allowed
            "core/grid.py": "from tb_explore.core.frontier import f\n",
            "core/frontier.py": "import typing\nif typing.TYPE_CHECKING:\n    from . import grid\n",
        },
        {"core/__init__.py": "from tb_explore.core.grid import x\n"},  # re-export: allowed
    ],
    ids=["function-level", "type-only", "package re-export"],
)
def test_loops_that_do_not_count_as_cycles(tmp_path, files):
    """Function-level and type-only imports, and a package importing its submodule, are no
    cycle."""
    assert import_cycles(scan_package(_write(tmp_path, files))) == []


def _edges(imports: Iterable[Import]) -> set[tuple[str, str]]:
    return {(i.target, i.kind) for i in imports}


def test_relative_and_from_imports_resolve_to_modules(tmp_path):
    """``from . import x`` names the submodule, ``from .m import name`` the module m."""
    g = scan_package(
        _write(
            tmp_path,
            {
                "core/frontier.py": (
                    "from . import grid\nfrom .grid import math\nfrom .. import msgs\n"
                )
            },
        )
    )
    assert _edges(g["tb_explore.core.frontier"]) == {
        ("tb_explore.core.grid", "module"),
        ("tb_explore.msgs", "module"),
    }


def test_planted_private_import_is_reported(tmp_path):
    """Rule 6 on a synthetic package: a private name or module imported from another
    subpackage is reported; within its own subpackage it is not."""
    root = _write(
        tmp_path,
        {
            "core/grid.py": "_CELL = 1\n",
            "core/_kernel.py": "",
            "core/frontier.py": "from tb_explore.core.grid import _CELL\nfrom . import _kernel\n",
            "trial/loop.py": "from tb_explore.core.grid import _CELL\n",
            "sim/simulation.py": "import tb_explore.core._kernel\n",
        },
    )
    assert private_imports(scan_package(root)) == [
        "tb_explore.sim.simulation:1 imports private tb_explore.core._kernel",
        "tb_explore.trial.loop:1 imports private tb_explore.core.grid._CELL",
    ]
