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
    r = subprocess.run([sys.executable, "-m", "uavlab.scenarios.tracking",
                        "--duration", "1", "--out", str(tmp_path),
                        "--no-replay", "--no-plots", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "log.npz").is_file()


# ------------------------------------------------ issue 24: one line each

BAD_BUILD = '''
from dataclasses import dataclass
from uavlab.scenario import Scenario

@dataclass(frozen=True)
class C:
    duration: float = 1.0
    seed: int = 0

def build(config, session):
    raise RuntimeError("toy build failure")

SCENARIO = Scenario("badbuild", "raises in build", C, build, lambda c, l: {})
'''


def _main(capsys, *args):
    code = dut.main(list(args))
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()
             and not ln.startswith("uavlab: warning: duration")]
    assert "Traceback" not in err, err
    return code, lines


@pytest.fixture
def deep_yaml(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("log_period: " + "[" * 20000 + "]" * 20000 + "\n")
    return str(path)


def test_show_failures_are_one_line(tmp_path, capsys, deep_yaml):
    bad = tmp_path / "badbuild.py"
    bad.write_text(BAD_BUILD)
    code, lines = _main(capsys, "show", str(bad))
    assert code == 1 and len(lines) == 1
    assert lines[0].startswith("uavlab: error: building badbuild failed")
    (tmp_path / "afile").write_text("x")
    for svg, words in [(tmp_path, "is a folder"),
                       (tmp_path / "afile" / "x.svg", "is a file")]:
        code, lines = _main(capsys, "show", "tracking", "--svg", str(svg))
        assert code == 2 and len(lines) == 1 and words in lines[0], lines
    code, lines = _main(capsys, "show", "tracking", "--config", deep_yaml)
    assert code == 2 and len(lines) == 1 and "deeper" in lines[0]
    code, lines = _main(capsys, "show", "tracking", "--max-depth", "-5")
    assert code == 2 and "--max-depth" in lines[0]


def test_show_svg_into_a_missing_folder_makes_it(tmp_path, capsys):
    svg = tmp_path / "new" / "dir" / "d.svg"
    assert dut.main(["show", "tracking", "--svg", str(svg)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert any((tmp_path / "new" / "dir").iterdir())


def test_run_probes_are_one_line_exit_2(tmp_path, capsys, monkeypatch,
                                        deep_yaml):
    out = str(tmp_path / "o")
    monkeypatch.setenv("UAVLAB_GROUND_STATION_WAIT", "inf")
    code, lines = _main(capsys, "run", "tracking", "--live", "--out", out)
    assert code == 2 and "UAVLAB_GROUND_STATION_WAIT" in lines[0]
    monkeypatch.setenv("UAVLAB_GROUND_STATION_WAIT", "86401")
    code, lines = _main(capsys, "run", "tracking", "--live", "--out", out)
    assert code == 2 and "[0, 86400]" in lines[0]  # README's limit
    from uavlab.ground_station import wait_seconds

    monkeypatch.setenv("UAVLAB_GROUND_STATION_WAIT", "4000")
    assert wait_seconds() == 4000.0  # within README's "0 to 86400"
    monkeypatch.delenv("UAVLAB_GROUND_STATION_WAIT")
    assert wait_seconds() == 0.0
    assert not (tmp_path / "o").exists()
    for args, words in [
        (["gps-fusion", "--set", f"pf.particles={10 ** 32}"],
         "pf.particles"),
        (["tracking", "--set", "ardrone.substeps=100000"], "ardrone.substeps"),
        (["tracking", "--set", "log_period=1e-9"], "log_period"),
        (["tracking", "--set", "ardrone.command_period=1e-9"],
         "ardrone.command_period"),
        (["tracking", "--config", deep_yaml], "deeper than 32"),
    ]:
        code, lines = _main(capsys, "run", *args, "--out", out)
        assert code == 2 and len(lines) == 1 and words in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_out_dot_never_deletes_the_working_folder(tmp_path, capsys,
                                                  monkeypatch):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "main.py").write_text("print()")
    monkeypatch.chdir(tmp_path)
    code, lines = _main(capsys, "run", "tracking", "--duration", "0.5",
                        "--out", ".", "--overwrite", "--quiet")
    assert code == 2 and len(lines) == 1 and "working folder" in lines[0]
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert (tmp_path / "src" / "main.py").is_file()


def test_sweep_probes_are_one_line_exit_2(tmp_path, capsys, deep_yaml):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "summary.json").write_text("{}")
    for args, words in [
        (["--seeds", "0-2000000000"], "--seeds"),
        (["--config", deep_yaml], "deeper than 32"),
        (["--out", str(tmp_path / "mine")], "not a uavlab sweep"),
    ]:
        args = ["--out", str(tmp_path / "s")] + args
        code, lines = _main(capsys, "sweep", "tracking", "--workers", "0",
                            "--duration", "0.5", *args)
        assert code == 2 and len(lines) == 1 and words in lines[0], lines
    assert (tmp_path / "mine" / "summary.json").read_text() == "{}"
