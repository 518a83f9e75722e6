"""Every composed example runs through ``uavlab run examples/<file>.py``;
BUILD.md's worked example is one of them, copied verbatim."""

import re
from pathlib import Path

import numpy as np
import pytest

from uavlab.cli import main as cli_main
from uavlab.runner import load_log

ROOT = Path(__file__).parents[2]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob(
    "*.py") if "SCENARIO =" in p.read_text())  # scripts (gym_*) have none
SHORT = {"two_drones.py": 6.0, "face_follower_outdoors.py": 2.0,
         "pf_in_the_room.py": 3.0}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_and_writes_a_log(path, tmp_path):
    out = tmp_path / "run"
    code = cli_main(["run", str(path), "--duration", str(SHORT.get(path.name, 4.0)),
                     "--out", str(out), "--no-plots", "--quiet"])
    assert code == 0
    log = load_log(out)
    assert len(log["truth/t"]) > 10
    assert np.all(np.isfinite(log["truth/position"]))
    assert (out / "metrics.json").is_file()
    assert (out / "replay.html").is_file()


def worked_examples() -> list[tuple[str, str]]:
    """``(path, code)`` of every BUILD.md block marked
    ``<!-- worked example: examples/<file>.py -->``."""
    text = (ROOT / "BUILD.md").read_text()
    return re.findall(r"<!-- worked example: (\S+) -->\n```python\n"
                      r"(.*?)^```$", text, flags=re.S | re.M)


def test_build_md_quotes_its_worked_example_verbatim():
    found = worked_examples()
    assert [path for path, _ in found] == ["examples/two_drones.py"]
    for path, code in found:
        assert ROOT / path in EXAMPLES  # so the test above runs it
        assert code == (ROOT / path).read_text(), (
            f"BUILD.md's copy of {path} differs from the file: paste the "
            "file between the marker's ```python and ```")


def test_the_worked_example_swaps_the_filter_by_one_setting(tmp_path):
    """BUILD.md: ``--set estimator=pf`` swaps the filter of both drones."""
    out = tmp_path / "pf"
    assert cli_main(["run", str(ROOT / "examples/two_drones.py"), "--set",
                     "estimator=pf", "--duration", "1", "--out", str(out),
                     "--no-plots", "--no-replay", "--quiet"]) == 0
    config = (out / "config.yaml").read_text()
    assert re.search(r"^estimator: pf$", config, flags=re.M)
    log = load_log(out)
    for group in ("leader_estimate", "follower_estimate"):
        assert np.all(np.isfinite(log[f"{group}/position"]))
