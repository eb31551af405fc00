"""The import structure: no circle among the package's modules, and the layers hold (the core never imports
the studies, the reports or the command line; geometry imports nothing of the package above it)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import geoavoid

PACKAGE = Path(geoavoid.__file__).parent


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["geoavoid", *parts])


def _imports() -> dict[str, set[str]]:
    """Every module's imports of the package's modules, at the top and inside functions alike."""
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                # `from X import y`: the module X.y where y is one, else X itself (a name defined in X)
                candidates = [f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            found |= {c for c in candidates if c in modules and c != name}
        graph[name] = found
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


#: The studies, reports and command line: what the core (everything else but the package's front door) never imports.
ABOVE_THE_CORE = {"geoavoid.cli", "geoavoid.__main__"} | {
    _module(p) for folder in ("studies", "reports") for p in (PACKAGE / folder).rglob("*.py")
}
#: The step engine: what takes a step and runs the loop (the controllers never import it).
ENGINE = {_module(p) for p in (PACKAGE / "engine").rglob("*.py")}
#: What geometry may import of the package besides itself.
BELOW_GEOMETRY = {"geoavoid._compiled", "geoavoid._kernel_cache", "geoavoid.exceptions", "geoavoid.schema", "geoavoid.files", "geoavoid._version"}


#: The layers of docs/design.md, lowest first: a module imports its own layer and those below, never one above.
LAYERS = (
    ("base", ("_imports", "_version", "exceptions", "files", "_compiled", "_kernel_cache", "schema", "progress", "folders")),
    ("geometry", ("geometry",)),
    ("model", ("model",)),
    ("problem and results", ("collision", "tasks", "scenario", "results", "timeseries")),
    ("solvers", ("solvers",)),
    ("limits and objectives", ("limits", "objectives")),
    ("controllers", ("controllers",)),
    ("engine", ("engine",)),
    ("config", ("config",)),
    ("studies and reports", ("studies", "reports")),
    ("command line", ("cli", "__main__")),
)


def _layer(module: str) -> int | None:
    name = module.removeprefix("geoavoid.")
    for i, (_, members) in enumerate(LAYERS):
        if any(name == m or name.startswith(m + ".") for m in members):
            return i
    return None


def test_every_module_is_in_a_layer_and_imports_nothing_above_it():
    graph = _imports()
    modules = [m for m in graph if m != "geoavoid"]
    assert [m for m in modules if _layer(m) is None] == []  # a new module is placed in a layer
    upward = sorted((m, t) for m in modules for t in graph[m] if t != "geoavoid" and _layer(t) > _layer(m))
    assert upward == [], upward


def test_no_module_imports_another_that_imports_it_back():
    assert _cycles(_imports()) == []


def test_the_layers_hold():
    graph = _imports()
    core = [m for m in graph if m not in ABOVE_THE_CORE and m != "geoavoid"]
    upward = sorted((m, t) for m in core for t in graph[m] if t in ABOVE_THE_CORE)
    assert upward == [], upward
    geometry = [m for m in graph if m.startswith("geoavoid.geometry")]
    out_of_geometry = sorted((m, t) for m in geometry for t in graph[m]
                             if not t.startswith("geoavoid.geometry") and t not in BELOW_GEOMETRY)  # fmt: skip
    assert out_of_geometry == [], out_of_geometry
    assert all("geoavoid.cli" not in graph[m] for m in graph if m not in ("geoavoid.__main__",))
    controllers = [m for m in graph if m.startswith("geoavoid.controllers")]
    into_engine = sorted((m, t) for m in controllers for t in graph[m] if t in ENGINE)
    assert controllers and into_engine == [], into_engine
    assert ENGINE <= set(graph) and {m for m in ABOVE_THE_CORE if m != "geoavoid.__main__"} <= set(graph)  # names
    assert len(ABOVE_THE_CORE) > 10 and len(ENGINE) > 5  # the folders were found
    reports = [m for m in graph if m.startswith("geoavoid.reports")]
    into_studies = sorted((m, t) for m in reports for t in graph[m] if t.startswith("geoavoid.studies"))
    assert reports and into_studies == [], into_studies  # the studies write reports; a report never runs a study


@pytest.mark.slow
def test_a_run_without_a_qp_loads_neither_qpsolvers_nor_scipy_sparse():
    """The paper run (min-norm and gradient projection) in a fresh interpreter: qpsolvers and SciPy's sparse
    module (about 0.5 s of imports) are never loaded; a QP controller loads them."""
    import subprocess
    import sys

    from conftest import CONFIGS

    probe = (
        "import sys\n"
        "from geoavoid import build_controllers, load_config, load_scenario, simulate\n"
        f"path = {str(CONFIGS / 'paper_simulation.yaml')!r}\n"
        "scenario = load_scenario(path)\n"
        "for c in build_controllers(load_config(path), path, scenario.robot.nv): simulate(scenario, c)\n"
        "print(sorted(m for m in ('qpsolvers.solve_problem', 'scipy.sparse._base') if m in sys.modules))\n"
        "from geoavoid import QPController, QPSettings\n"
        "simulate(scenario, QPController('qp', QPSettings(solver='osqp', k=1.0)))\n"
        "print(sorted(m for m in ('qpsolvers.solve_problem', 'scipy.sparse._base') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["[]", "['qpsolvers.solve_problem', 'scipy.sparse._base']"], out


def test_the_parent_of_geoavoid_run_never_imports_matplotlib(tmp_path):
    """``write_run`` of the paper run with a :class:`Drawer` forked first, as ``geoavoid run`` does: the parent never
    imports matplotlib (about 0.45 s; it was imported before the fork, on the run's critical path), and the
    figures are written all the same."""
    import subprocess
    import sys

    from conftest import CONFIGS

    probe = (
        "import sys\n"
        "from geoavoid import build_controllers, load_config, load_scenario, simulate\n"
        "from geoavoid.reports import forked\n"
        "from geoavoid.reports.output import import_figures, write_run\n"
        "drawer = forked.Drawer(import_figures)\n"
        f"path = {str(CONFIGS / 'paper_simulation.yaml')!r}\n"
        "scenario = load_scenario(path)\n"
        "results = [simulate(scenario, c) for c in build_controllers(load_config(path), path, scenario.robot.nv)]\n"
        f"out = write_run({str(tmp_path)!r}, scenario, results, path, paper_figure=True, drawer=drawer)\n"
        "print(forked.can_fork(), 'matplotlib' in sys.modules, sorted(p.name for p in out.glob('*.png')))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.strip()
    if out.startswith("False"):
        pytest.skip("this platform draws the figures in the parent")
    assert out == "True False ['distances.png', 'fig5.png', 'gap_matrix.png', 'scene.png']", out


def test_the_layout_page_names_every_module():
    """docs/layout.md names every module of the package (a new module is placed and described there)."""
    from conftest import ROOT

    text = (ROOT / "docs" / "layout.md").read_text()
    unnamed = sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                     if p.name != "__init__.py" and not re.search(rf"\b{re.escape(p.stem)}(\.py)?\b", text))  # fmt: skip
    assert unnamed == [], unnamed


def test_every_public_name_of_the_package_resolves_from_the_module_that_defines_it():
    """``from geoavoid import X`` for each name of ``__all__`` in a fresh interpreter: the lazy table points at a
    module that exists and holds the name (a module that moved into a folder is followed)."""
    import subprocess
    import sys

    probe = (
        "import geoavoid\n"
        "for name in geoavoid.__all__:\n"
        "    value = getattr(geoavoid, name)\n"
        "    assert value is not None, name\n"
        "print(len(geoavoid.__all__))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert int(out.stdout) == len(geoavoid.__all__) > 30


def test_the_tests_mirror_the_package():
    """Each folder of ``tests/`` is a folder of the package (its tests), and every package folder with code of its
    own has one; the top level holds the whole program's tests (command line, paper, faults) and the base's."""
    from conftest import ROOT

    tests = ROOT / "tests"
    folders = {p.name for p in tests.iterdir() if p.is_dir() and p.name not in {"data", "__pycache__"}}
    package = {p.name for p in PACKAGE.iterdir() if p.is_dir() and any(p.glob("*.py"))}
    assert folders <= package, sorted(folders - package)  # no test folder without its package folder
    assert package - folders == set(), sorted(package - folders)  # every package folder has its tests' folder
    assert all(any((tests / f).glob("test_*.py")) for f in folders)


def test_every_geoavoid_import_of_the_experiments_resolves():
    """Each ``from geoavoid... import name`` in ``experiments/`` names something that is there (a move of a module
    into a folder broke ``from geoavoid import daqp_c`` in the benchmark, which no test imported)."""
    import ast
    import importlib

    from conftest import ROOT

    missing = []
    for path in sorted((ROOT / "experiments").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("geoavoid"):
                module = importlib.import_module(node.module)
                for alias in node.names:
                    if not hasattr(module, alias.name):
                        try:
                            importlib.import_module(f"{node.module}.{alias.name}")
                        except ModuleNotFoundError:
                            missing.append(f"{path.name}: from {node.module} import {alias.name}")
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("geoavoid"):
                        try:
                            importlib.import_module(alias.name)
                        except ModuleNotFoundError:
                            missing.append(f"{path.name}: import {alias.name}")
    assert missing == [], missing
