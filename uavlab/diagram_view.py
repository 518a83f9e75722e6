"""Seeing a built diagram: its Graphviz drawing and its port listing.

`write_diagram` renders Drake's ``GetGraphvizString`` with Graphviz's
``dot`` into ``diagram.svg`` (``diagram.dot`` and one warning line when
``dot`` is missing or fails: a run never fails for its drawing;
`start_diagram` runs ``dot`` in the background while a run simulates);
`describe_diagram` lists every system with its ports and every connection,
as ``uavlab show`` prints it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pydrake.systems.framework import Diagram, PortDataType

DEFAULT_MAX_DEPTH = 2  # the scenario's systems and one level inside them
DOT_TIMEOUT = 120.0  # [s] a huge diagram must not hang a run


def _warn(message: str) -> None:
    sys.stderr.write(f"uavlab: warning: {message}\n")


class _Dot:
    """One ``dot -Tsvg`` drawing into a file, running in the background
    from `__init__` until `wait`."""

    def __init__(self, dot_source: str, svg_path: Path,
                 timeout: float = DOT_TIMEOUT):
        self.svg_path, self.timeout = svg_path, timeout
        self.started = time.monotonic()
        dot = shutil.which("dot")
        if dot is None:
            raise RuntimeError("Graphviz 'dot' not found (bash "
                               "scripts/system-deps.sh installs it)")
        self.stderr = tempfile.TemporaryFile()  # no pipe to fill
        self.proc = subprocess.Popen(
            [dot, "-Tsvg", "-o", str(svg_path)], stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL, stderr=self.stderr)
        try:
            self.proc.stdin.write(dot_source.encode())
            self.proc.stdin.close()
        except BrokenPipeError:  # it exited without reading: `wait` says
            pass

    def wait(self) -> None:
        """Waits for the drawing; RuntimeError naming why it failed."""
        left = self.timeout - (time.monotonic() - self.started)
        try:
            code = self.proc.wait(timeout=max(left, 0.0))
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise RuntimeError(f"'dot' took over {self.timeout:.0f} s"
                               ) from None
        finally:
            self.stderr.seek(0)
            message = self.stderr.read().decode(errors="replace")
            self.stderr.close()
        if code != 0:
            first = (message.strip().splitlines() or ["no message"])[0]
            raise RuntimeError(f"'dot' failed: {first}")


def render_svg(dot_source: str, timeout: float = DOT_TIMEOUT) -> str:
    """SVG text of a Graphviz source; RuntimeError naming why not."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "drawing.svg"
        _Dot(dot_source, path, timeout).wait()
        return path.read_text()


def write_diagram(diagram, out_dir, *, max_depth: int = DEFAULT_MAX_DEPTH,
                  svg_path=None) -> Path | None:
    """Writes ``diagram.svg`` (or `svg_path`) into `out_dir`; falls back to
    ``diagram.dot`` with one warning line. Returns the file written, or
    None when not even the Graphviz source could be made."""
    return start_diagram(diagram, out_dir, max_depth=max_depth,
                         svg_path=svg_path)()


def start_diagram(diagram, out_dir, *, max_depth: int = DEFAULT_MAX_DEPTH,
                  svg_path=None):
    """`write_diagram` with ``dot`` running in the background (a run
    simulates meanwhile, on the other core); returns the call that waits
    for it and returns what `write_diagram` returns."""
    out_dir = Path(out_dir)
    svg_path = Path(svg_path) if svg_path else out_dir / "diagram.svg"
    try:
        source = diagram.GetGraphvizString(max_depth=max_depth)
    except Exception as e:  # noqa: BLE001 - a drawing never fails a run
        _warn(f"no diagram drawing: {type(e).__name__}: {e}")
        return lambda: None

    def fallback(error) -> Path:
        svg_path.unlink(missing_ok=True)  # a failed dot's partial file
        dot_path = svg_path.with_suffix(".dot")
        dot_path.write_text(source)
        _warn(f"{error}; wrote {dot_path} instead of {svg_path.name}")
        return dot_path

    try:
        drawing = _Dot(source, svg_path)
    except (RuntimeError, OSError) as e:
        error = e  # (`e` is unbound after the except clause)
        return lambda: fallback(error)

    def finish() -> Path:
        try:
            drawing.wait()
            return svg_path
        except (RuntimeError, OSError) as e:
            return fallback(e)

    return finish


# ------------------------------------------------------------ the listing

def _port_size(port) -> str:
    if port.get_data_type() == PortDataType.kAbstractValued:
        return "abstract"
    return str(port.size())


def _systems(diagram, prefix: str = ""):
    """(path, system) of every subsystem, depth first, nested diagrams'
    children as ``outer/inner``."""
    for system in diagram.GetSystems():
        path = prefix + system.get_name()
        yield path, system
        if isinstance(system, Diagram):
            yield from _systems(system, path + "/")


def _exports(diagram, outer: str, paths: dict) -> list[str]:
    """``outer.port -> inner.port (exported)`` lines of a diagram's own
    input and output ports."""
    lines = []
    for i in range(diagram.num_input_ports()):
        port = diagram.get_input_port(i)
        for dst, dst_index in diagram.GetInputPortLocators(port.get_index()):
            lines.append(f"{outer}.{port.get_name()} -> {paths[id(dst)]}."
                         f"{dst.get_input_port(dst_index).get_name()}"
                         " (exported)")
    for i in range(diagram.num_output_ports()):
        port = diagram.get_output_port(i)
        src, src_index = diagram.get_output_port_locator(port.get_index())
        lines.append(f"{paths[id(src)]}."
                     f"{src.get_output_port(src_index).get_name()} -> "
                     f"{outer}.{port.get_name()} (exported)")
    return lines


def _connections(diagram, paths: dict) -> list[str]:
    """``source.port -> destination.port`` lines of `diagram` and of every
    nested diagram (their exported ports included), sorted."""
    lines = []
    for (dst, dst_index), (src, src_index) in diagram.connection_map().items():
        lines.append(
            f"{paths[id(src)]}.{src.get_output_port(src_index).get_name()} "
            f"-> {paths[id(dst)]}.{dst.get_input_port(dst_index).get_name()}")
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            lines += _exports(system, paths[id(system)], paths)
            lines += _connections(system, paths)
    return sorted(set(lines))


def describe_diagram(diagram) -> str:
    """Every system (path, class) with its input and output ports (name,
    size or 'abstract'; an input nothing feeds says so), then every
    connection, output -> input."""
    systems = list(_systems(diagram))
    paths = {id(s): p for p, s in systems}
    connections = sorted(set(_connections(diagram, paths)
                             + _exports(diagram, "(diagram)", paths)))
    fed = {line.split(" -> ")[1].split(" (")[0] for line in connections}
    lines = [f"systems ({len(systems)}):"]
    for path, system in systems:
        lines.append(f"  {path}  [{type(system).__name__}]")
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            note = ("" if f"{path}.{port.get_name()}" in fed
                    else "  (not connected)")
            lines.append(f"    in   {port.get_name()} "
                         f"[{_port_size(port)}]{note}")
        for i in range(system.num_output_ports()):
            port = system.get_output_port(i)
            lines.append(f"    out  {port.get_name()} [{_port_size(port)}]")
    lines.append(f"connections ({len(connections)}):")
    lines += [f"  {c}" for c in connections]
    return "\n".join(lines)
