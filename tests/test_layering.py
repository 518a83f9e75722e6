"""The import layers: systems < blocks < diagrams < scenarios, the framework
(`uavlab`'s own modules) beside them; all live in the one package `uavlab`
(``uavlab.systems``, ``uavlab.blocks``, ...); `top` names a module's layer.

Imports are read with `ast` from the source (module-level and inside
functions), so a lazy import counts as much as a top-level one:

- the systems import none of the framework, the blocks, the diagrams,
  the scenarios;
- the framework imports uavlab/scenarios/diagrams only in `uavlab.discovery`,
  inside functions; nothing imports `uavlab.cli`;
- a scenario imports no other scenario (a scenario's own modules import
  each other: a package's ``uavlab/scenarios/<name>/*.py`` and its private helpers
  ``uavlab/scenarios/_<name>_*.py``);
- no modules import each other, over any number of them (lazy imports
  included): the framework's runner -> discovery -> scenario and
  runner -> ground_station run one way (``python -m uavlab.scenarios.<name>``
  calls the runner from the scenario module, not from `Scenario`).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("uavlab", "examples")
LAYERS = ("systems", "blocks", "diagrams", "scenarios", "envs")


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
            # ``from uavlab.scenarios import tracking`` imports uavlab.scenarios.tracking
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
    """The layer of a module: ``uavlab.systems.x`` -> ``systems``,
    ``uavlab.runner`` -> ``uavlab`` (the framework), ``examples.x`` ->
    ``examples``."""
    parts = name.split(".")
    if parts[0] == "uavlab" and len(parts) > 1 and parts[1] in LAYERS:
        return parts[1]
    return parts[0]


def where(name: str, line: int) -> str:
    return f"{MODULES[name].relative_to(ROOT)}:{line}"


def project_edges() -> dict[str, set[str]]:
    """{module: the project modules it imports}."""
    return {name: {t for t, _, _ in found if t in MODULES and t != name}
            for name, found in IMPORTS.items()}


def test_the_parser_sees_lazy_and_relative_imports():
    source = ("import os\nfrom . import x\nfrom ..a import b\n"
              "def f():\n    from uavlab.scenarios.tracking import y\n")
    v = _Imports("pkg.sub.mod", False)
    v.visit(ast.parse(source))
    assert v.found == [("os", 1, False), ("pkg.sub", 2, False),
                       ("pkg.a", 3, False), ("uavlab.scenarios.tracking", 5, True)]


def test_the_layer_of_a_module():
    assert top("uavlab.systems.sensors.imu") == "systems"
    assert top("uavlab.scenarios") == "scenarios"
    assert top("uavlab.runner") == top("uavlab") == "uavlab"
    assert top("uavlab.live.controls") == "uavlab"
    assert top("examples.two_drones") == "examples"


@pytest.mark.parametrize("layer", ("uavlab",) + LAYERS + ("examples",))
def test_every_layer_is_seen(layer):
    """The rules below read the layers through `top`: each has modules
    (a moved or renamed folder cannot make them pass on nothing)."""
    assert any(top(name) == layer for name in MODULES), layer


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


def strongly_connected(edges: dict[str, set[str]]) -> list[list[str]]:
    """The groups of modules that reach each other through imports
    (Tarjan's algorithm, iterative), each sorted; single modules left
    out."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, targets = work[-1]
            w = next(targets, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                group = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    group.append(w)
                    if w == v:
                        break
                if len(group) > 1:
                    groups.append(sorted(group))
    return sorted(groups)


def a_cycle(edges: dict[str, set[str]], group: list[str]) -> list[str]:
    """A shortest import path from the group's first module back to it
    (``[a, b, ..., a]``), inside the group."""
    start, members = group[0], set(group)
    came_from = {start: None}
    queue = [start]
    for v in queue:
        for w in sorted(edges.get(v, ())):
            if w == start:
                path = [v]
                while came_from[path[-1]] is not None:
                    path.append(came_from[path[-1]])
                return path[::-1] + [start]
            if w in members and w not in came_from:
                came_from[w] = v
                queue.append(w)
    raise AssertionError(f"no cycle through {start}")


def import_cycles(edges: dict[str, set[str]]) -> list[str]:
    """``a -> b -> ... -> a (of a, b, ...)`` for every group of modules
    that import each other, over any number of modules: a shortest cycle
    and the whole group."""
    return [f"{' -> '.join(a_cycle(edges, group))} (of {', '.join(group)})"
            for group in strongly_connected(edges)]


def test_the_cycle_search_finds_long_cycles():
    # the four-file cycle of lazy imports this test once missed
    edges = {"runner": {"ground_station", "scenario"},
             "ground_station": {"discovery"}, "discovery": {"scenario"},
             "scenario": {"runner"}, "cli": {"runner"}}
    assert import_cycles(edges) == [
        "discovery -> scenario -> runner -> ground_station -> discovery "
        "(of discovery, ground_station, runner, scenario)"]
    edges["scenario"] = set()
    assert import_cycles(edges) == []
    assert import_cycles({"a": {"b"}, "b": {"a", "c"}, "c": set()}) == [
        "a -> b -> a (of a, b)"]


def test_no_modules_import_each_other_in_a_cycle():
    """Lazy imports (inside functions) count: a cycle of any length."""
    cycles = import_cycles(project_edges())
    assert not cycles, "\n".join(cycles)



def scenario_of(name: str) -> str:
    """The scenario a module belongs to:
    ``uavlab.scenarios.collision_free.report`` and
    ``uavlab.scenarios._tracking_station`` (a private helper) belong to
    ``uavlab.scenarios.collision_free`` and ``uavlab.scenarios.tracking``."""
    prefix = "uavlab.scenarios."
    own = ".".join(name.split(".")[:3])
    if own.startswith(prefix + "_"):
        helper = own.removeprefix(prefix + "_")
        for scenario in sorted(MODULES, key=len, reverse=True):
            if (scenario.startswith(prefix) and scenario.count(".") == 2
                    and helper.startswith(
                        scenario.removeprefix(prefix) + "_")):
                return scenario
    return own


def test_a_scenario_owns_its_package_and_private_helpers():
    assert scenario_of("uavlab.scenarios.collision_free.report") == (
        "uavlab.scenarios.collision_free")
    assert scenario_of("uavlab.scenarios._tracking_station") == (
        "uavlab.scenarios.tracking")
    assert scenario_of("uavlab.scenarios.tracking") == (
        "uavlab.scenarios.tracking")


def test_no_scenario_imports_another_scenario():
    bad = sorted({f"{where(name, line)} imports {target}"
                  for name, found in IMPORTS.items()
                  if top(name) == "scenarios"
                  for target, line, _ in found
                  if top(target) == "scenarios"
                  and target != "uavlab.scenarios"
                  and scenario_of(target) != scenario_of(name)})
    assert not bad, "\n".join(bad)
