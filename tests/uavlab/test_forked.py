"""Outputs drawn in a forked child (`uavlab.forked`), the figures shared
between two processes (`uavlab.plotting.claiming`), and a run's errors
in its figures told as in a serial run."""

import dataclasses
import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from uavlab import forked
from uavlab import plotting
from uavlab.discovery import resolve_scenario
from uavlab.runner import run_scenario

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX")


def test_the_childs_files_are_there_after_join(tmp_path):
    worker = forked.Forked(lambda: (tmp_path / "a.txt").write_text("child"))
    worker.join()
    assert (tmp_path / "a.txt").read_text() == "child"
    assert worker.pid is None


def test_the_childs_exception_is_raised_with_its_traceback():
    def work():
        raise ValueError("bad figure: no axes")

    worker = forked.Forked(work, "figures")
    with pytest.raises(ValueError, match="bad figure: no axes") as info:
        worker.join()
    assert isinstance(info.value.__cause__, forked.RemoteTraceback)
    assert "in work" in str(info.value.__cause__)


def test_an_exception_pickle_cannot_carry_keeps_its_name_and_message():
    class Odd(Exception):
        def __init__(self, a, b):  # pickle rebuilds it with one argument
            super().__init__(f"{a}/{b}")

    def work():
        raise Odd(1, 2)

    with pytest.raises(Exception, match="1/2") as info:
        forked.Forked(work).join()
    assert "Odd" in str(info.value) or type(info.value).__name__ == "Odd"


def test_a_child_that_dies_is_one_line_naming_how():
    worker = forked.Forked(lambda: os.kill(os.getpid(), signal.SIGKILL),
                           "figures")
    with pytest.raises(RuntimeError, match=r"figures died \(killed by "
                                           r"SIGKILL\)"):
        worker.join()


def test_kill_ends_a_child_at_once():
    worker = forked.Forked(lambda: signal.pause())  # ignores SIGINT/TERM
    worker.kill()
    assert worker.pid is None and os.WIFSIGNALED(worker.status)


def _figures(folder, log=None):
    """Six figures; `log` (a file) gets the number of each made here."""
    for i in range(6):
        fig, axes = plotting.figure()
        for ax in axes[:, 0]:  # a loop over ELSEWHERE's axes is empty
            ax.plot(np.arange(10) * i)
        axes[0, 0].set_title(f"figure {i}")
        if log is not None and fig is not plotting.ELSEWHERE:
            with open(log, "a") as f:
                f.write(f"{i}\n")
        plotting.save(fig, folder, f"f{i}")


def test_two_claiming_processes_draw_every_figure_once(tmp_path):
    serial, shared, claims = (tmp_path / n for n in ("s", "p", "claims"))
    for folder in (serial, shared, claims):
        folder.mkdir()
    _figures(serial)
    plotting.load_matplotlib()

    def draw(log):
        with plotting.claiming(claims):
            _figures(shared, log)

    worker = forked.Forked(lambda: draw(tmp_path / "child.txt"), "figures")
    draw(tmp_path / "parent.txt")
    worker.join()
    made = [set((tmp_path / f"{who}.txt").read_text().split())
            if (tmp_path / f"{who}.txt").exists() else set()
            for who in ("child", "parent")]
    assert made[0].isdisjoint(made[1])  # each figure made once
    assert made[0] | made[1] == {str(i) for i in range(6)}
    for i in range(6):  # the same bytes as serially
        assert ((shared / f"f{i}.png").read_bytes()
                == (serial / f"f{i}.png").read_bytes())
    assert plotting._claims is None


def test_outside_claiming_save_overwrites(tmp_path):
    (tmp_path / "f0.png").write_bytes(b"old")
    fig, _ = plotting.figure()
    plotting.save(fig, tmp_path, "f0")
    assert (tmp_path / "f0.png").read_bytes()[:4] == b"\x89PNG"


def test_a_run_draws_its_figures_beside_the_rest(tmp_path, monkeypatch):
    """tracking (shared_plots): a child is forked, every figure is written
    once, and the folder lists them all."""
    forks = []
    real = forked.Forked

    def spy(*args, **kwargs):
        forks.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr("uavlab.runner.Forked", spy)
    monkeypatch.setattr("uavlab.runner.can_fork", lambda: True)
    result = run_scenario("tracking", duration=0.5, out=tmp_path / "r",
                          quiet=True)
    assert result.status == "complete" and forks == [1]
    pngs = sorted(p.name for p in (result.out_dir / "plots").glob("*.png"))
    assert len(pngs) == 7 and (result.out_dir / "replay.html").is_file()
    listed = json.loads((result.out_dir / ".uavlab-run.json").read_text())
    assert {f"plots/{p}" for p in pngs} <= set(listed["files"])


def test_an_error_in_the_forked_figures_is_one_line(tmp_path, monkeypatch):
    def bad_plots(config, log, folder):
        raise ValueError("no figure today")

    scenario = dataclasses.replace(resolve_scenario("tracking"),
                                   plots=bad_plots)
    monkeypatch.setattr("uavlab.runner.can_fork", lambda: True)
    result = run_scenario(scenario, duration=0.5, out=tmp_path / "r",
                          quiet=True)
    assert result.status == "failed" and result.exit_code == 1
    assert result.reason == ("writing tracking's outputs raised ValueError: "
                             "no figure today")
    assert (result.out_dir / "replay.html").is_file()  # the rest written
    status = json.loads((result.out_dir / "status.json").read_text())
    assert status["status"] == "failed"
    assert "no figure today" in (result.out_dir / "error.txt").read_text()
    assert Path(result.out_dir / "metrics.json").is_file()
