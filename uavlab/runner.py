"""Running one scenario end to end: its run folder and its command line.

A run folder (``runs/<scenario>/<stamp>/`` or ``--out``) holds
``config.yaml``, ``diagram.svg``, ``log.npz``, ``log.mat``,
``metrics.json``, ``plots/*.png`` and ``replay.html`` (BUILD.md, "Outputs
of a run"). `run_scenario` does it in steps: configuration, folder,
build, drawing, simulation, log, metrics, plots, maps, replay.

The command line of one run lives here too: `add_run_options` (shared with
``uavlab sweep``), `add_run_parser` (``uavlab run``) and `main`, which
``python -m uavlab.scenarios.<name>`` calls (``main(SCENARIO)``). `uavlab.cli`
gathers the commands; nothing imports it.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import errno
import fcntl
import functools
import glob
import json
import math
import os
import re
import shutil
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml

from uavlab.config import ConfigError, check_duration, load_config, to_dict
from uavlab.diagram_view import start_diagram
from uavlab.discovery import (  # noqa: F401 - re-exported
    default_config_path,
    discover,
    get_scenario,
    live_scenarios,
    module_name,
    resolve_scenario,
)
from uavlab.forked import Forked, can_fork
from uavlab.metrics import not_reached
from uavlab.plotting import claiming, load_matplotlib
from uavlab.scenario import BuiltRun, Scenario, Session
from uavlab.simulate import (
    SimulationDiverged,
    SimulationFailed,
    SimulationInterrupted,
    check_state,
    failing_system,
    simulate,
)


STATUS_FILE = "status.json"  # every run folder: how the run ended
INCOMPLETE_FILE = "INCOMPLETE"  # only in a run that stopped early: why
ERROR_FILE = "error.txt"  # a failed run's traceback
# files that make a folder an earlier run (refused without --overwrite)
RUN_MARKERS = ("config.yaml", STATUS_FILE, "log.npz", "metrics.json",
               "sweep_run.json")
# a uavlab run's list of the files it wrote: what --overwrite may delete
MANIFEST_FILE = ".uavlab-run.json"
STATUSES = ("complete", "diverged", "interrupted", "failed")
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGHUP: 129}


@dataclass
class RunResult:
    out_dir: Path
    config: object
    log: dict
    metrics: dict
    wall_time: float  # build + simulate + collect the log [s]
    diverged: str | None = None
    simulate_time: float = 0.0  # the simulation alone [s]
    # complete | diverged | interrupted | failed (STATUSES)
    status: str = "complete"
    reason: str | None = None  # why it stopped early (one line)
    signal: int | None = None  # the signal that interrupted it
    warnings: list = field(default_factory=list)
    kept: Path | None = None  # the earlier run this one did not replace

    @property
    def exit_code(self) -> int:
        """0 complete, 3 diverged, 1 failed, 130/143/129 interrupted."""
        if self.status == "diverged":
            return 3
        if self.status == "failed":
            return 1
        if self.status == "interrupted":
            return SIGNAL_EXIT.get(self.signal, 130)
        return 0


def resolve_config(scenario: Scenario, config_path=None, overrides=(),
                   seed=None, duration=None):
    """Defaults, then the file, then ``--set`` overrides, then flags."""
    check_duration(duration)
    config = load_config(scenario.config_type, config_path, overrides,
                         seed=seed, duration=duration)
    duration_value = getattr(config, "duration", None)
    if duration_value is not None:
        check_duration(duration_value)
    return config


def _matlab_name(name: str) -> str:
    name = re.sub(r"\W", "_", name)
    return name if name[:1].isalpha() else "g_" + name


def write_log(out_dir: Path, log: dict, mcap: bool = True) -> None:
    """``log.npz`` (flat keys) and ``log.mat`` (one struct per group), and
    with `mcap` ``log.mcap`` (`write_mcap_log`)."""
    import scipy.io

    arrays = {k: np.asarray(v) for k, v in log.items()}
    np.savez_compressed(out_dir / "log.npz", **arrays)
    groups: dict[str, dict] = {}
    for key, value in arrays.items():
        group, _, signal = key.partition("/")
        groups.setdefault(_matlab_name(group), {})[
            _matlab_name(signal or "value")] = value
    scipy.io.savemat(out_dir / "log.mat", groups, do_compression=True)
    if mcap:
        write_mcap_log(out_dir, log)


def write_mcap_log(out_dir: Path, log: dict) -> None:
    """``log.mcap`` (Foxglove/PlotJuggler) and its camera frames."""
    from uavlab.mcap_log import write_mcap

    write_mcap(out_dir / "log.mcap", log, frames_dir=out_dir / "frames")


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def first_divergence(log: dict, group: str = "truth") -> str | None:
    """The first logged sample of `group` that `check_state` rejects."""
    keys = [f"{group}/position", f"{group}/rpy", f"{group}/velocity",
            f"{group}/angular_velocity"]
    t = log.get(f"{group}/t")
    if t is None or any(k not in log for k in keys[:3]):
        return None
    parts = [np.asarray(log[k]) for k in keys if k in log]
    states = np.hstack(parts)
    for i in range(len(t)):
        reason = check_state(list(states[i]) + [0.0] * (12 - states.shape[1]),
                             name=group)
        if reason:
            return f"first at t = {t[i]:.3f} s: {reason}"
    return None


def format_metrics(metrics: dict) -> str:
    """A small table: metric, value, thesis's value, unit."""
    rows = []
    for name, m in metrics.items():
        if isinstance(m, dict):
            value, thesis = m.get("value"), m.get("thesis")
            unit = m.get("unit", "")
        else:
            value, thesis, unit = m, None, ""

        def fmt(v):
            if v is None:
                return "-"
            if isinstance(v, float):
                return f"{v:.4g}"
            return str(v)

        rows.append((name, fmt(value), fmt(thesis), unit))
    width = max([len(r[0]) for r in rows] + [6])
    lines = [f"{'metric':<{width}}  {'value':>10}  {'thesis':>10}  unit"]
    lines += [f"{n:<{width}}  {v:>10}  {t:>10}  {u}" for n, v, t, u in rows]
    return "\n".join(lines)


# ------------------------------------------------------------ the folder

def _entries(folder: Path) -> list[str]:
    """Every file and folder under `folder` (relative POSIX paths, links
    not followed), sorted."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for name in dirs + files:
            out.append((rel / name).as_posix())
    return sorted(out)


def read_manifest(folder: Path) -> dict | None:
    """The folder's `MANIFEST_FILE` when it is a uavlab run's, else None."""
    try:
        data = json.loads((Path(folder) / MANIFEST_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("uavlab_run") != 1 or \
            not isinstance(data.get("files"), list):
        return None
    # only plain relative names inside the folder (an edited manifest
    # must not make `remove_run` delete anything outside it)
    data["files"] = [f for f in data["files"] if isinstance(f, str) and f
                     and not f.startswith("/")
                     and ".." not in Path(f).parts]
    return data


def write_manifest(folder: Path, complete: bool = True) -> None:
    """Lists every file `folder` holds (the run wrote them all) in its
    `MANIFEST_FILE`: what ``--overwrite`` may delete later."""
    files = [e for e in _entries(folder) if e != MANIFEST_FILE]
    (Path(folder) / MANIFEST_FILE).write_text(json.dumps({
        "uavlab_run": 1, "complete": complete, "files": files},
        indent=1) + "\n")


def add_to_manifest(folder: Path, name: str) -> None:
    """Adds `name` (a file written into a finished run folder, e.g. a
    sweep's record) to its manifest."""
    data = read_manifest(folder)
    if data is not None and name not in data["files"]:
        data["files"] = sorted(data["files"] + [name])
        (Path(folder) / MANIFEST_FILE).write_text(
            json.dumps(data, indent=1) + "\n")


def foreign_entries(folder: Path) -> list[str] | None:
    """What `folder` holds beyond its manifest (None: no manifest)."""
    data = read_manifest(folder)
    if data is None:
        return None
    listed = set(data["files"]) | {MANIFEST_FILE}
    return [e for e in _entries(folder) if e not in listed]


def remove_run(folder: Path) -> list[str]:
    """Deletes what `folder`'s manifest lists (nothing else), then the
    folder once empty; returns what is left (files the run did not
    write)."""
    data = read_manifest(folder)
    if data is None:
        return _entries(folder)
    listed = sorted(set(data["files"]), key=lambda e: -e.count("/"))
    for rel in listed:  # the files first, deepest folders before parents
        p = folder / rel
        if p.is_symlink() or p.is_file():
            p.unlink(missing_ok=True)
    for rel in sorted(listed, key=lambda e: -e.count("/")):
        p = folder / rel
        if p.is_dir() and not p.is_symlink():
            with contextlib.suppress(OSError):
                p.rmdir()
    (folder / MANIFEST_FILE).unlink(missing_ok=True)
    left = _entries(folder)
    if not left:
        with contextlib.suppress(OSError):
            folder.rmdir()
    return left


def make_folder(folder: Path, option: str, target: Path | None = None
                ) -> None:
    """Makes `folder` and its parents (kept when they exist) for `option`'s
    `target` (default: `folder` itself); one-line ConfigError when a part
    of the path is a file or the folder cannot be made."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise ConfigError(option, f"cannot create {target or folder}: a "
                          "part of the path is a file") from None
    except OSError as e:
        raise ConfigError(option, f"cannot create {folder}: "
                          f"{e.strerror or e}") from None


_AT_FDCWD = -100
_RENAME_NOREPLACE = 1


def rename_noreplace(src: Path, dst: Path) -> None:
    """Renames `src` to `dst`, never replacing anything at `dst`
    (FileExistsError): Linux's renameat2(RENAME_NOREPLACE), else a check
    just before `os.rename`."""
    fn = getattr(_libc(), "renameat2", None)
    if fn is not None:
        if fn(_AT_FDCWD, os.fsencode(str(src)), _AT_FDCWD,
              os.fsencode(str(dst)), _RENAME_NOREPLACE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.ENOSYS, errno.EINVAL):
            raise OSError(err, os.strerror(err), str(dst))
    if os.path.lexists(dst):
        raise FileExistsError(errno.EEXIST, "already exists", str(dst))
    os.rename(src, dst)


@functools.lru_cache(maxsize=1)
def _libc():
    return ctypes.CDLL(None, use_errno=True)


class FolderLock:
    """One writer per folder: an exclusive `fcntl.flock` on
    ``.<name>.lock`` beside `target`, holding the writer's pid. A second
    writer is refused at once (`ConfigError` on `option`, naming the
    holder's pid); the lock goes with its process (a SIGKILL frees it).
    `release` deletes the file while still holding it; a writer that
    locked a file deleted meanwhile tries again."""

    def __init__(self, target: Path, option: str = "--out"):
        self.path = target.parent / f".{target.name}.lock"
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise ConfigError(option, f"cannot create {self.path}: "
                                  f"{e.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 32).decode(errors="replace").strip()
                os.close(fd)
                raise ConfigError(option, f"{target} is being written by "
                                  f"another uavlab process (pid "
                                  f"{holder or '?'}); wait for it to end "
                                  "or choose another folder") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self.fd)
        self.fd = None


def _refuse_working_folder(final: Path) -> None:
    cwd, home = Path.cwd().absolute(), Path.home().absolute()
    what = ("the working folder" if final == cwd else
            "your home folder" if final == home else
            "a folder holding the working folder" if final in cwd.parents
            else None)
    if what:
        raise ConfigError("--out", f"{final} is {what}; a run writes a "
                          "folder of its own: name a new one, e.g. --out "
                          "runs/mine")


class RunFolder:
    """A run folder that never mixes two runs and deletes nothing it did
    not write.

    Everything is written into a hidden sibling ``.<name>.partial-<pid>``
    (`tmp`, marked from the start by its `MANIFEST_FILE`), moved to its
    final name by `finish` once every file is there; a run killed before
    (SIGKILL, a second Ctrl-C) leaves only that hidden folder, removed by
    the next run on the same ``--out`` (under the `FolderLock` no other
    writer can own it). `finish` lists every file in the manifest, and
    runs with a second signal held off (`StopRequest.held`); a SIGKILL
    between its two renames leaves the earlier run in ``.<name>.old-<pid>``,
    which the next run puts back (`_clean_stale`).

    An ``--out`` holding an earlier run is refused unless `overwrite`, and
    even then when it holds anything its manifest does not list (or has
    no manifest). The earlier run is removed (by its manifest) only after
    the new one has been renamed into place, and only when the new one is
    complete (`replace_any`: whatever its status, for a sweep's redo); a
    new run that is not is kept beside as ``<name>.<status>-<stamp>``.
    The final rename never replaces a folder that appeared meanwhile.
    """

    def __init__(self, final, overwrite: bool = False, warn=None,
                 replace_any: bool = False):
        if final is None or str(final).strip() == "":
            raise ConfigError("--out", "must name a folder, got an empty "
                              "string")
        self.final = Path(os.path.abspath(Path(final).expanduser()))
        self.overwrite = overwrite
        self.replace_any = replace_any
        self.warn = warn or (lambda line: None)
        self.earlier = False  # final holds a uavlab run (to replace)
        self.kept = None  # the earlier run left intact by finish
        _refuse_working_folder(self.final)
        parent = self.final.parent
        self._check_final(locked=False)  # before creating anything
        make_folder(parent, "--out", target=self.final)
        self.lock = FolderLock(self.final)
        try:
            self._check_final(locked=True)  # again, now that it is ours
            if self._clean_stale():  # an earlier run put back
                self._check_final(locked=True)
            self.tmp = parent / f".{self.final.name}.partial-{os.getpid()}"
            try:
                self.tmp.mkdir()
                write_manifest(self.tmp, complete=False)
            except OSError as e:
                raise ConfigError("--out", f"cannot write in {parent}: "
                                  f"{e.strerror}") from None
        except BaseException:
            self.lock.release()
            raise

    def _check_final(self, locked: bool) -> None:
        final = self.final
        if final.is_symlink() and not final.exists():
            raise ConfigError("--out", f"{final} is a broken link")
        if final.exists() and not final.is_dir():
            raise ConfigError("--out", f"{final} is a file; expected a "
                              "folder")
        if not final.is_dir():
            return
        try:
            entries = list(final.iterdir())
        except OSError as e:
            raise ConfigError("--out", f"cannot read {final}: "
                              f"{e.strerror}") from None
        if not entries:
            return
        foreign = foreign_entries(final)
        if foreign is None:
            if any((final / name).exists() for name in RUN_MARKERS):
                raise ConfigError("--out", f"{final} holds a run without "
                                  f"a uavlab manifest ({MANIFEST_FILE}: "
                                  "an older uavlab wrote it, or not "
                                  "uavlab); nothing is replaced: move it "
                                  "away or delete it yourself, or choose "
                                  "another folder")
            raise ConfigError("--out", f"{final} holds files that are not "
                              "a uavlab run; choose a new or empty folder")
        if not self.overwrite:
            raise ConfigError("--out", f"{final} holds an earlier run; pass "
                              "--overwrite to replace it, or choose another "
                              "folder")
        if foreign:
            more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 \
                else ""
            raise ConfigError("--out", f"{final} holds {foreign[0]}{more}, "
                              "which its uavlab run did not write; "
                              "--overwrite replaces only a folder holding "
                              "nothing but a run: move it away or choose "
                              "another folder")
        if final.is_symlink():
            raise ConfigError("--out", f"{final} is a link to a run; "
                              "--overwrite replaces only a folder itself: "
                              "name the folder it points to")
        if locked:
            self.earlier = True

    def _stale(self, kind: str) -> list[tuple[Path, str]]:
        """(folder, pid) of every ``.<name>.<kind>-<pid>`` beside `final`
        that carries our manifest, sorted."""
        parent, name = self.final.parent, self.final.name
        pattern = re.compile(rf"\.{re.escape(name)}\.{kind}-(\d+)")
        found = []
        for p in sorted(parent.glob(f".{glob.escape(name)}.{kind}-*")):
            m = pattern.fullmatch(p.name)
            if m and p.is_dir() and not p.is_symlink() and \
                    read_manifest(p) is not None:
                found.append((p, m.group(1)))
        return found

    def _clean_stale(self) -> bool:
        """Tidies what dead writers of this folder left (under the lock no
        live one can own it; only folders that carry our manifest): an
        earlier run moved aside (``.old-<pid>``) by a writer killed before
        the new one took its place goes back into `final`; a partial
        folder whose run had finished (complete manifest) is kept beside
        as ``<name>.<status>-<stamp>-<pid>``; other partial folders are
        removed, and so are earlier runs already replaced. True when an
        earlier run was put back."""
        restored = False
        for p, _ in self._stale("old"):
            if not os.path.lexists(self.final):
                rename_noreplace(p, self.final)
                restored = True
                self.warn(f"uavlab: warning: put back {self.final} from "
                          f"{p}, the earlier run a killed run had moved "
                          "aside")
        for p, pid in self._stale("partial"):
            if p == getattr(self, "tmp", None):
                continue
            if read_manifest(p).get("complete") is True:
                status = _read_status(p) or "partial"
                stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
                dest = self.final.with_name(
                    f"{self.final.name}.{status}-{stamp}-{pid}")
                rename_noreplace(p, dest)
                self.warn(f"uavlab: warning: kept {dest}, a {status} run "
                          "killed while it was moved into place")
                continue
            shutil.rmtree(p, ignore_errors=True)
            self.warn(f"uavlab: warning: removed {p}, the partial folder of "
                      "an earlier run that did not finish (killed or "
                      "crashed)")
        for p, _ in self._stale("old"):
            left = remove_run(p)
            if left:
                self.warn(f"uavlab: warning: {p} holds files the run "
                          f"there did not write ({left[0]}); left "
                          "alone")
        return restored

    def finish(self, status: str = "complete") -> Path:
        """Moves the new run into place (`final`, or beside it when it
        may not replace the earlier run there) and returns where."""
        write_manifest(self.tmp)
        final, parent = self.final, self.final.parent
        try:
            if self.earlier and not (status == "complete"
                                     or self.replace_any):
                self.kept = final
                return self._beside(status, "the earlier run in "
                                    f"{final} is kept")
            if self.earlier:
                foreign = foreign_entries(final)
                if foreign is None or foreign:
                    self.kept = final
                    return self._beside(status, f"{final} changed during "
                                        "the run; left as it is")
                old = parent / f".{final.name}.old-{os.getpid()}"
                rename_noreplace(final, old)
                rename_noreplace(self.tmp, final)
                left = remove_run(old)
                if left:
                    self.warn(f"uavlab: warning: {old} holds files the "
                              f"earlier run did not write ({left[0]}); "
                              "left alone")
                return final
            if final.is_dir() and not final.is_symlink():
                with contextlib.suppress(OSError):
                    final.rmdir()  # the empty folder it was given
            try:
                rename_noreplace(self.tmp, final)
            except FileExistsError:
                return self._beside(status, f"{final} appeared during the "
                                    "run; left as it is")
            return final
        finally:
            self.lock.release()

    def _beside(self, status: str, why: str) -> Path:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        dest = self.final.with_name(
            f"{self.final.name}.{status}-{stamp}-{os.getpid()}")
        rename_noreplace(self.tmp, dest)
        self.warn(f"uavlab: warning: this {status} run is in {dest}; {why}")
        return dest

    def discard(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
        self.lock.release()

    def abandon(self) -> None:
        """Leaves the hidden partial folder (a second signal, an error
        writing it) and frees the lock: the next run removes it."""
        self.lock.release()


def _read_status(folder: Path) -> str | None:
    """The status a run folder's `STATUS_FILE` records, else None."""
    try:
        status = json.loads((folder / STATUS_FILE).read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return None
    return status if status in STATUSES else None


def _default_out(scenario: Scenario) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return Path("runs") / scenario.name / stamp


def _session(out_dir: Path, live: bool, quiet: bool, meshcat) -> Session:
    if live and meshcat is None:
        from uavlab.ground_station import live_meshcat

        meshcat = live_meshcat()  # on 127.0.0.1 only
        print(f"uavlab: Meshcat (3-D view) at {meshcat.web_url()}",
              flush=True)
    return Session(out_dir=out_dir, live=live, meshcat=meshcat, quiet=quiet)


# ------------------------------------------------------------ signals

class StopNow(KeyboardInterrupt):
    """A signal that ends a run at once: a second one (the hidden partial
    folder stays, the final folder is not touched), or the first while the
    diagram is being built (`building`: nothing to keep, no folder)."""

    def __init__(self, signum: int, building: bool = False):
        super().__init__(signum)
        self.signum, self.building = signum, building


class StopRequest:
    """SIGINT/SIGTERM/SIGHUP ask the run to stop after the current
    simulator step instead of killing it (installed only in the main
    thread, e.g. not in a Dask worker's task thread). A second signal, or
    one while `building`, stops at once (`StopNow`)."""

    def __init__(self):
        self.signum: int | None = None
        self.building = False
        self._previous = {}
        self._held = False
        self._pending: int | None = None
        self._wakers: list = []

    def __call__(self) -> bool:
        return self.signum is not None

    def on_request(self, callback):
        """Calls ``callback()`` when a stop is requested (in the signal
        handler; at once when one already was) and returns the function
        that takes it back: `simulate` installs its per-step stop check
        only then, so that a run not stopped pays nothing per step."""
        if self.signum is not None:
            callback()
        self._wakers.append(callback)
        return lambda: self._wakers.remove(callback)

    @contextlib.contextmanager
    def held(self):
        """No `StopNow` inside the block (`RunFolder.finish`: its renames
        must not be cut in two); a second signal then raises it after."""
        self._held, self._pending = True, None
        try:
            yield
        finally:
            self._held = False
        if self._pending is not None:
            raise StopNow(self._pending)

    def _handle(self, signum, frame):
        if self._held:
            if self.signum is not None:
                self._pending = signum
            self.signum = signum
            return
        if self.signum is not None or self.building:
            self.signum = signum
            raise StopNow(signum, self.building)
        self.signum = signum
        for wake in tuple(self._wakers):
            wake()

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in SIGNAL_EXIT:
                try:
                    self._previous[s] = signal.signal(s, self._handle)
                except (ValueError, OSError):
                    pass
        return self

    def __exit__(self, *exc):
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        # A caller that handles the signal itself (a sweep) hears of it
        # too, even when it came after the simulation (while the outputs
        # were written) and the run still completed.
        outer = self._previous.get(self.signum)
        if (self.signum is not None and callable(outer)
                and outer is not signal.default_int_handler):
            outer(self.signum, None)
        return False


# ------------------------------------------------------------ the steps

def _simulate(scenario: Scenario, built: BuiltRun, config, *, live: bool,
              quiet: bool, should_stop=None):
    """Simulates `built`; (root context, the `SimulationStopped` that
    ended it early or None, wall seconds of the simulation)."""
    diagram = built.diagram
    context = diagram.CreateDefaultContext()
    if built.initialize is not None:
        built.initialize(context)
    start = time.perf_counter()
    try:
        simulator = simulate(
            diagram, config.duration, context=context, check=built.check,
            progress_label=None if quiet else scenario.name,
            realtime_rate=1.0 if live else 0.0, on_chunk=built.on_chunk,
            should_stop=should_stop)
        return simulator.get_context(), None, time.perf_counter() - start
    except (SimulationDiverged, SimulationFailed,
            SimulationInterrupted) as e:
        return context, e, time.perf_counter() - start


def _collect_log(built: BuiltRun, root) -> dict:
    log = built.recorder.collect(root)
    if built.collect is not None:
        log.update(built.collect(root))
    return log


def _metrics(scenario: Scenario, config, log: dict, status: str,
             reason: str | None, wall: float, sim_wall: float) -> dict:
    """The scenario's metrics (the divergence flag for a diverged run; on
    the partial log for an interrupted or failed one, when they can be
    computed), the run's status, wall time and real-time factor."""
    metrics: dict = {}
    if status == "diverged":
        metrics = {"diverged": {"value": 1, "unit": ""}}
    elif log:
        try:
            metrics = dict(scenario.metrics(config, log))
        except Exception as e:  # noqa: BLE001 - a partial log may not do
            short = _too_short(log)
            if status == "complete" and not short:
                raise
            what = ("the log is too short (a group has fewer than 2 "
                    "samples)" if short else "the log is partial")
            metrics = {"metrics": not_reached(
                "", f"{what}: {scenario.name}'s metrics raised "
                    f"{type(e).__name__}: {_first_line(e)}")}
    if log and status != "diverged":
        metrics.update(_consistency_metrics(config, log))
    metrics["run_status"] = {"value": status, "unit": "",
                         "note": reason or "ran for the whole duration"}
    metrics.setdefault("wall_time", {"value": wall, "unit": "s",
                                     "note": "build + simulate + log"})
    if sim_wall > 0 and status == "complete":
        sim_time = float(getattr(config, "duration", 0.0))
        metrics.setdefault("realtime_factor", {
            "value": sim_time / sim_wall, "unit": "x",
            "note": "simulated seconds per wall second of the simulation"})
    return metrics


def _consistency_metrics(config, log: dict) -> dict:
    """Per estimator with a truth to compare with: NEES (and NIS where
    logged) against their chi-square bands (`uavlab.consistency`), after
    the scenario's ``settle_time`` (5 s when it has none)."""
    from uavlab.consistency import consistency_metrics

    if "truth/t" not in log or _too_short(log):
        return {}
    return consistency_metrics(
        log, settle_s=float(getattr(config, "settle_time", 5.0)))


def _too_short(log: dict) -> bool:
    """Some group of the log has fewer than two samples (a run of a few
    steps): metrics are not defined on it."""
    return any(len(v) < 2 for k, v in log.items() if k.endswith("/t"))


def _write_plots(scenario: Scenario, config, log: dict, out_dir: Path):
    plot_dir = out_dir / "plots"
    plot_dir.mkdir(exist_ok=True)
    load_matplotlib()
    scenario.plots(config, log, plot_dir)


def _draw_figures(figures, shared=None) -> None:
    """The forked figure worker's part: imports matplotlib, then draws the
    `figures` steps in order; with `shared` (a scenario's `shared_plots`)
    it forks once more, matplotlib imported, a second drawer that runs
    `shared` beside it, each drawing the figures it claims first
    (`uavlab.plotting.claiming`)."""
    import tempfile

    load_matplotlib()
    if shared is None:
        for step in figures:
            step()
        return
    with tempfile.TemporaryDirectory(prefix="uavlab-figures-") as claims:
        def draw():
            with claiming(claims):
                shared()

        second = Forked(draw, "figures")
        try:
            with claiming(claims):
                for step in figures:
                    step()
        except BaseException:
            second.wait()  # its files complete; this error is the one told
            raise
        second.join()


def _write_replay(scenario: Scenario, config, log: dict, out_dir: Path):
    from uavlab.replay import Replay

    rep = Replay()
    scenario.replay(config, log, rep)
    rep.save(out_dir / "replay.html")


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _write_json(path: Path, data) -> None:
    path.write_text(json.dumps(_json_ready(data), indent=2) + "\n")


def write_status(folder: Path, status: str, reason: str | None, *,
                 t_end=None, duration=None, error: BaseException | None = None
                 ) -> None:
    """``status.json`` (always), ``INCOMPLETE`` (the reason, when the run
    stopped early), ``error.txt`` (a failure's traceback),
    ``diverged.txt`` (a divergence's reason)."""
    _write_json(folder / STATUS_FILE, {
        "status": status, "complete": status == "complete",
        "reason": reason, "t_end": t_end, "duration": duration})
    if status != "complete":
        (folder / INCOMPLETE_FILE).write_text(f"{status}: {reason}\n")
    if status == "diverged":
        (folder / "diverged.txt").write_text(f"{reason}\n")
    if error is not None:
        (folder / ERROR_FILE).write_text("".join(traceback.format_exception(
            type(error), error, error.__traceback__)))


def write_outputs(scenario: Scenario, config, log: dict, folder: Path, *,
                  metrics: dict, status: str, plots: bool, replay: bool,
                  should_stop=None) -> list[str]:
    """The output step: ``log.npz``/``log.mat``, ``metrics.json``, then
    ``log.mcap``, (for a complete run) the plots, the GPS maps and the
    replay. Another output is one more call here. The optional ones are
    skipped once a stop is requested (an interrupted run writes only its
    log and metrics, so that it ends soon after the signal); returns
    those skipped.

    With two cores and a replay asked, the figures (plots, consistency
    plot, GPS maps) are drawn by a child forked when the outputs start
    (`uavlab.forked`, `_draw_figures`; with a scenario's `shared_plots`,
    by two), while this process writes the rest. The figures, once started, are finished; an
    error of any process surfaces here as in a serial run."""
    full = status == "complete"
    steps = []  # (name, step, draws figures), in the serial order
    if log:  # slow for a long log: skipped once a stop is requested
        steps.append(("mcap log", lambda: write_mcap_log(folder, log),
                      False))
    if plots and full:
        steps.append(("plots", lambda: _write_plots(scenario, config, log,
                                                    folder), True))
    if plots and full and "truth/t" in log:  # NEES of every estimator
        def consistency():
            from uavlab.consistency import plot_consistency

            plot_consistency(log, folder)

        steps.append(("consistency plot", consistency, True))
    if "gps/position" in log:  # Fig. 2-5: every GPS run's map files
        def maps():
            from uavlab.geo import write_gps_map

            write_gps_map(config, log, folder, png=plots and full)

        steps.append(("gps maps", maps, plots and full))  # its PNG
    if replay and log:
        steps.append(("replay", lambda: _write_replay(scenario, config, log,
                                                      folder), False))
    figures = [step for _, step, drawn in steps if drawn]
    stopping = should_stop if should_stop is not None else (lambda: False)
    worker = None
    # A single run with its replay (a sweep asks none: its workers keep
    # matplotlib imported from one run to the next, in-process)
    if figures and replay and log and can_fork() and not stopping():
        shared = None  # a second drawer for the scenario's plots
        if plots and full and scenario.shared_plots:
            def shared():
                _write_plots(scenario, config, log, folder)

        worker = Forked(lambda: _draw_figures(figures, shared), "figures")
        steps = [s for s in steps if not s[2]]
    try:
        if log:
            write_log(folder, log, mcap=False)
        _write_json(folder / "metrics.json", metrics)
        skipped = []
        for name, step, _ in steps:
            if stopping():
                skipped.append(name)
                continue
            step()
        if worker is not None:
            worker.join()
    except BaseException as e:
        if worker is not None and isinstance(e, StopNow):
            worker.kill()  # the run is abandoned at once
        elif worker is not None:
            worker.wait()  # its files complete; this error is the one told
        raise
    return skipped


def short_run_warning(scenario: Scenario, config) -> str | None:
    """One line when ``config.duration`` ends before the scenario's phases
    (`Scenario.min_duration`), else None."""
    needed = scenario.phases_duration(config)
    duration = getattr(config, "duration", None)
    if needed is None or duration is None or duration >= needed:
        return None
    return (f"uavlab: warning: duration {duration:g} s is shorter than "
            f"{scenario.name}'s phases ({needed:g} s); metrics of phases "
            "not reached are null")


def run_scenario(scenario: Scenario | str, *, config=None, config_path=None,
                 overrides=(), seed=None, duration=None, out=None,
                 plots=True, replay=True, live=False, quiet=False,
                 meshcat=None, overwrite=False, warn=None,
                 replace_any=False) -> RunResult:
    """Runs one scenario (a `Scenario` or any spec of
    `uavlab.discovery.resolve_scenario`) and writes its folder; returns
    what it wrote.

    Raises ConfigError for a bad configuration or ``--out`` (before
    anything runs; a ConfigError the build raises leaves no folder
    either). A run that stops early (diverged, interrupted by
    SIGINT/SIGTERM, failed with an exception inside a system or a step)
    still writes its folder with what it has, marked in ``status.json``,
    ``INCOMPLETE`` and ``metrics.json``; `RunResult.status` says which and
    `RunResult.exit_code` gives the command's code. `warn(line)` gets the
    one-line warnings (a run shorter than the scenario's phases, a stale
    partial folder removed, a new run kept beside the earlier one).
    `overwrite` replaces an earlier run in `out` once the new one is
    complete (`RunFolder`; `replace_any`: whatever the new one's status).
    """
    # 1. what to run
    scenario = resolve_scenario(scenario)
    if live:  # a scenario without a ground station says so (exit 2)
        from uavlab.ground_station import wait_seconds

        why = scenario.live_refusal(live_scenarios)
        if why:
            raise ConfigError("--live", why)
        wait_seconds()  # a bad $UAVLAB_GROUND_STATION_WAIT: before the run
    if config is None:
        config = resolve_config(scenario, config_path, overrides, seed,
                                duration)
    # 2. the folder (hidden until complete), with the resolved configuration
    warnings = []

    def note(line):
        warnings.append(line)
        if warn is not None:
            warn(line)

    folder = RunFolder(_default_out(scenario) if out is None else out,
                       overwrite, warn=note, replace_any=replace_any)
    line = short_run_warning(scenario, config)
    if line:
        note(line)
    out_dir = folder.tmp
    with StopRequest() as stop:
        try:
            result = _run_in(scenario, config, folder, out_dir, plots=plots,
                             replay=replay, live=live, quiet=quiet,
                             meshcat=meshcat, stop=stop)
        except ConfigError:
            folder.discard()
            raise
        except StopNow as e:
            if e.building:  # nothing simulated yet: nothing to keep
                folder.discard()
            else:
                folder.abandon()
            raise
        except BaseException:
            # an error writing the folder: the hidden partial folder stays
            # (the next run removes it), the final one is untouched
            folder.abandon()
            raise
        result.warnings = warnings
        with stop.held():  # a second signal must not split its renames
            result.out_dir = folder.finish(result.status)
            result.kept = folder.kept
    return result


def _run_in(scenario, config, folder: RunFolder, out_dir: Path, *, plots,
            replay, live, quiet, meshcat, stop) -> RunResult:
    (out_dir / "config.yaml").write_text(
        yaml.safe_dump(to_dict(config), sort_keys=False))
    duration = float(getattr(config, "duration", 0.0) or 0.0)
    status, reason, error, signum = "complete", None, None, None
    log: dict = {}
    sim_wall = 0.0
    t_end = None
    # 3. the diagram and its drawing
    start = time.perf_counter()
    built = None
    try:
        stop.building = True  # a signal now ends the run at once
        built = scenario.build(config, _session(out_dir, live, quiet,
                                                meshcat))
    except ConfigError:
        raise
    except SystemExit as e:  # a Drake assertion (e.g. a system name twice)
        raise ConfigError("build", f"Drake refused the diagram: "
                          f"{_first_line(e)} (build on uavlab.blocks.wiring."
                          "Builder to be told which adders)") from None
    except Exception as e:  # noqa: BLE001 - recorded, exit 1
        status, error = "failed", e
        system = failing_system(e)
        where = f" in {system}" if system != "a system" else ""
        reason = (f"building {scenario.name} failed{where}: "
                  f"{type(e).__name__}: {_first_line(e)}")
    finally:
        stop.building = False
    root = stopped = None
    if built is not None:
        drawn = time.perf_counter()  # wall_time: without the drawing,
        drawing = start_diagram(built.diagram, out_dir)  # done meanwhile
        start += time.perf_counter() - drawn
        # 4. the simulation and its log
        try:
            root, stopped, sim_wall = _simulate(scenario, built, config,
                                                live=live, quiet=quiet,
                                                should_stop=stop)
        except ConfigError:
            raise
        except Exception as e:  # noqa: BLE001 - context or initialize
            status, error = "failed", e
            reason = (f"starting the simulation of {scenario.name} failed "
                      f"in {failing_system(e)}: {type(e).__name__}: "
                      f"{_first_line(e)}")
        finally:
            drawn = time.perf_counter()
            drawing()
            start += time.perf_counter() - drawn
        if isinstance(stopped, SimulationFailed) and isinstance(
                stopped.error, ConfigError):
            raise stopped.error
    if root is not None:
        t_end = float(root.get_time())
        log = _collect_log(built, root)
        if isinstance(stopped, SimulationDiverged):
            status, reason = "diverged", str(stopped)
            precise = first_divergence(log)
            if precise:
                reason = f"{reason} ({precise})"
        elif isinstance(stopped, SimulationInterrupted):
            status, signum = "interrupted", stop.signum
            reason = (f"interrupted at t = {t_end:.3f} s of {duration:g} s "
                      f"({signal.Signals(signum).name})")
        elif isinstance(stopped, SimulationFailed):
            status, reason, error = "failed", str(stopped), stopped.error
    wall = time.perf_counter() - start
    # 5. the reports
    try:
        metrics = _metrics(scenario, config, log, status, reason, wall,
                           sim_wall)
    except Exception as e:  # noqa: BLE001 - the scenario's metrics raised
        status, error = "failed", e
        reason = (f"{scenario.name}'s metrics raised {type(e).__name__}: "
                  f"{_first_line(e)}")
        metrics = _metrics(scenario, config, log, status, reason, wall,
                           sim_wall)
    try:
        skipped = write_outputs(scenario, config, log, out_dir,
                                metrics=metrics, status=status, plots=plots,
                                replay=replay, should_stop=stop)
    except ConfigError:
        raise
    except Exception as e:  # noqa: BLE001 - plots, maps or replay raised
        status, error = "failed", e
        reason = (f"writing {scenario.name}'s outputs raised "
                  f"{type(e).__name__}: {_first_line(e)}")
        skipped = []
        metrics["run_status"] = {"value": status, "unit": "", "note": reason}
        _write_json(out_dir / "metrics.json", metrics)
    if skipped and status == "complete":
        status, signum = "interrupted", stop.signum
        reason = (f"interrupted while writing the outputs (skipped "
                  f"{', '.join(skipped)}); the simulation had finished at "
                  f"t = {t_end:.3f} s")
        metrics["run_status"] = {"value": status, "unit": "", "note": reason}
        _write_json(out_dir / "metrics.json", metrics)
    write_status(out_dir, status, reason, t_end=t_end, duration=duration,
                 error=error)
    return RunResult(folder.final, config, log, metrics, wall,
                     reason if status == "diverged" else None, sim_wall,
                     status=status, reason=reason, signal=signum)


def load_log(run_dir) -> dict:
    """A run folder's ``log.npz`` as a dict of arrays."""
    with np.load(Path(run_dir) / "log.npz") as data:
        return {k: data[k] for k in data.files}


# ------------------------------------------------------------ command line

class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line and exit 2, like
    a bad configuration value."""

    def error(self, message):
        sys.stderr.write(f"uavlab: error: {message}\n")
        raise SystemExit(2)


def add_run_options(p: argparse.ArgumentParser) -> None:
    """The configuration options shared by ``run``, ``sweep`` and
    ``show``."""
    p.add_argument("--config", metavar="FILE",
                   help="YAML file with configuration values")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override one value, dotted keys (repeatable)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds")


def _add_run_only_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, metavar="N", help="random seed")
    p.add_argument("--out", metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the earlier run held in --out")
    p.add_argument("--no-plots", action="store_true", help="skip plots")
    p.add_argument("--no-replay", action="store_true",
                   help="skip the HTML replay")
    p.add_argument("--live", action="store_true",
                   help="pace at real time and serve the ground station "
                   "page (its URL is printed)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_run_parser(subparsers) -> None:
    """Adds ``uavlab run <scenario> [options]``."""
    p = subparsers.add_parser(
        "run", help="run one scenario",
        description="Runs one scenario and writes its run folder. Exit 0 "
                    "on success, 1 when a system or step raised (traceback "
                    "in error.txt), 2 for a bad scenario, configuration or "
                    "--out, 3 when the simulation diverged, 130/143/129 "
                    "when interrupted by SIGINT/SIGTERM/SIGHUP (partial log "
                    "kept).")
    p.add_argument("scenario", help="a scenario name (uavlab list), "
                   "FILE.py[:ATTR] or package.module:ATTR")
    add_run_options(p)
    _add_run_only_options(p)
    p.set_defaults(func=run_command)


def _warn(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def run_command(args, scenario=None) -> int:
    """Runs a parsed ``uavlab run`` (`scenario` instead of
    ``args.scenario`` when given); prints the metrics; the exit code."""
    result = run_scenario(
        args.scenario if scenario is None else scenario,
        config_path=args.config, overrides=args.overrides, seed=args.seed,
        duration=args.duration, out=args.out, plots=not args.no_plots,
        replay=not args.no_replay, live=args.live, quiet=args.quiet,
        overwrite=getattr(args, "overwrite", False), warn=_warn)
    if result.status == "diverged":
        _warn(f"uavlab: simulation stopped, diverged {result.diverged}; "
              f"partial log in {result.out_dir}")
    elif result.status == "failed":
        _warn(f"uavlab: error: {result.reason}; traceback in "
              f"{result.out_dir / ERROR_FILE}")
    elif result.status == "interrupted":
        _warn(f"uavlab: {result.reason}; partial log in {result.out_dir}")
    else:
        print(format_metrics(result.metrics))
        print(f"wrote {result.out_dir}")
    return result.exit_code


def exit_code(command, args) -> int:
    """`command(args)`, a ConfigError turned into one line and exit 2; a
    KeyboardInterrupt (a second Ctrl-C, a signal during the build) into one
    line and exit 130 (143/129 for SIGTERM/SIGHUP); a
    MemoryError or RecursionError (a configuration too big for this
    machine) into one line and exit 1."""
    try:
        return command(args)
    except ConfigError as e:
        sys.stderr.write(f"uavlab: error: {e}\n")
        return 2
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", None)
        what = (" while building the diagram; nothing written"
                if getattr(e, "building", False) else "")
        sys.stderr.write(f"uavlab: interrupted{what}\n")
        return SIGNAL_EXIT.get(signum, 130)
    except (MemoryError, RecursionError) as e:
        sys.stderr.write(f"uavlab: error: {type(e).__name__}: "
                         f"{_first_line(e)[:200]} (a configuration value "
                         "too large for this machine?)\n")
        return 1


def main(scenario: Scenario, argv=None) -> int:
    """``python -m uavlab.scenarios.<name> [options]``: ``uavlab run <name>
    [options]`` for one `Scenario`."""
    p = OneLineParser(prog=f"uavlab run {scenario.name}",
                      description=scenario.description)
    add_run_options(p)
    _add_run_only_options(p)
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    return exit_code(lambda a: run_command(a, scenario), args)
