"""Typed scenario configuration: frozen dataclasses loaded from YAML.

A scenario's configuration is a (nested) frozen dataclass whose defaults are
the thesis's values. `load_config` layers, in order: the dataclass defaults,
a YAML file, dotted ``key=value`` overrides (``--set reference.shape=circle``)
and returns a new instance, type-checked field by field. Anything wrong raises
`ConfigError`, whose message is one line naming the field and what is allowed.
`ConfigError` and the ``require*`` helpers live in `uavlab.systems.validation` (the
systems' parameter dataclasses use them) and are re-exported here.

One rule for values (BUILD.md, "Values"):

- every ``float`` field (and every float entry of a tuple/list field) must
  be finite; a dataclass lists the fields where ``inf`` means something in
  a class attribute ``_ALLOW_INF = ("field", ...)`` (e.g. ``ImuParams``'s
  ``*_bias_tau_s``: inf is a constant bias); NaN is never allowed;
- the top-level ``seed`` is an integer in ``[0, MAX_SEED]``: the stream
  seeds ``1000 * seed + 100 * instance + stream`` (`uavlab.blocks.seeding`) plus a
  frame index must fit OpenCV's 32-bit ``cv2.setRNGSeed``; numpy's
  generators take any non-negative integer;
- a nested ``seed`` is a stream id, an integer in ``[0, MAX_STREAM)``;
- the top-level ``duration`` is finite, > 0 and at most `MAX_DURATION`;
- every number has an upper bound too (`field_bounds`): a dataclass's
  class attribute ``_BOUNDS = {"field": (low, high)}`` (either None) says
  it for a field (``ArDroneParams.substeps``, ``ParticleFilterParams.
  particles`` ...); without one, a sample rate (a field named ``rate``,
  ``*_rate``, ``*_hz`` or ``*_rate_hz``) is at most `MAX_RATE_HZ`, a
  period or time step (``period``, ``*_period``, ``*_period_s``,
  ``*time_step``, ``*physics_step``) is 0 or at least `MIN_PERIOD_S`, an
  integer is within +-`MAX_INT` and a float within +-`MAX_FLOAT`;
- a file the configuration names (``--config``, a field named ``path`` or
  ``*_path``) must be a regular file below a size cap, and the YAML is
  read by a loader that refuses aliases, duplicate keys and nesting past
  `MAX_YAML_DEPTH` (`safe_yaml`).

A value quoted in an error message is cut to `MAX_SHOWN` characters.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import re
import stat
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from uavlab.systems.validation import (  # noqa: F401 - re-exported
    ConfigError,
    require,
    require_nonnegative,
    require_positive,
)


ALLOW_INF_ATTRIBUTE = "_ALLOW_INF"
BOUNDS_ATTRIBUTE = "_BOUNDS"
MAX_INT = 100_000  # any integer field without its own bound
MAX_FLOAT = 1e9  # any float field (and float entry) without its own bound
MAX_RATE_HZ = 1e4  # a sample rate [Hz]
MIN_PERIOD_S = 1e-4  # a period or time step [s] (0 allowed: "continuous")
MAX_DURATION = 1e6  # simulated seconds of one run (about 11.6 days)
MAX_CONFIG_BYTES = 1 << 20  # --config
MAX_DATA_BYTES = 64 << 20  # a replay file a field names (gps.path ...)
MAX_YAML_DEPTH = 32  # nested mappings/lists in a YAML text
MAX_SHOWN = 80  # characters of a value quoted in an error message
_RATE = re.compile(r"(^|_)rate$|_hz$")
_PERIOD = re.compile(r"(^|_)period(_s)?$|time_step$|physics_step$")
_PATH = re.compile(r"(^|_)path$")
# 1000 * MAX_SEED + 999 + a frame index < 2**31: cv2.setRNGSeed's int.
MAX_SEED = 2_000_000
MAX_STREAM = 100  # uavlab.blocks.seeding.MAX_STREAM: stream ids of nested seeds


def _allows_inf(cls) -> tuple:
    return tuple(getattr(cls, ALLOW_INF_ATTRIBUTE, ()) or ())


def shown(value) -> str:
    """``repr(value)`` cut to `MAX_SHOWN` characters (for messages)."""
    return cut(repr(value))


def cut(text: str, limit: int = MAX_SHOWN) -> str:
    """`text` cut to `limit` characters ("..." at the end when cut)."""
    text = str(text)
    return text if len(text) <= limit else text[:limit - 3] + "..."


# ------------------------------------------------------------ YAML

class _Refused(yaml.YAMLError):
    """A YAML text the strict loader will not read (one line)."""


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without its ways to hang or surprise: an alias
    (``*a``: a "billion laughs" bomb grows from a few hundred bytes), a
    duplicate key (the last one would win silently) or nesting deeper than
    `MAX_YAML_DEPTH` (the composer recurses) is refused."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise _Refused(f"line {mark.line + 1}: aliases (*name) are "
                           "not allowed; write the value out")
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused(f"line {mark.line + 1}: nested deeper than "
                               f"{MAX_YAML_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: PyYAML says so below
                continue
            if duplicate:
                raise _Refused(f"line {key_node.start_mark.line + 1}: key "
                               f"{shown(key)} given twice")
        return super().construct_mapping(node, deep)


def safe_yaml(text: str):
    """`yaml.safe_load` of `text` with `_StrictLoader`; raises
    `yaml.YAMLError` (a `_Refused` says why in one line)."""
    loader = _StrictLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def check_regular_file(path, field: str, max_bytes: int = MAX_DATA_BYTES,
                       missing_ok: bool = False) -> os.stat_result | None:
    """ConfigError on `field` unless `path` is a regular file (a link to
    one is fine) of at most `max_bytes`: a folder, a named pipe (reading
    it blocks), a device (``/dev/zero`` never ends), a socket, a broken
    link or a link loop is one line each. A missing file is an error too,
    unless `missing_ok` (None then: the caller looks elsewhere)."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        if os.path.islink(p):
            raise ConfigError(field, f"{p} is a broken link") from None
        if missing_ok:
            return None
        raise ConfigError(field, f"file not found: {p}") from None
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise ConfigError(field, f"{p} is a symbolic link loop"
                              ) from None
        raise ConfigError(field, f"cannot be read ({e.strerror}): {p}"
                          ) from None
    mode = st.st_mode
    kind = ("a folder" if stat.S_ISDIR(mode) else
            "a named pipe (FIFO)" if stat.S_ISFIFO(mode) else
            "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else
            None if stat.S_ISREG(mode) else "not a regular file")
    if kind is not None:
        raise ConfigError(field, f"{p} is {kind}; expected a regular file")
    if st.st_size > max_bytes:
        raise ConfigError(field, f"{p} has {st.st_size} bytes; the limit "
                          f"is {max_bytes}")
    return st


# ------------------------------------------------------------ bounds

def field_bounds(cls, name: str, tp=float) -> tuple:
    """(low, high, zero_ok) of the numbers a field of `cls` takes (`tp`:
    int or float; low/high None: no bound that side, beyond what the
    field's own ``__post_init__`` checks): the class's ``_BOUNDS`` entry,
    else the rule for its name (module docstring)."""
    table = getattr(cls, BOUNDS_ATTRIBUTE, None) or {}
    if name in table:
        low, high = table[name]
        return low, high, False
    limit = MAX_INT if tp is int else MAX_FLOAT
    if name == "duration":
        return None, MAX_DURATION, False
    if _RATE.search(name):
        return -limit, MAX_RATE_HZ, False
    if _PERIOD.search(name):
        return MIN_PERIOD_S, limit, True
    return -limit, limit, False


def _check_bounds(value, bounds, field: str, allow_inf: bool) -> None:
    """ConfigError unless every number in `value` is within `bounds`."""
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_bounds(v, bounds, f"{field}[{i}]", allow_inf)
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if allow_inf and math.isinf(value):
        return
    low, high, zero_ok = bounds
    if zero_ok and value == 0:
        return
    if (low is None or value >= low) and (high is None or value <= high):
        return
    if high is not None and value > high:
        what = f"at most {high:g}"
    elif zero_ok:
        what = f"0 (continuous) or a period of at least {low:g} s"
    else:
        what = f"at least {low:g}"
    raise ConfigError(field, f"got {shown(value)}; expected {what} "
                      "(BUILD.md, Values)")


def _numeric_kind(tp):
    """int or float when `tp` holds numbers (directly, in a tuple/list or
    an Optional), else None."""
    if tp in (int, float):
        return tp
    for arg in get_args(tp):
        kind = _numeric_kind(arg) if arg is not Ellipsis else None
        if kind is not None:
            return kind
    return None


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + "|".join(str(a) for a in get_args(tp))
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    if origin in (tuple, list):
        args = get_args(tp)
        inner = _type_name(args[0]) if args else "values"
        return f"a list of {inner}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp))
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp, field: str, allow_inf: bool = False):
    """Returns `value` converted to type `tp`, or raises ConfigError.
    A float must be finite unless `allow_inf` (NaN never)."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        allowed = get_args(tp)
        for a in allowed:
            if value == a or (isinstance(a, str) and str(value) == a):
                return a
        raise ConfigError(
            field,
            f"got {shown(value)}; allowed: {'|'.join(str(a) for a in allowed)}",
        )
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, field, allow_inf)
            except ConfigError:
                pass
        raise ConfigError(field, f"got {shown(value)}; expected {_type_name(tp)}")
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(field, f"got {shown(value)}; expected a mapping")
        return _build(tp, value, field + ".")
    if origin in (tuple, list):
        if isinstance(value, str):
            try:
                value = safe_yaml(value)
            except yaml.YAMLError as e:
                why = str(e) if isinstance(e, _Refused) else "not YAML"
                raise ConfigError(field, f"got {shown(value)}; expected "
                                  f"{_type_name(tp)} ({why})") from None
        if not isinstance(value, (list, tuple)):
            raise ConfigError(field, f"got {shown(value)}; expected {_type_name(tp)}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(
                    field, f"got {len(value)} values; expected {len(args)}"
                )
            items = [
                _coerce(v, a, f"{field}[{i}]", allow_inf)
                for i, (v, a) in enumerate(zip(value, args))
            ]
        else:
            inner = args[0] if args else Any
            items = [
                _coerce(v, inner, f"{field}[{i}]", allow_inf)
                for i, v in enumerate(value)
            ]
        return tuple(items) if origin is tuple else list(items)
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise ConfigError(field, f"got {shown(value)}; expected true|false")
    if tp is int:
        if isinstance(value, bool):
            raise ConfigError(field, f"got {shown(value)}; expected an integer")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
        raise ConfigError(field, f"got {shown(value)}; expected an integer")
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(field, f"got {shown(value)}; expected a number")
        try:
            result = float(value)
        except (TypeError, ValueError):
            raise ConfigError(field, f"got {shown(value)}; expected a number")
        if math.isnan(result):
            raise ConfigError(field, "got NaN; expected "
                              + ("a number or inf" if allow_inf
                                 else "a finite number"))
        if math.isinf(result) and not allow_inf:
            raise ConfigError(field, f"got {result}; expected a finite "
                              "number (inf is allowed only where a field "
                              "documents it)")
        return result
    if tp is str:
        if isinstance(value, (dict, list)):
            raise ConfigError(field, f"got {shown(value)}; expected a string")
        return str(value)
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(field, f"got {shown(value)}; expected {_type_name(tp)}")


def _field_types(cls) -> dict:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init}


def _build(cls, data: dict, prefix: str = ""):
    """Instantiates dataclass `cls` from `data`, defaults filling the rest."""
    types_by_name = _field_types(cls)
    unknown = sorted(set(data) - set(types_by_name))
    if unknown:
        raise ConfigError(
            prefix + cut(unknown[0]),
            "unknown field; allowed: " + ", ".join(sorted(types_by_name)),
        )
    allow = _allows_inf(cls)
    kwargs = {
        name: _coerce(value, types_by_name[name], prefix + name,
                      name in allow)
        for name, value in data.items()
    }
    if "seed" in kwargs and types_by_name.get("seed") is int:
        _check_seed(kwargs["seed"], prefix + "seed", top_level=not prefix)
    for name, value in kwargs.items():
        tp = types_by_name[name]
        kind = _numeric_kind(tp)
        if kind is not None and name != "seed":
            _check_bounds(value, field_bounds(cls, name, kind),
                          prefix + name, name in allow)
        if (_PATH.search(name) and isinstance(value, str) and value
                and _numeric_kind(tp) is None):
            # a replay file: regular and capped before a system opens it
            # (a relative name not found here is looked up by the system)
            check_regular_file(value, prefix + name, missing_ok=True)
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a dataclass's own check: cut its message
        message = cut(e.message, 3 * MAX_SHOWN)
        if prefix and not e.field.startswith(prefix):
            raise ConfigError(prefix + e.field, message) from None
        if message != e.message:
            raise ConfigError(e.field, message) from None
        raise


def _check_seed(seed: int, field: str, top_level: bool) -> None:
    if top_level:
        if not 0 <= seed <= MAX_SEED:
            raise ConfigError(field, f"got {seed}; expected an integer in "
                              f"[0, {MAX_SEED}] (it must fit every random "
                              "generator the run uses)")
    elif not 0 <= seed < MAX_STREAM:
        raise ConfigError(field, f"got {seed}; expected a noise stream id, "
                          f"an integer in [0, {MAX_STREAM}) (uavlab/blocks/"
                          "seeding.py)")


def check_duration(duration) -> None:
    """``duration``: finite and > 0 (also for ``--duration``)."""
    if duration is None:
        return
    if not (isinstance(duration, (int, float)) and math.isfinite(duration)
            and duration > 0):
        raise ConfigError("duration", f"got {shown(duration)}; expected a "
                          "finite number of seconds > 0")
    if duration > MAX_DURATION:
        raise ConfigError("duration", f"got {duration:g}; expected at most "
                          f"{MAX_DURATION:g} s (BUILD.md, Values)")


def to_dict(config) -> dict:
    """The configuration as plain YAML-able data (tuples become lists)."""

    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name))
                    for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    return plain(config)


def _set_dotted(data: dict, key: str, value) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        child = node.get(p)
        if not isinstance(child, dict):
            child = {}
            node[p] = child
        node = child
    node[parts[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """Splits ``key=value``; the value is parsed as YAML (numbers, lists)."""
    if "=" not in text:
        raise ConfigError(cut(text), "an override must look like key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(cut(text), "an override must look like key=value")
    try:
        value = safe_yaml(raw) if raw.strip() else ""
    except _Refused as e:
        raise ConfigError(key, str(e)) from None
    except yaml.YAMLError:
        value = raw
    return key, value


def merge_overrides(cls, data: dict, overrides) -> dict:
    """Applies dotted overrides to raw data, checking each key exists."""
    data = dict(data)
    for text in overrides or ():
        key, value = parse_override(text)
        tp = cls
        for i, part in enumerate(key.split(".")):
            if not dataclasses.is_dataclass(tp):
                raise ConfigError(cut(key), "is not a nested field")
            types_by_name = _field_types(tp)
            if part not in types_by_name:
                where = cut(".".join(key.split(".")[:i + 1]))
                raise ConfigError(
                    where,
                    "unknown field; allowed: " + ", ".join(sorted(types_by_name)),
                )
            tp = types_by_name[part]
        _set_dotted(data, key, value)
    return data


def load_config(cls, path=None, overrides=(), **top_level):
    """Builds a `cls` from defaults, a YAML file, overrides and keywords.

    `top_level` entries that are not None override top-level fields (used by
    the runner for --seed and --duration).
    """
    data = to_dict(cls())
    if path is not None:
        path = Path(path)
        check_regular_file(path, "--config", MAX_CONFIG_BYTES)
        try:
            with open(path, "rb") as f:
                raw = f.read(MAX_CONFIG_BYTES + 1)
            if len(raw) > MAX_CONFIG_BYTES:  # it grew since the check
                raise ConfigError("--config", f"{path} has more than "
                                  f"{MAX_CONFIG_BYTES} bytes")
            loaded = safe_yaml(raw.decode("utf-8")) or {}
        except UnicodeDecodeError as e:
            raise ConfigError("--config", f"not UTF-8 text (byte {e.start}): "
                              f"{path}") from None
        except OSError as e:
            raise ConfigError("--config", f"cannot be read ({e.strerror}): "
                              f"{path}") from None
        except _Refused as e:
            raise ConfigError("--config", f"{e} ({path})") from None
        except yaml.YAMLError as e:
            line = getattr(getattr(e, "problem_mark", None), "line", None)
            where = f" (line {line + 1})" if line is not None else ""
            raise ConfigError("--config",
                              f"not valid YAML{where}: {path}") from None
        if not isinstance(loaded, dict):
            raise ConfigError("--config", f"expected a mapping in {path}")
        _deep_update(data, loaded, cls)
    data = merge_overrides(cls, data, overrides)
    for key, value in top_level.items():
        if value is not None:
            if key not in _field_types(cls):
                raise ConfigError(key, "this scenario has no such field")
            data[key] = value
    config = _build(cls, data)
    if "duration" in _field_types(cls):
        check_duration(getattr(config, "duration"))
    return config


def _deep_update(base: dict, new: dict, cls, prefix: str = "") -> None:
    types_by_name = _field_types(cls)
    for key, value in new.items():
        if key not in types_by_name:
            raise ConfigError(
                prefix + cut(key),
                "unknown field; allowed: " + ", ".join(sorted(types_by_name)),
            )
        tp = types_by_name[key]
        if (dataclasses.is_dataclass(tp) and isinstance(value, dict)
                and isinstance(base.get(key), dict)):
            _deep_update(base[key], value, tp, prefix + key + ".")
        else:
            base[key] = value
