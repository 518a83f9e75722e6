"""The `uavlab` command line: list, run, bad input -> one line, exit 2."""

import subprocess
import sys

import pytest

from uavlab import cli as dut


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "uavlab.cli", *args],
                          capture_output=True, text=True, timeout=300)


def test_list_names_the_foundation_scenarios(capsys):
    assert dut.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("tracking", "takeoff-hover-land"):
        assert name in out


@pytest.mark.parametrize("args, words", [
    (["run", "no-such-scenario"], "unknown scenario"),
    (["run", "tracking", "--set", "reference.shape=triangle"],
     "reference.shape"),
    (["run", "tracking", "--set", "nonsense=1"], "nonsense"),
    (["run", "tracking", "--duration", "-3"], "duration"),
    (["run", "tracking", "--set", "no_equals_sign"], "key=value"),
])
def test_bad_input_is_one_line_exit_2(args, words):
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert words in lines[0]
    assert "Traceback" not in r.stderr


def test_run_short_tracking(tmp_path):
    r = run_cli("run", "tracking", "--duration", "2", "--out",
                str(tmp_path), "--no-replay", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "metrics.json").is_file()
    assert "tracking_rmse" in r.stdout


def test_module_entry_point_is_the_same_run(tmp_path):
    r = subprocess.run([sys.executable, "-m", "scenarios.tracking",
                        "--duration", "1", "--out", str(tmp_path),
                        "--no-replay", "--no-plots", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "log.npz").is_file()
