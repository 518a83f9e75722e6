"""Scenarios from outside ``uavlab/scenarios/``: ``uavlab run FILE.py``,
``module:ATTR``, ``uavlab sweep`` on them, and bad specs (one line, exit 2)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

from uavlab import cli
from uavlab import runner
from uavlab.discovery import ScenarioError, canonical_spec, resolve_scenario

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "tests" / "uavlab" / "user_scenario_example.py"
MODULE_SPEC = "tests.uavlab.user_scenario_example:SCENARIO"
OUTPUTS = ("config.yaml", "log.npz", "log.mat", "metrics.json",
           "plots/xy.png", "replay.html")


def assert_valid_svg(path: Path) -> None:
    root = ElementTree.parse(path).getroot()
    assert root.tag.rsplit("}", 1)[-1] == "svg", root.tag


def test_run_file_from_another_folder_writes_every_output(tmp_path):
    """A subprocess started elsewhere: the file is found by its path, its
    defaults come from its dataclass (it has no uavlab/scenarios/configs YAML)."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "uavlab.cli", "run",
                        str(EXAMPLE), "--duration", "1.5", "--out", str(out),
                        "--quiet"], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "tracking_rmse" in r.stdout
    for name in OUTPUTS:
        assert (out / name).is_file(), name
    config = (out / "config.yaml").read_text()
    assert "radius: 0.5" in config and "duration: 1.5" in config
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0.0 <= metrics["tracking_rmse"]["value"] < 0.5
    if shutil.which("dot"):
        assert_valid_svg(out / "diagram.svg")
    else:
        assert (out / "diagram.dot").is_file()


def test_run_module_attr_and_file_attr(tmp_path, capsys):
    for i, spec in enumerate([MODULE_SPEC, f"{EXAMPLE}:SCENARIO"]):
        out = tmp_path / str(i)
        assert cli.main(["run", spec, "--duration", "1", "--out", str(out),
                         "--quiet", "--no-replay", "--set",
                         "reference.radius=0.8"]) == 0
        assert "radius: 0.8" in (out / "config.yaml").read_text()
        assert (out / "log.npz").is_file()
    assert "tracking_rmse" in capsys.readouterr().out


def test_the_same_file_resolves_to_one_scenario():
    a = resolve_scenario(str(EXAMPLE))
    b = resolve_scenario(f"{EXAMPLE}:SCENARIO")
    assert a is b and a.name == "user-circle"
    assert canonical_spec("x/y.py:A") == f"{Path('x/y.py').resolve()}:A"
    assert canonical_spec("tracking") == "tracking"


def test_scenario_main_entry_point(tmp_path):
    scenario = resolve_scenario(MODULE_SPEC)
    args = ["--duration", "0.5", "--out", str(tmp_path), "--quiet",
            "--no-replay", "--no-plots"]
    assert runner.main(scenario, args) == 0
    assert (tmp_path / "metrics.json").is_file()
    assert runner.main(scenario, ["--set", "nonsense=1"]) == 2


def test_sweep_a_file_on_dask_workers(tmp_path, monkeypatch):
    """The workers get the spec string (made absolute) and resolve it."""
    monkeypatch.chdir(ROOT)
    code = cli.main(["sweep", "tests/uavlab/user_scenario_example.py",
                     "--seeds", "1-2", "--duration", "0.5", "--workers",
                     "1", "--out", str(tmp_path), "--quiet"])
    assert code == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert [r["status"] for r in results] == ["ok", "ok"]
    info = json.loads((tmp_path / "sweep.json").read_text())
    assert info["scenario_spec"] == str(EXAMPLE)
    assert {r["pid"] for r in results} != {__import__("os").getpid()}


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("command", ["run", "show", "sweep"])
@pytest.mark.parametrize("make_spec, words", [
    (lambda d: str(d / "missing.py"), "file not found"),
    (lambda d: f"{EXAMPLE}:NOPE", "has no attribute NOPE"),
    (lambda d: f"{EXAMPLE}:CircleConfig", "not a uavlab.scenario.Scenario"),
    (lambda d: write(d, "no_scenario.py", "X = 1\n"),
     "has no attribute SCENARIO"),
    (lambda d: write(d, "broken.py", "import no_such_package_zz\n"),
     "cannot import"),
    (lambda d: write(d, "syntax.py", "x = (\n"), "SyntaxError"),
    (lambda d: write(d, "raises.py", "raise RuntimeError('boom')\n"),
     "RuntimeError: boom"),
    (lambda d: "no_such_package_zz.module:ATTR", "no module named"),
    (lambda d: "tests.uavlab.user_scenario_example:metrics",
     "is a function"),
    (lambda d: "no-such-scenario", "unknown scenario"),
])
def test_bad_spec_is_one_line_exit_2(command, make_spec, words, tmp_path,
                                     capsys):
    spec = make_spec(tmp_path)
    argv = [command, spec]
    if command == "sweep":
        argv += ["--workers", "0", "--out", str(tmp_path / "sweep")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("uavlab: error: scenario: "), lines[0]
    assert words in lines[0]
    assert "Traceback" not in err


def test_scenario_error_is_a_config_error():
    with pytest.raises(ScenarioError) as e:
        resolve_scenario("what is this")
    assert isinstance(e.value, ValueError) and e.value.field == "scenario"
    assert str(e.value).startswith("scenario: cannot read")
