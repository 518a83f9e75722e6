"""One piece of a run's work done in a forked child, beside the parent.

A run's figures (matplotlib: its import and ~0.1 s of drawing a figure)
and its other outputs (the log files, the MCAP export, the replay) need
nothing of each other, so on a machine with two cores `uavlab.runner`
draws the figures in a child forked once the log is collected, while it
writes the rest. The child has the whole state of the parent (the log,
the configuration, the scenario's functions) without any of it being
sent, and writes its files into the same (still hidden) run folder.

`Forked(work)` forks; the child ignores SIGINT/SIGTERM/SIGHUP (a started
step finishes, as in a serial run; the parent kills it when it must stop
at once; on Linux it dies with its parent), calls ``work()`` and sends
back through a pipe nothing or the exception it raised, pickled;
`Forked.join` waits for it and raises that exception in the parent (the
child's traceback as its ``__cause__``), so an error surfaces as the
same one line it would in a serial run.
`can_fork` says when forking is safe: a POSIX system with more than one
CPU and no other Python thread running (the live ground station's
threads would not survive a fork).
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import traceback

_IGNORED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RemoteTraceback(Exception):
    """The child's traceback text (an exception's ``__cause__``)."""

    def __str__(self):
        return self.args[0]


def can_fork() -> bool:
    """A fork helps and is safe: two CPUs or more, one Python thread."""
    return (hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and threading.active_count() == 1)


def _pickled(error: BaseException) -> bytes:
    text = "".join(traceback.format_exception(type(error), error,
                                              error.__traceback__))
    try:
        payload = pickle.dumps((error, text))
        pickle.loads(payload)  # some rebuild only with other arguments
        return payload
    except Exception:  # noqa: BLE001 - an exception pickle cannot carry
        return pickle.dumps((RuntimeError(
            f"{type(error).__name__}: {error}"), text))


def _die_with(parent: int) -> None:
    """SIGKILL when `parent` dies (Linux's PR_SET_PDEATHSIG): a child of
    a killed run, or of a killed child, does not draw on alone."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # it died before that
        os._exit(1)


def _run_child(work, write: int, parent: int) -> None:
    """The child's part: `work`, then its outcome into the pipe."""
    payload = pickle.dumps(None)
    try:
        for s in _IGNORED:
            signal.signal(s, signal.SIG_IGN)
        _die_with(parent)
        work()
    except BaseException as e:  # noqa: BLE001 - sent to the parent
        payload = _pickled(e)
    try:
        with os.fdopen(write, "wb") as pipe:
            pipe.write(payload)
        sys.stdout.flush()
        sys.stderr.flush()
    except OSError:  # the parent is gone
        pass


class Forked:
    """`work` running in a forked child from construction to `join`."""

    def __init__(self, work, name: str = "forked work"):
        self.name = name
        sys.stdout.flush()  # else the child's exit would write them again
        sys.stderr.flush()
        read, write = os.pipe()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            try:
                os.close(read)
                _run_child(work, write, parent)
            finally:
                os._exit(0)
        os.close(write)
        self.pid: int | None = pid
        self._pipe = os.fdopen(read, "rb")

    def _reaped(self) -> None:
        self._pipe.close()
        _, self.status = os.waitpid(self.pid, 0)
        self.pid = None

    def join(self) -> None:
        """Waits for the child; raises its exception (or a RuntimeError
        when it died without a word: killed, crashed)."""
        payload = self._pipe.read()  # all of it: the child has exited
        self._reaped()
        if not payload:
            why = (f"killed by {signal.Signals(os.WTERMSIG(self.status)).name}"
                   if os.WIFSIGNALED(self.status)
                   else f"exit code {os.waitstatus_to_exitcode(self.status)}")
            raise RuntimeError(f"the process drawing the {self.name} died "
                               f"({why})")
        result = pickle.loads(payload)
        if result is not None:
            error, text = result
            raise error from RemoteTraceback(text)

    def wait(self) -> None:
        """Waits for the child, its outcome dropped (a caller with an
        error of its own to report)."""
        if self.pid is not None:
            self._pipe.read()
            self._reaped()

    def kill(self) -> None:
        """Ends the child at once (the run is abandoned) and reaps it."""
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self._reaped()
