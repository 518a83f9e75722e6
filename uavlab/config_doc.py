"""Self-describing configurations: every settable key with its default,
unit and one-line doc, read from the config dataclasses themselves.

- `fields(config_type)`: one `FieldDoc` per leaf key (dotted, as ``--set``
  takes it), its default, type, unit and doc. The doc and unit come from
  the dataclass's docstring (``name: text [unit].`` lines, ``a, b [unit]:
  text`` groups) or the field's trailing ``# comment`` in the source; the
  unit from a final ``[...]``, a comment that is only a unit
  (``# rad/s``), or a ``_hz``/``_s``/``_m``/``_deg`` name suffix; where
  none says, it is omitted.
- `key_listing(config_type)`: the table ``uavlab run <scenario> --help``
  prints after its options (`add_scenario_help`).
- `default_yaml(scenario)`: the complete default YAML with the docs as
  comments: what ``uavlab config <scenario>`` prints and what
  ``uavlab/scenarios/configs/<name>.yaml`` holds (``python -m uavlab.config_doc
  --write`` regenerates them, ``--check`` exits 1 when one is stale;
  `tests/uavlab/test_config_doc.py` checks they are current).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import io
import re
import sys
import textwrap
import tokenize
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from uavlab.config import _field_types, _type_name, to_dict

_UNIT_SUFFIXES = {"_hz": "Hz", "_s": "s", "_m": "m", "_deg": "deg",
                  "_ms": "ms", "_rad": "rad"}
_UNIT_TOKEN = re.compile(r"^[A-Za-z0-9/^*.\-²°%]+(?: ?[A-Za-z0-9/^*.\-²°%]+)?$")


_TOP_LEVEL = {  # every scenario's two, where its dataclass says nothing
    "duration": ("simulated seconds (--duration)", "s"),
    "seed": ("the run seed of every noise source (--seed; "
             "uavlab/blocks/seeding.py)", ""),
}


@dataclass(frozen=True)
class FieldDoc:
    key: str  # dotted, as --set takes it
    default: Any  # YAML-able
    type: str
    unit: str = ""
    doc: str = ""


def _looks_like_unit(text: str) -> bool:
    text = text.strip()
    return (bool(text) and len(text) <= 12 and "," not in text
            and _UNIT_TOKEN.match(text) is not None
            and not text.replace(".", "").replace("-", "").isdigit())


def split_unit(text: str) -> tuple[str, str]:
    """(doc without its unit, unit) of ``'flight height [m] (ch. 3)'``:
    the first ``[...]`` that reads as a unit."""
    text = " ".join(text.split()).replace("``", "`")
    for m in re.finditer(r"\s*\[([^\[\]]{1,16})\]", text):
        if _looks_like_unit(m.group(1)):
            doc = (text[:m.start()] + text[m.end():]).strip()
            return doc.rstrip(" .;:,"), m.group(1).strip()
    return text.rstrip(), ""


def _first_sentence(text: str, width: int = 64) -> str:
    text = " ".join(text.split()).replace("``", "`")
    m = re.search(r"(?<![.\w][a-z])\.\s", text + " ")
    if m and m.start() > 10:
        text = text[:m.start()]
    text = text.rstrip(" .")
    if len(text) > width and "; " in text[10:]:
        text = text[:10 + text[10:].index("; ")]
    return text if len(text) <= width else text[:width - 3].rstrip() + "..."


def _docstring_entries(cls) -> dict[str, tuple[str, str]]:
    """``{field: (doc, unit)}`` from ``name: text`` / ``a, b [u]: text``
    lines of the class docstring (continuation lines indented deeper)."""
    doc = inspect.getdoc(cls) or ""
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, tuple[str, str]] = {}
    lines = doc.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"^(\s*)([A-Za-z_][\w ,\[\]/^*.\-]*?):\s+(.*)$", line)
        head = m.group(2) if m else ""
        parts = _name_parts(head) if m else []
        if parts and all(n in names for n, _ in parts):
            indent = len(m.group(1))
            text = m.group(3)
            j = i + 1
            while j < len(lines) and lines[j].strip() and (
                    len(lines[j]) - len(lines[j].lstrip()) > indent):
                text += " " + lines[j].strip()
                j += 1
            body, unit = split_unit(text)
            if len(parts) > 1:
                unit = ""  # a shared text's unit may be one name's only
            for name, own_unit in parts:
                out.setdefault(name, (body, own_unit or unit))
            i = j
        else:
            i += 1
    return out


def _name_parts(head: str) -> list[tuple[str, str]]:
    """``'k_px, k_py [1/s^2], k_dx'`` -> [(k_px, 1/s^2), (k_py, 1/s^2),
    (k_dx, '')]: a bracket names the unit of the names before it."""
    out, pending = [], []
    for token in [t.strip() for t in head.split(",") if t.strip()]:
        m = re.fullmatch(r"([A-Za-z_]\w*)(?:\s*\[([^\]]+)\])?", token)
        if not m:
            return []
        pending.append(m.group(1))
        if m.group(2):
            out += [(n, m.group(2).strip()) for n in pending]
            pending = []
    return out + [(n, "") for n in pending]


@lru_cache(maxsize=None)
def _source_comments(cls) -> dict[str, str]:
    """``{field: trailing comment}`` of ``name: type = value  # comment``."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    comments = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    out = {}
    for node in ast.parse(source).body[0].body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target,
                                                          ast.Name):
            line = getattr(node, "end_lineno", node.lineno)
            if line in comments:
                out[node.target.id] = comments[line]
    return out


def _doc_and_unit(cls, name: str) -> tuple[str, str]:
    doc, unit = _docstring_entries(cls).get(name, ("", ""))
    comment = _source_comments(cls).get(name, "")
    if comment:
        if _looks_like_unit(comment.strip("[]")):
            unit = unit or comment.strip("[]")
        else:
            body, comment_unit = split_unit(comment)
            doc = doc or body
            unit = unit or comment_unit
    if not unit:
        for suffix, u in _UNIT_SUFFIXES.items():
            if name.endswith(suffix):
                unit = u
                break
    return _first_sentence(doc), unit


def fields(config_type, prefix: str = "", instance=None) -> list[FieldDoc]:
    """Every leaf key of `config_type` (defaults of `instance`, or of a
    default-constructed one), nested dataclasses flattened to dotted keys.
    """
    instance = config_type() if instance is None else instance
    types = _field_types(config_type)
    out = []
    for f in dataclasses.fields(config_type):
        if not f.init:
            continue
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            out += fields(type(value), f"{prefix}{f.name}.", value)
            continue
        doc, unit = _doc_and_unit(config_type, f.name)
        if not prefix and f.name in _TOP_LEVEL:
            doc, unit = doc or _TOP_LEVEL[f.name][0], _TOP_LEVEL[f.name][1]
        out.append(FieldDoc(prefix + f.name, to_dict(value),
                            _type_name(types[f.name]), unit, doc))
    return out


def _group_docs(config_type, prefix="", instance=None) -> dict[str, str]:
    """``{dotted key of a nested dataclass: its one-line doc}``."""
    instance = config_type() if instance is None else instance
    out = {}
    for f in dataclasses.fields(config_type):
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            doc, unit = _doc_and_unit(config_type, f.name)
            if not doc:
                summary = (inspect.getdoc(type(value)) or "").split("\n\n")
                doc = _first_sentence(summary[0])
            out[prefix + f.name] = doc
            out.update(_group_docs(type(value), f"{prefix}{f.name}.",
                                   value))
    return out


def _flow(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=10_000).strip()
    if text.endswith("\n..."):
        text = text[:-4].rstrip()
    elif text.endswith("..."):
        text = text[:-3].rstrip()
    return text


def key_listing(config_type) -> str:
    """One line per settable key: key, default, unit, doc."""
    rows = [(f.key, _flow(f.default), f.unit, f.doc or f.type)
            for f in fields(config_type)]
    kw = max(len(r[0]) for r in rows)
    dw = min(max(len(r[1]) for r in rows), 16)
    lines = []
    for key, default, unit, doc in rows:
        unit = f"[{unit}]" if unit else ""
        if len(default) > dw:
            lines.append(f"  {key:<{kw}}  {default}")
            lines.append(f"  {'':<{kw}}  {'':<{dw}}  {unit:<9} {doc}"
                         .rstrip())
        else:
            lines.append(f"  {key:<{kw}}  {default:<{dw}}  {unit:<9} {doc}"
                         .rstrip())
    return "\n".join(lines)


def _comment(doc: str, unit: str) -> str:
    text = doc + (f" [{unit}]" if unit else "")
    return f"  # {text}" if text.strip() else ""


def default_yaml(scenario) -> str:
    """The complete default configuration of `scenario` as commented YAML
    (loads back to exactly the dataclass defaults)."""
    cls = scenario.config_type
    lines = [
        f"# {scenario.name}: every key and its default ({cls.__name__}).",
        "# Generated by `python -m uavlab.config_doc --write` from the "
        "dataclasses",
        "# (`uavlab config <name>` prints it): do not edit; copy it, edit "
        "and pass",
        "# with --config FILE, or set one key with --set key=value "
        "(`uavlab run",
        f"# {scenario.name} --help` lists them).",
    ]
    groups = _group_docs(cls)
    opened: list[str] = []
    for f in fields(cls):
        parts = f.key.split(".")
        for depth in range(len(parts) - 1):
            path = ".".join(parts[:depth + 1])
            if len(opened) > depth and opened[depth] == path:
                continue
            del opened[depth:]
            opened.append(path)
            lines.append("  " * depth + f"{parts[depth]}:"
                         + _comment(groups.get(path, ""), ""))
        del opened[len(parts) - 1:]
        lines.append("  " * (len(parts) - 1) + f"{parts[-1]}: "
                     f"{_flow(f.default)}" + _comment(f.doc, f.unit))
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------ commands

def add_parser(subparsers) -> None:
    """``uavlab config <scenario>``: prints the complete default YAML."""
    p = subparsers.add_parser(
        "config", help="print a scenario's complete default YAML",
        description="Prints every key of the scenario's configuration with "
                    "its default, unit and doc, as YAML that --config "
                    "takes.")
    p.add_argument("scenario", help="a scenario name (uavlab list), "
                   "FILE.py[:ATTR] or package.module:ATTR")
    p.set_defaults(func=_config_command)


def _config_command(args) -> int:
    from uavlab.discovery import resolve_scenario

    sys.stdout.write(default_yaml(resolve_scenario(args.scenario)))
    return 0


def add_scenario_help(parser, argv) -> None:
    """For ``uavlab run <scenario> --help``: the run parser's help ends
    with the scenario's keys (`key_listing`). Does nothing otherwise, or
    when the scenario cannot be resolved (the run then reports it)."""
    argv = list(argv)
    if not argv or argv[0] != "run" or not ({"-h", "--help"} & set(argv)):
        return
    spec = next((a for a in argv[1:] if not a.startswith("-")), None)
    if spec is None:
        return
    try:
        from uavlab.discovery import resolve_scenario

        scenario = resolve_scenario(spec)
    except Exception:  # noqa: BLE001 - the normal help still prints
        return
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            run = action.choices.get("run")
            if run is not None:
                run.formatter_class = argparse.RawDescriptionHelpFormatter
                run.description = "\n\n".join(
                    textwrap.fill(text, 79) for text in (
                        run.description or "",
                        f"{scenario.name}: {scenario.description}"))
                run.epilog = (f"settable keys of {scenario.name} (--set "
                              f"KEY=VALUE; `uavlab config {scenario.name}` "
                              "prints them as YAML):\n"
                              + key_listing(scenario.config_type))


def shipped_configs() -> dict[str, tuple[Path, str]]:
    """``{scenario name: (its uavlab/scenarios/configs YAML, generated text)}``
    for the built-in scenarios."""
    from uavlab.discovery import default_config_path, discover
    from uavlab.scenario import Scenario

    return {name: (default_config_path(s), default_yaml(s))
            for name, s in sorted(discover().items())
            if isinstance(s, Scenario)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m uavlab.config_doc",
        description="Regenerates or checks uavlab/scenarios/configs/*.yaml.")
    p.add_argument("--write", action="store_true", help="write the files")
    p.add_argument("--check", action="store_true",
                   help="exit 1 when a file differs from the dataclasses")
    args = p.parse_args(argv)
    stale = 0
    for name, (path, text) in shipped_configs().items():
        current = path.read_text() if path.is_file() else None
        if current == text:
            continue
        stale += 1
        if args.write:
            path.write_text(text)
            print(f"wrote {path}")
        else:
            print(f"stale: {path}")
    if args.check and stale and not args.write:
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
