"""Native (C) kernels of the fast loops, compiled once per machine, loaded
with `ctypes`.

A kernel is a C file beside its Python module (``quadrotor_kernels.c``,
``pd_kernel.c``): the plain-float reference's operations in the same order.
:func:`load` compiles it with the system's C compiler (``$CC`` or ``cc``)
into ``$XDG_CACHE_HOME/uavlab/native`` (``~/.cache``; the file name carries
a hash of the source, the flags and the compiler, so an edit recompiles),
~0.2 s the first time, and loads it (~1 ms) afterwards: unlike a JIT, no
compiler is imported at start-up. The flags keep IEEE arithmetic as Python
does it: ``-ffp-contract=off`` (no fused multiply-add) and
``-fno-builtin`` (no ``sincos`` merging or constant folding of libm
calls), so a kernel gives its reference's bits, which the tests check.

No compiler, a failed build or ``UAVLAB_NATIVE=0``: :func:`load` returns
None and the systems run their Python reference (same results, slower).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-builtin",
         "-fno-fast-math")
_LOADED: dict[str, ctypes.CDLL | None] = {}


def enabled() -> bool:
    """False when ``UAVLAB_NATIVE=0`` asks for the Python references."""
    return os.environ.get("UAVLAB_NATIVE", "1") != "0"


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "uavlab" / "native"


def _compiler() -> str | None:
    cc = os.environ.get("CC", "cc")
    return shutil.which(cc)


def load(source) -> ctypes.CDLL | None:
    """The compiled library of the C file ``source`` (built on first use),
    or None (see the module docstring)."""
    if not enabled():  # asked at every call: the switch may change
        return None
    source = Path(source)
    key = str(source)
    if key in _LOADED:
        return _LOADED[key]
    lib = None
    try:
        lib = _build_and_load(source)
    except (OSError, subprocess.CalledProcessError) as e:
        why = (e.stderr.decode(errors="replace").strip().splitlines()[:1]
               if isinstance(e, subprocess.CalledProcessError) and e.stderr
               else [])
        print(f"uavlab: native kernel {source.name} unavailable "
              f"({type(e).__name__}{': ' + why[0] if why else ''}); using "
              "the Python reference", file=sys.stderr)
    _LOADED[key] = lib
    return lib


def _build_and_load(source: Path) -> ctypes.CDLL | None:
    cc = _compiler()
    if cc is None:
        return None
    text = source.read_bytes()
    digest = hashlib.sha256(text + " ".join((cc, *FLAGS)).encode())
    target = cache_dir() / f"{source.stem}-{digest.hexdigest()[:16]}.so"
    if not target.is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
        os.close(fd)
        try:
            subprocess.run([cc, *FLAGS, "-o", tmp, str(source), "-lm"],
                           check=True, capture_output=True)
            os.replace(tmp, target)  # atomic: concurrent builds are fine
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return ctypes.CDLL(str(target))


def bind(lib: ctypes.CDLL, name: str, buffers, scalars=(),
         restype=None):
    """``lib.name`` with its leading array arguments fixed to `buffers`
    (C-contiguous float64 arrays the caller keeps, and fills before each
    call): a callable taking only the trailing `scalars` (ctypes types).
    No per-call conversion of arrays: a call costs ~1 us. The callable
    holds the arrays (``.buffers``), so they live as long as it does."""
    for b in buffers:
        if b.dtype != "float64" or not b.flags.c_contiguous:
            raise ValueError(f"{name}: buffers must be contiguous float64")
    fn = getattr(lib, name)
    fn.argtypes = [ctypes.c_void_p] * len(buffers) + list(scalars)
    fn.restype = restype
    call = functools.partial(fn, *(b.ctypes.data for b in buffers))
    call.buffers = tuple(buffers)
    return call


COPY_KERNEL = Path(__file__).with_name("native_copy.c")


class GroupWriter:
    """All the discrete-state groups of a LeafSystem written in one Drake
    call: ``write(discrete_state)`` copies each group's source array
    (``sources``, one per group in declaration order, arrays the caller
    keeps and fills before each call) into a staging `DiscreteValues`
    made once here (one native call, `native_copy.c`; numpy copies
    without it), then ``discrete_state.SetFrom(staging)``: ~1.5 us for
    every group against ~1.3 us per group with ``set_value``. The values
    are the sources' exactly (a copy), so the results keep their bits."""

    def __init__(self, system, sources):
        n = system.num_discrete_state_groups()
        if len(sources) != n:
            raise ValueError(f"{system.get_name() or type(system).__name__}:"
                             f" {len(sources)} sources for {n} groups")
        self.staging = system.AllocateDiscreteVariables()
        self._pairs = []
        for i, src in enumerate(sources):
            view = self.staging.get_mutable_vector(i).get_mutable_value()
            if (src.dtype != "float64" or not src.flags.c_contiguous
                    or src.size != view.size):
                raise ValueError(f"group {i}: the source must be a "
                                 f"contiguous float64 array of {view.size}")
            self._pairs.append((src, view))
        self.sources = tuple(sources)
        self._copy = None
        lib = load(COPY_KERNEL)
        if lib is not None:
            self._spec = np.array([v for src, view in self._pairs for v in (
                src.ctypes.data, view.ctypes.data, src.size)],
                dtype=np.int64)
            fn = lib.copy_blocks
            fn.argtypes, fn.restype = [ctypes.c_void_p, ctypes.c_int], None
            self._copy = functools.partial(fn, self._spec.ctypes.data,
                                           len(self._pairs))

    def write(self, discrete_state) -> None:
        if self._copy is not None:
            self._copy()
        else:
            for src, view in self._pairs:
                view[:] = src
        discrete_state.SetFrom(self.staging)
