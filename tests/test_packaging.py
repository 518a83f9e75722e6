"""Installed, the project adds one top-level import name, `uavlab`, and
Gymnasium makes its tasks with no ``import`` line (BUILD.md, "One import
name", "Gymnasium environments")."""

import os
import re
import subprocess
import sys
from pathlib import Path

from setuptools import find_namespace_packages

ROOT = Path(__file__).resolve().parents[1]


def _find_include() -> list[str]:
    """``[tool.setuptools.packages.find] include`` of pyproject.toml."""
    text = (ROOT / "pyproject.toml").read_text()
    section = text.split("[tool.setuptools.packages.find]", 1)[1]
    found = re.search(r"include\s*=\s*\[([^\]]*)\]", section)
    return re.findall(r'"([^"]+)"', found[1])


def test_the_wheel_holds_one_top_level_package():
    """What setuptools packages (its ``find`` with pyproject's include,
    namespaces on as in pyproject) is `uavlab` and its subpackages."""
    packages = find_namespace_packages(str(ROOT), include=_find_include())
    assert {p.split(".")[0] for p in packages} == {"uavlab"}
    for layer in ("systems", "blocks", "diagrams", "scenarios", "envs"):
        assert f"uavlab.{layer}" in packages


def test_no_importable_folder_outside_the_package():
    """No folder of the checkout but `uavlab/` is a package (one with an
    ``__init__.py``) that pytest's ``pythonpath = ["."]`` would make a
    second top-level name."""
    stray = sorted(d.name for d in ROOT.iterdir()
                   if (d / "__init__.py").is_file() and d.name != "uavlab")
    assert not stray, stray


def test_gymnasium_makes_a_task_with_no_import():
    """A fresh interpreter imports only gymnasium; the id's module prefix
    has Gymnasium import (and so register) `uavlab.envs`."""
    code = ("import sys, gymnasium\n"
            "assert 'uavlab' not in sys.modules\n"
            "env = gymnasium.make('uavlab.envs:uavlab/Tracking-v0')\n"
            "print(type(env.unwrapped).__module__)\n")
    path = os.pathsep.join([str(ROOT)] + [
        p for p in [os.environ.get("PYTHONPATH")] if p])
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=path),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "uavlab.envs.tracking"
