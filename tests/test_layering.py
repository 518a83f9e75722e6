"""The import layers: systems < blocks < diagrams < scenarios, the framework
(`uavlab`) beside them.

Imports are read with `ast` from the source (module-level and inside
functions), so a lazy import counts as much as a top-level one:

- ``systems/`` imports none of ``uavlab``, ``blocks``, ``diagrams``,
  ``scenarios``;
- ``uavlab/`` imports ``scenarios``/``diagrams`` only in
  `uavlab.discovery`, inside functions; nothing imports `uavlab.cli`;
- a scenario imports no other scenario (a scenario's own modules import
  each other: a package's ``scenarios/<name>/*.py`` and its private helpers
  ``scenarios/_<name>_*.py``);
- no two modules import each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("uavlab", "systems", "blocks", "diagrams", "scenarios",
            "examples", "envs")
# Scenario.main (``python -m scenarios.<name>``) calls the runner, which
# runs scenarios: one lazy import back, inside that method.
ALLOWED_PAIRS = {frozenset({"uavlab.scenario", "uavlab.runner"})}


def module_of(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    """Every module of the project's packages: {dotted name: path}."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found[module_of(path)] = path
    return found


MODULES = modules()


class _Imports(ast.NodeVisitor):
    """(imported module, line, lazy) for every import of one module;
    `lazy`: inside a function, so not run when the module is imported."""

    def __init__(self, name: str, is_package: bool):
        self.package = name if is_package else name.rpartition(".")[0]
        self.found: list[tuple[str, int, bool]] = []
        self.depth = 0

    def _function(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_Import(self, node):
        for alias in node.names:
            self.found.append((alias.name, node.lineno, self.depth > 0))

    def visit_ImportFrom(self, node):
        base = node.module or ""
        if node.level:
            parts = self.package.split(".")
            parts = parts[:len(parts) - node.level + 1]
            base = ".".join(p for p in parts + [base] if p)
        for alias in node.names:
            # ``from scenarios import tracking`` imports scenarios.tracking
            sub = f"{base}.{alias.name}"
            target = sub if sub in MODULES else base
            self.found.append((target, node.lineno, self.depth > 0))


def imports_of(name: str) -> list[tuple[str, int, bool]]:
    path = MODULES[name]
    visitor = _Imports(name, path.name == "__init__.py")
    visitor.visit(ast.parse(path.read_text(), filename=str(path)))
    return visitor.found


IMPORTS = {name: imports_of(name) for name in MODULES}


def top(name: str) -> str:
    return name.split(".")[0]


def where(name: str, line: int) -> str:
    return f"{MODULES[name].relative_to(ROOT)}:{line}"


def project_edges() -> dict[str, set[str]]:
    """{module: the project modules it imports}."""
    return {name: {t for t, _, _ in found if t in MODULES and t != name}
            for name, found in IMPORTS.items()}


def test_the_parser_sees_lazy_and_relative_imports():
    source = ("import os\nfrom . import x\nfrom ..a import b\n"
              "def f():\n    from scenarios.tracking import y\n")
    v = _Imports("pkg.sub.mod", False)
    v.visit(ast.parse(source))
    assert v.found == [("os", 1, False), ("pkg.sub", 2, False),
                       ("pkg.a", 3, False), ("scenarios.tracking", 5, True)]


def test_systems_do_not_import_the_framework_or_above():
    bad = [f"{where(name, line)} imports {target}"
           for name, found in IMPORTS.items() if top(name) == "systems"
           for target, line, _ in found
           if top(target) in ("uavlab", "blocks", "diagrams", "scenarios")]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer,above", [
    ("blocks", ("diagrams", "scenarios", "examples", "envs")),
    ("diagrams", ("scenarios", "examples", "envs")),
    ("scenarios", ("examples", "envs")),
])
def test_imports_run_downward(layer, above):
    """scenarios -> diagrams -> blocks -> systems, never back up."""
    bad = [f"{where(name, line)} imports {target}"
           for name, found in IMPORTS.items() if top(name) == layer
           for target, line, _ in found if top(target) in above]
    assert not bad, "\n".join(bad)


def test_the_framework_reaches_scenarios_only_through_discovery():
    bad = []
    for name, found in IMPORTS.items():
        if top(name) != "uavlab":
            continue
        for target, line, lazy in found:
            if top(target) not in ("scenarios", "diagrams"):
                continue
            if name == "uavlab.discovery" and lazy:
                continue
            bad.append(f"{where(name, line)} imports {target}")
    assert not bad, "\n".join(bad)


def test_nothing_imports_the_command_line():
    bad = [f"{where(name, line)} imports uavlab.cli"
           for name, found in IMPORTS.items()
           for target, line, _ in found if target == "uavlab.cli"]
    assert not bad, "\n".join(bad)


def _pairs(edges, names) -> list[str]:
    """``a <-> b`` for every two of `names` that import each other."""
    return sorted(f"{a} <-> {b}" for a in names for b in edges[a]
                  if a < b and a in edges.get(b, ())
                  and frozenset({a, b}) not in ALLOWED_PAIRS)


def test_no_two_modules_import_each_other():
    edges = project_edges()
    cycles = _pairs(edges, list(edges))
    assert not cycles, "\n".join(cycles)


def scenario_of(name: str) -> str:
    """The scenario a module belongs to: ``scenarios.collision_free.report``
    and ``scenarios._tracking_station`` (a private helper) belong to
    ``scenarios.collision_free`` and ``scenarios.tracking``."""
    own = ".".join(name.split(".")[:2])
    if own.startswith("scenarios._"):
        helper = own.removeprefix("scenarios._")
        for scenario in sorted(MODULES, key=len, reverse=True):
            if scenario.count(".") == 1 and helper.startswith(
                    scenario.removeprefix("scenarios.") + "_"):
                return scenario
    return own


def test_no_scenario_imports_another_scenario():
    bad = sorted({f"{where(name, line)} imports {target}"
                  for name, found in IMPORTS.items()
                  if top(name) == "scenarios"
                  for target, line, _ in found
                  if top(target) == "scenarios" and target != "scenarios"
                  and scenario_of(target) != scenario_of(name)})
    assert not bad, "\n".join(bad)
