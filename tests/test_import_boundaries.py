"""The house's walls: walk every module's imports (AST, relative imports and imports inside
functions or ``TYPE_CHECKING`` blocks included) and fail on any crossing.

- only ``contacthandover.sim`` imports ``pybullet``;
- the stages (perception, contacts, grasping, delivery, metrics) import neither
  ``pybullet`` nor ``contacthandover.sim``;
- ``contacthandover.robot`` (geometry below both the simulator and the stages) imports
  neither the simulator nor any stage;
- floors (`FLOORS`): no module imports a module of a higher floor (a stage never reads the
  config tree, the pipeline, the benchmark, the report or the commands; the benchmark never
  reads the report);
- no import circle anywhere in ``src/`` (a module that imports its own package's
  ``__init__`` while that ``__init__`` imports it is a circle too).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import contacthandover

PACKAGE_ROOT = Path(contacthandover.__file__).resolve().parent
STAGES = ("perception", "contacts", "grasping", "delivery", "metrics")
STAGE_PACKAGES = tuple("contacthandover." + s for s in STAGES)

# bottom to top; a module of floor k imports only modules of floors <= k. Modules not named
# here (errors, transforms, voxelgrid, camera_model, human_model, assets, ...) are floor 0.
FLOORS = (
    ("robot",),
    (*STAGES, "sim"),
    ("config", "methods"),
    ("pipeline", "plan"),
    ("benchmark",),
    ("report",),
    ("commands", "cli"),
)


def module_name(path: Path, root: Path = PACKAGE_ROOT) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(path: Path, root: Path = PACKAGE_ROOT) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file; ``from a import b`` yields
    both ``a`` and ``a.b`` (b may be a submodule); relative imports are resolved against the
    file's package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.append((node.lineno, mod))
            found.extend((node.lineno, f"{mod}.{a.name}") for a in node.names)
    return found


def _within(mod: str, prefix: str) -> bool:
    return mod == prefix or mod.startswith(prefix + ".")


def crossings(root: Path = PACKAGE_ROOT) -> list[str]:
    bad = []
    for path in sorted(root.rglob("*.py")):
        name = module_name(path, root)
        in_sim = _within(name, "contacthandover.sim")
        in_stage = any(_within(name, s) for s in STAGE_PACKAGES)
        in_robot = _within(name, "contacthandover.robot")
        seen_lines: set[int] = set()
        for line, mod in imported_modules(path, root):
            if line in seen_lines:  # one report per import statement
                continue
            where = f"{path.relative_to(root.parent)}:{line} imports {mod}"
            if _within(mod, "pybullet") and not in_sim:
                bad.append(f"{where} (only contacthandover.sim may import pybullet)")
                seen_lines.add(line)
            elif in_stage and _within(mod, "contacthandover.sim"):
                bad.append(f"{where} (a stage must not drive the simulator)")
                seen_lines.add(line)
            elif in_robot and any(
                _within(mod, p) for p in ("contacthandover.sim", *STAGE_PACKAGES)
            ):
                bad.append(f"{where} (robot/ lies below the simulator and the stages)")
                seen_lines.add(line)
    return bad


def test_no_module_crosses_the_simulator_boundary():
    assert crossings() == []


def test_the_walker_sees_relative_and_nested_imports(tmp_path):
    """The walker itself: a fake package whose stage imports the simulator relatively,
    inside a function, and pybullet under TYPE_CHECKING is caught three times."""
    pkg = tmp_path / "contacthandover"
    (pkg / "grasping").mkdir(parents=True)
    (pkg / "sim").mkdir()
    (pkg / "robot").mkdir()
    for d in (pkg, pkg / "grasping", pkg / "sim", pkg / "robot"):
        (d / "__init__.py").write_text("")
    (pkg / "sim" / "world.py").write_text("import pybullet\n")
    (pkg / "grasping" / "bad.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import pybullet as pb\n"
        "def f():\n    from ..sim import world\n"
        "from .. import sim\n"
    )
    (pkg / "robot" / "geo.py").write_text("from contacthandover.grasping import bad\n")
    bad = crossings(pkg)
    assert len(bad) == 4, bad
    assert sum(b.endswith("may import pybullet)") for b in bad) == 1
    assert sum("a stage must not drive" in b for b in bad) == 2
    assert sum("robot/" in b for b in bad) == 1


@pytest.mark.parametrize("stage", STAGES)
def test_every_stage_exists(stage):
    assert (PACKAGE_ROOT / stage).exists(), stage


def floor_of(module: str) -> int:
    """The floor (`FLOORS`, 1-based; 0 for the shared base modules) of a module name."""
    for k, names in enumerate(FLOORS, start=1):
        if any(_within(module, f"contacthandover.{n}") for n in names):
            return k
    return 0


def import_graph(root: Path = PACKAGE_ROOT) -> dict[str, dict[str, int]]:
    """module -> {imported module of the package: first line}, for modules that exist (a
    ``from a import b`` of a name b that is not a submodule yields only ``a``)."""
    names = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    graph: dict[str, dict[str, int]] = {}
    for name, path in names.items():
        edges = graph.setdefault(name, {})
        for line, mod in imported_modules(path, root):
            if mod in names and mod != name:
                edges.setdefault(mod, line)
    return graph


def upward_imports(root: Path = PACKAGE_ROOT) -> list[str]:
    """One line per import statement that reaches a higher floor."""
    bad: dict[tuple[str, int], str] = {}
    for name, edges in import_graph(root).items():
        for mod, line in edges.items():
            if floor_of(mod) > floor_of(name) and (name, line) not in bad:
                bad[(name, line)] = f"{name}:{line} imports {mod} (floor {floor_of(mod)})"
    return sorted(bad.values())


def import_circles(root: Path = PACKAGE_ROOT) -> list[list[str]]:
    """Strongly connected groups of more than one module (each group holds a circle)."""
    import networkx as nx

    g = nx.DiGraph()
    for name, edges in import_graph(root).items():
        g.add_node(name)
        g.add_edges_from((name, mod) for mod in edges)
    return sorted(sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1)


def test_no_module_imports_a_floor_above_its_own():
    assert upward_imports() == []


def test_no_import_circle():
    assert import_circles() == []


def test_the_floor_and_circle_rules_catch_a_fake_package(tmp_path):
    """A stage importing the pipeline, a benchmark importing the report, and a circle
    through a package's own ``__init__`` are all caught."""
    pkg = tmp_path / "contacthandover"
    for d in ("grasping", "pipeline", "benchmark", "report"):
        (pkg / d).mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "grasping" / "__init__.py").write_text("")
    (pkg / "grasping" / "rank.py").write_text("from contacthandover.pipeline import steps\n")
    (pkg / "pipeline" / "__init__.py").write_text("from contacthandover.pipeline.steps import f\n")
    (pkg / "pipeline" / "steps.py").write_text(
        "def f():\n    from contacthandover import pipeline\n"
    )
    (pkg / "benchmark" / "__init__.py").write_text("")
    (pkg / "benchmark" / "run.py").write_text("from ..report import tables\n")
    (pkg / "report" / "__init__.py").write_text("")
    (pkg / "report" / "tables.py").write_text("")
    up = upward_imports(pkg)
    assert len(up) == 2, up
    assert any("grasping.rank" in u for u in up) and any("benchmark.run" in u for u in up)
    assert import_circles(pkg) == [["contacthandover.pipeline", "contacthandover.pipeline.steps"]]
