"""uavlab.systems.native: builds a C kernel once into the cache (keyed by its
source), loads it, binds buffers; without a compiler it returns None."""

import ctypes

import numpy as np
import pytest

from uavlab.systems import native

SOURCE = "void twice(const double *x, double *y, int n) {\n" \
         "  for (int i = 0; i < n; i++) y[i] = 2.0 * x[i];\n}\n"


def test_build_cache_and_bind(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(native, "_LOADED", {})
    src = tmp_path / "k.c"
    src.write_text(SOURCE)
    lib = native.load(src)
    if native._compiler() is None:
        assert lib is None
        return
    built = list((tmp_path / "cache" / "uavlab" / "native").glob("k-*.so"))
    assert len(built) == 1
    x, y = np.arange(3.0), np.zeros(3)
    native.bind(lib, "twice", [x, y], [ctypes.c_int])(3)
    assert y.tolist() == [0.0, 2.0, 4.0]
    assert native.load(src) is lib  # loaded once per process
    monkeypatch.setattr(native, "_LOADED", {})
    src.write_text(SOURCE + "\n/* edited */\n")
    native.load(src)  # a new source: a new library beside the old
    assert len(list(built[0].parent.glob("k-*.so"))) == 2


def test_no_compiler_or_disabled_gives_none(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    src = tmp_path / "k.c"
    src.write_text(SOURCE)
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("CC", "no-such-compiler-uavlab")
    assert native.load(src) is None
    monkeypatch.delenv("CC")
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", "0")
    assert native.load(src) is None


def test_a_failed_build_falls_back(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(native, "_LOADED", {})
    src = tmp_path / "bad.c"
    src.write_text("this is not C\n")
    assert native.load(src) is None
    if native._compiler() is not None:
        assert "bad.c unavailable" in capsys.readouterr().err


def test_bind_refuses_non_float64_buffers():
    import pytest

    with pytest.raises(ValueError, match="float64"):
        native.bind(None, "f", [np.zeros(3, np.float32)])


def test_disabling_after_a_load_is_honoured_and_bind_keeps_its_buffers(
        tmp_path, monkeypatch):
    import gc

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(native, "_LOADED", {})
    src = tmp_path / "k.c"
    src.write_text(SOURCE)
    lib = native.load(src)
    if lib is None:  # no compiler here
        return
    monkeypatch.setenv("UAVLAB_NATIVE", "0")
    assert native.load(src) is None  # the cache does not override it
    monkeypatch.delenv("UAVLAB_NATIVE")
    assert native.load(src) is lib
    x, y = np.arange(4.0), np.zeros(4)
    call = native.bind(lib, "twice", [x, y], [ctypes.c_int])
    del x, y  # the caller lets go: the callable still holds them
    gc.collect()
    call(4)
    assert call.buffers[1].tolist() == [0.0, 2.0, 4.0, 6.0]


class _ThreeGroups:
    """A LeafSystem with groups of 2, 3 and 1 entries."""

    @staticmethod
    def make():
        from pydrake.systems.framework import LeafSystem

        system = LeafSystem()
        for n in (2, 3, 1):
            system.DeclareDiscreteState(n)
        return system



@pytest.mark.parametrize("use_native", ["1", "0"])
def test_group_writer_copies_every_group_exactly(monkeypatch, use_native):
    """`GroupWriter.write` leaves every group of the target equal to its
    source, bit for bit (NaN, -0.0, subnormals too), with the native copy
    and with the numpy fallback, and again after the sources change."""
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setenv("UAVLAB_NATIVE", use_native)
    system = _ThreeGroups.make()
    sources = (np.zeros(2), np.zeros(3), np.zeros(1))
    writer = native.GroupWriter(system, sources)
    assert (writer._copy is not None) == (use_native == "1" and
                                          native._compiler() is not None)
    target = system.AllocateDiscreteVariables()
    rng = np.random.default_rng(2)
    for values in ([np.nan, -0.0], [5e-324, -np.inf, 1.5], [7.0]), None:
        for src, v in zip(sources, values or [rng.normal(size=s.size)
                                              for s in sources]):
            src[:] = v
        writer.write(target)
        for i, src in enumerate(sources):
            got = target.get_vector(i).CopyToVector()
            assert got.view(np.uint64).tolist() == \
                src.view(np.uint64).tolist()


def test_group_writer_refuses_a_wrong_layout():
    system = _ThreeGroups.make()
    with pytest.raises(ValueError, match="2 sources for 3 groups"):
        native.GroupWriter(system, (np.zeros(2), np.zeros(3)))
    with pytest.raises(ValueError, match="group 1"):
        native.GroupWriter(system, (np.zeros(2), np.zeros(4), np.zeros(1)))
