"""The import graph of `visavoid`: no cycles between its packages, a light robot side.

The rule: **the module-level imports of the project's packages form no cycle.** A node is a
top-level package (`visavoid.sim`, `visavoid.robot`, `visavoid.data`, ...), a top-level
module (`visavoid.errors`, `visavoid._validation`) or the root package `visavoid`; an edge
P -> Q is an import statement in a module of P, of a module of Q, that runs when the module
is imported: at module level, inside `if`/`try`/`with` blocks and class bodies too, but not
inside a function (a deferred import, run when the function is called) and not under
`if TYPE_CHECKING:` (never run). So lower layers may reach a higher one only from inside a
function, where it is asked for: the robot agent's simulated backend imports the simulator
when it is made, data collection imports the learned driver it is given, an evaluation
imports the policies it runs by name. What those deferred imports load is checked where it
matters, by importing the robot side in a fresh interpreter (`test_robot_side_imports_*`).

The graph is read with `ast` from the source under `src/visavoid` (no third-party tool);
imports by string (`importlib.import_module`) are not seen.
"""

from __future__ import annotations

import ast
import itertools
import json
import pkgutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import visavoid

SRC = Path(visavoid.__file__).resolve().parent  # src/visavoid

#: Package cycles known today that only an edit of a file owned elsewhere can break:
#: the sorted packages of the cycle -> why it is allowed, and the edit that removes it.
#: Empty: every module-level package cycle is broken. An entry that no longer matches a
#: cycle fails `test_known_cycles_are_still_there`, so the list only shrinks.
KNOWN_CYCLES: dict[tuple[str, ...], str] = {}

#: what the robot agent, the link and the web UI must not load unless a simulated or
#: learned part is asked for
ROBOT_SIDE_FORBIDDEN = (
    "mujoco",
    "torch",
    "visavoid.sim",
    "visavoid.policies",
    "visavoid.flow",
    "visavoid.mrf",
    "visavoid.fumebot",
)
#: the robot side: every module of `visavoid.robot` and `visavoid.ui`, and their commands
ROBOT_SIDE_EXTRA = ("visavoid.cli.robot_agent", "visavoid.cli.ui")


@dataclass(frozen=True)
class Import:
    """One module-level import statement: `importer` (a file, line) imports `target`."""

    importer: str
    path: Path
    line: int
    target: str

    def where(self, root: Path) -> str:
        return f"{self.path.relative_to(root.parent).as_posix()}:{self.line}"


def _module_names(root: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's __init__) for every .py under `root`."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        names[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return names


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _targets(node, module: str, is_pkg: bool, names: dict) -> list[str]:
    """The project modules an import statement imports (a `from X import y` of a submodule
    `X.y` imports `X.y`, otherwise `X`)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:  # relative: from the importing module's package, `level - 1` up
        base = module.split(".") if is_pkg else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        prefix = ".".join(base + ([node.module] if node.module else []))
    else:
        prefix = node.module
    return [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in names else prefix for a in node.names]


def module_level_imports(root: Path = SRC) -> list[Import]:
    """Every module-level import of a module of package `root` by a module of it."""
    names = _module_names(root)
    top = root.name
    found: list[Import] = []
    for module, (path, is_pkg) in names.items():

        def visit(body, module=module, path=path, is_pkg=is_pkg):
            for node in body:
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    for target in _targets(node, module, is_pkg, names):
                        if target == top or target.startswith(top + "."):
                            found.append(Import(module, path, node.lineno, target))
                elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                    continue  # deferred: runs when called
                elif isinstance(node, ast.If) and _is_type_checking(node.test):
                    visit(node.orelse)  # the body never runs
                else:
                    for field in ("body", "orelse", "finalbody", "handlers", "cases"):
                        visit(getattr(node, field, None) or [])

        visit(ast.parse(path.read_text(), str(path)).body)
    return found


def package_of(module: str) -> str:
    """'visavoid.sim.worlds.base' -> 'visavoid.sim'; 'visavoid' -> 'visavoid'."""
    return ".".join(module.split(".")[:2])


def package_cycles(imports: list[Import]) -> list[tuple[list[str], dict]]:
    """Each cycle between packages: (packages of one strongly connected component, in the
    order of a cycle through them; {(P, Q): [the imports making edge P -> Q]})."""
    edges: dict[tuple[str, str], list[Import]] = {}
    for imp in imports:
        a, b = package_of(imp.importer), package_of(imp.target)
        if a != b:
            edges.setdefault((a, b), []).append(imp)
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    cycles = []
    for component in components:
        if len(component) < 2:
            continue
        inside = {k: v for k, v in edges.items() if k[0] in component and k[1] in component}
        cycles.append((_one_cycle(component, inside), inside))
    return cycles


def _one_cycle(component: list[str], edges: dict) -> list[str]:
    """A shortest cycle through the component's first package (breadth-first)."""
    start = component[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for a, b in sorted(edges):
                if a != v:
                    continue
                if b == start:
                    return paths[v] + [start]
                if b not in paths:
                    paths[b] = paths[v] + [b]
                    nxt.append(b)
        frontier = nxt
    return component  # not reached: a component of two or more always has a cycle


def describe(cycle: list[str], edges: dict, root: Path = SRC, most: int = 4) -> str:
    """The cycle and the import statements behind each of its edges (at most `most` each;
    the edge with the fewest is usually the one to break)."""
    lines = [" -> ".join(cycle)]
    for a, b in itertools.pairwise(cycle):
        found = list(dict.fromkeys(f"{i.where(root)} imports {i.target}" for i in edges[(a, b)]))
        lines += [f"    {a} -> {b}: {line}" for line in found[:most]]
        if len(found) > most:
            lines.append(f"    {a} -> {b}: ... and {len(found) - most} more")
    others = sorted(set(edges) - set(itertools.pairwise(cycle)))
    for a, b in others:
        imp = edges[(a, b)][0]
        lines.append(f"    (also {a} -> {b}: {imp.where(root)} imports {imp.target})")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the project
def test_no_import_cycle_between_packages():
    cycles = package_cycles(module_level_imports())
    new = [(c, e) for c, e in cycles if tuple(sorted(set(c))) not in KNOWN_CYCLES]
    if new:
        pytest.fail(
            "Module-level imports form a cycle between packages (break it: import the name "
            "from its lower-level home, move it down, or defer the import into the function "
            "that needs it):\n" + "\n".join(describe(c, e) for c, e in new),
            pytrace=False,
        )


def test_known_cycles_are_still_there():
    present = {tuple(sorted(set(c))) for c, _ in package_cycles(module_level_imports())}
    gone = [k for k in KNOWN_CYCLES if k not in present]
    assert not gone, f"These cycles are broken now; remove them from KNOWN_CYCLES: {gone}"


def test_the_graph_sees_the_project():
    """The walker reads real edges (a walker that found nothing would pass the test above)."""
    imports = module_level_imports()
    pairs = {(package_of(i.importer), package_of(i.target)) for i in imports}
    assert ("visavoid.sim", "visavoid.robot") in pairs  # the simulator builds on robot specs
    assert ("visavoid.evaluation", "visavoid.tasks") in pairs
    assert ("visavoid.fumebot", "visavoid.robot") in pairs  # the pilot reads the vocabulary


def _robot_side_modules() -> list[str]:
    found = []
    for package in ("visavoid.robot", "visavoid.ui"):
        path = SRC / package.split(".")[1]
        found.append(package)
        found += [f"{package}.{m.name}" for m in pkgutil.iter_modules([str(path)])]
    return found + list(ROBOT_SIDE_EXTRA)


def _loaded_after_import(modules, watch) -> list[str]:
    """Which of `watch` (modules or packages) a fresh interpreter holds after importing
    `modules`."""
    code = (
        "import importlib, json, sys\n"
        f"for m in {list(modules)!r}: importlib.import_module(m)\n"
        f"watch = {list(watch)!r}\n"
        "print(json.dumps([w for w in watch if any(k == w or k.startswith(w + '.') "
        "for k in sys.modules)]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_robot_side_imports_neither_mujoco_nor_torch_nor_the_simulator():
    modules = _robot_side_modules()
    assert {"visavoid.robot.agent", "visavoid.robot.link", "visavoid.ui.server"} <= set(modules)
    loaded = _loaded_after_import(modules, ROBOT_SIDE_FORBIDDEN)
    if loaded:  # name the culprits, one fresh interpreter per module
        culprits = {m: got for m in modules if (got := _loaded_after_import([m], loaded))}
        pytest.fail(
            f"Importing the robot side loads {loaded}; by module: {culprits}. Import the "
            "simulator, policies and models inside the function that needs them."
        )


def test_the_robot_side_probe_sees_what_a_module_loads():
    """The probe above can fail: the simulated robot does load the simulator."""
    assert _loaded_after_import(["visavoid.sim.sim_robot"], ROBOT_SIDE_FORBIDDEN) == [
        "visavoid.sim"
    ]


@pytest.mark.parametrize(
    "old",
    [
        "visavoid.models",
        "visavoid.perception",
        "visavoid.robot.sim_robot",
        "visavoid.robot.aerial",
        "visavoid.sim.robots.fumebot",
        "visavoid.data.key_driving",
        "visavoid.experts.key_operator",
        "visavoid.policies.cnn",
    ],
)
def test_each_part_has_one_home(old):
    """The paper modules live in their paper's package (`visavoid.flow`, `visavoid.mrf`,
    `visavoid.fumebot`), the robot specs and FumeBot's vocabulary in `visavoid.robot`, the
    simulated robots in `visavoid.sim`; no second home answers for them."""
    import importlib

    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(old)


def test_the_registry_builds_each_learned_policy_from_its_papers_package():
    from visavoid.policies import config_class

    assert config_class("nnoa").__module__ == "visavoid.flow.policy"
    assert config_class("mrf").__module__ == "visavoid.mrf.policy"
    assert config_class("cnn").__module__ == "visavoid.fumebot.policy"


# ------------------------------------------------------------ the checker on made-up trees
def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "visavoid"
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for folder in [root, *[p for p in root.rglob("*") if p.is_dir()]]:
        (folder / "__init__.py").touch()
    return root


def test_a_deliberate_cycle_is_found_and_named(tmp_path):
    root = _tree(
        tmp_path,
        {
            "sim/scene.py": "import numpy\nfrom visavoid.robot.specs import Spec\n",
            "robot/specs.py": "Spec = 1\n",
            "robot/agent.py": '"""Doc."""\n\nfrom visavoid.sim import scene\n',
            "data/x.py": "from ..sim.scene import numpy\n",
        },
    )
    cycles = package_cycles(module_level_imports(root))
    assert len(cycles) == 1
    cycle, edges = cycles[0]
    assert cycle == ["visavoid.robot", "visavoid.sim", "visavoid.robot"]
    text = describe(cycle, edges, root)
    assert "visavoid/robot/agent.py:3 imports visavoid.sim.scene" in text
    assert "visavoid/sim/scene.py:2 imports visavoid.robot.specs" in text
    assert "data" not in text  # a one-way edge (relative import) is no part of it


def test_deferred_and_type_checking_imports_close_no_cycle(tmp_path):
    root = _tree(
        tmp_path,
        {
            "sim/scene.py": "from visavoid.robot import specs\n",
            "robot/specs.py": (
                "from typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from visavoid.sim.scene import Sim\n"
                "def make():\n    from visavoid.sim import scene\n    return scene\n"
            ),
        },
    )
    imports = module_level_imports(root)
    assert [(i.importer, i.target) for i in imports] == [
        ("visavoid.sim.scene", "visavoid.robot.specs")
    ]
    assert package_cycles(imports) == []


def test_a_cycle_through_three_packages_and_a_class_body(tmp_path):
    root = _tree(
        tmp_path,
        {
            "a/m.py": "try:\n    import visavoid.b.m\nexcept ImportError:\n    pass\n",
            "b/m.py": "class C:\n    from visavoid.c import m\n",
            "c/m.py": "if True:\n    from visavoid.a import m\n",
        },
    )
    (cycle, edges), *rest = package_cycles(module_level_imports(root))
    assert not rest and cycle == ["visavoid.a", "visavoid.b", "visavoid.c", "visavoid.a"]
    assert "visavoid/b/m.py:2 imports visavoid.c.m" in describe(cycle, edges, root)
