"""Finding a scenario from its spec: a built-in name, a file or a module.

A spec is one of:

- a built-in scenario's name, ``gps-fusion`` (``uavlab/scenarios/gps_fusion.py``'s
  ``SCENARIO``);
- a Python file, ``path/to/my_scenario.py`` (its module-level
  ``SCENARIO``) or ``path/to/my_scenario.py:ATTR``;
- an importable module's attribute, ``package.module:ATTR``.

The attribute must be a `uavlab.scenario.Scenario`. Anything else raises
`ScenarioError` (a `ConfigError`: one line ``scenario: ...``, exit code 2).
This is the only framework module that imports ``scenarios``, and only
inside functions (`importlib`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import pkgutil
import re
import sys
import traceback
from pathlib import Path

from uavlab.config import ConfigError
from uavlab.scenario import Scenario

_FILE_SPEC = re.compile(r"(?P<path>.+\.py)(?::(?P<attr>[A-Za-z_]\w*))?")
_MODULE_SPEC = re.compile(r"(?P<module>[A-Za-z_][\w.]*):(?P<attr>[A-Za-z_]\w*)")
SPEC_FORMS = "a scenario name, FILE.py[:ATTR] or package.module:ATTR"


class ScenarioError(ConfigError):
    """A scenario spec that names no runnable scenario."""

    def __init__(self, message: str):
        self.field = "scenario"
        self.message = message
        ValueError.__init__(self, f"scenario: {message}")


def module_name(scenario_name: str) -> str:
    """``gps-fusion`` lives in ``uavlab/scenarios/gps_fusion.py``."""
    return "uavlab.scenarios." + scenario_name.replace("-", "_")


def discover() -> dict[str, Scenario | Exception]:
    """Every built-in scenario module's `SCENARIO`, or the error importing
    it."""
    import uavlab.scenarios

    found: dict[str, Scenario | Exception] = {}
    for info in sorted(pkgutil.iter_modules(uavlab.scenarios.__path__),
                       key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        try:
            module = importlib.import_module(f"uavlab.scenarios.{info.name}")
        except Exception as e:  # a broken module must not hide the others
            found[info.name.replace("_", "-")] = e
            continue
        scenario = getattr(module, "SCENARIO", None)
        if isinstance(scenario, Scenario):
            found[scenario.name] = scenario
    return found


def live_scenarios() -> list[str]:
    """The built-in scenarios that run ``--live`` (`Scenario.supports_live`),
    sorted."""
    return sorted(name for name, s in discover().items()
                  if isinstance(s, Scenario) and s.supports_live)


def get_scenario(name: str) -> Scenario:
    """The built-in scenario called `name`; ScenarioError listing the known
    ones, or saying why its module cannot be imported."""
    try:
        module = importlib.import_module(module_name(name))
    except ModuleNotFoundError as e:
        package = module_name(name).rpartition(".")[0]
        if e.name in (module_name(name), package):
            known = [n for n, s in discover().items()
                     if isinstance(s, Scenario)]
            names = "|".join(known) + ", " if known else ""
            raise ScenarioError(f"unknown scenario '{name}'; allowed: "
                                f"{names}a FILE.py or package.module:ATTR"
                                ) from None
        raise ScenarioError(f"cannot import {module_name(name)}: "
                            f"{_first_line(e)}") from e
    except Exception as e:
        raise ScenarioError(f"cannot import {module_name(name)}: "
                            f"{_first_line(e)}") from e
    return _as_scenario(getattr(module, "SCENARIO", None), name, "SCENARIO")


def default_config_path(scenario: Scenario) -> Path:
    """A built-in scenario's documented defaults,
    ``uavlab/scenarios/configs/<name>.yaml``. The file need not exist (a user
    scenario has none): the defaults are always the config dataclass's."""
    import uavlab.scenarios

    return Path(uavlab.scenarios.__file__).parent / "configs" / f"{scenario.name}.yaml"


def _first_line(error: BaseException) -> str:
    """``Type: message (at file:line)``: the error and where it was raised
    (for a SyntaxError, the offending line)."""
    text = str(error).strip()
    first = text.splitlines()[0] if text else ""
    if isinstance(error, SyntaxError) and error.lineno:
        first = error.msg
        where = f"{error.filename}:{error.lineno}"
    else:
        frames = traceback.extract_tb(error.__traceback__)
        where = f"{frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return f"{type(error).__name__}: {first}" + (f" (at {where})"
                                                 if where else "")


def _as_scenario(value, spec: str, attr: str) -> Scenario:
    if value is None:
        raise ScenarioError(f"{spec} has no attribute {attr}")
    if not isinstance(value, Scenario):
        raise ScenarioError(f"{spec}:{attr} is a {type(value).__name__}, "
                            "not a uavlab.scenario.Scenario")
    return value


def load_file(path) -> object:
    """Imports a Python file as a module (once per absolute path), with its
    folder on ``sys.path`` as ``python FILE.py`` would have it."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"file not found: {path}")
    path = path.resolve()
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:10]
    stem = re.sub(r"\W", "_", path.stem)
    name = f"_uavlab_user_{stem}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    folder = str(path.parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look it up
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        del sys.modules[name]
        raise ScenarioError(f"cannot import {path}: {_first_line(e)}") \
            from e
    return module


def _import_module(name: str):
    if "" not in sys.path and str(Path.cwd()) not in sys.path:
        sys.path.append(str(Path.cwd()))  # as ``python -m`` finds modules
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name and (name == e.name or name.startswith(e.name + ".")):
            raise ScenarioError(f"no module named '{name}'") from None
        raise ScenarioError(f"cannot import {name}: {_first_line(e)}") \
            from e
    except Exception as e:
        raise ScenarioError(f"cannot import {name}: {_first_line(e)}") \
            from e


def resolve_scenario(spec) -> Scenario:
    """The `Scenario` a spec names (see the module's docstring)."""
    if isinstance(spec, Scenario):
        return spec
    spec = str(spec).strip()
    file_spec = _FILE_SPEC.fullmatch(spec)
    if file_spec:
        attr = file_spec.group("attr") or "SCENARIO"
        module = load_file(file_spec.group("path"))
        return _as_scenario(getattr(module, attr, None),
                            file_spec.group("path"), attr)
    module_spec = _MODULE_SPEC.fullmatch(spec)
    if module_spec:
        module = _import_module(module_spec.group("module"))
        attr = module_spec.group("attr")
        return _as_scenario(getattr(module, attr, None),
                            module_spec.group("module"), attr)
    if not re.fullmatch(r"[A-Za-z0-9_-]+", spec):
        raise ScenarioError(f"cannot read {spec!r}; expected {SPEC_FORMS}")
    return get_scenario(spec)


def canonical_spec(spec: str) -> str:
    """`spec` with a file's path made absolute, so that another process
    (a Dask worker) resolves the same scenario from any folder."""
    file_spec = _FILE_SPEC.fullmatch(str(spec).strip())
    if not file_spec:
        return str(spec).strip()
    path = str(Path(file_spec.group("path")).resolve())
    attr = file_spec.group("attr")
    return f"{path}:{attr}" if attr else path
