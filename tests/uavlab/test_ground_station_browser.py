"""The ground station page in a real browser: Debian's Chromium, headless,
driven by Selenium against live ``tracking`` and ``gps-fusion`` runs
(subprocesses of the real command line).

The page is opened at the URL the run prints, its token included
(``?token=...``: without it the run refuses every API call,
`uavlab.station_http`); its script sends the token back on each call.

tracking: the page loads, the plots fill and update, a slider change, a
button press, a keyboard key and a gamepad (a fake
``navigator.getGamepads``, read by the page's own script) reach the
simulation and are in its log (``live/*``). gps-fusion (a short run,
ended once checked): the map panel shows the true, GPS-measured and estimated tracks
on geodetic axes, growing as the run flies, beside its plots and tuning
panel. ``scripts/system-deps.sh`` installs ``chromium`` and
``chromium-driver``; without them the test is skipped, saying so. The
driver path is given explicitly, so Selenium Manager never downloads
anything.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync",
         "--window-size=1600,1000")
REPO = Path(__file__).resolve().parents[2]
# Long enough for every step on a loaded machine; the test ends the run
# with SIGINT once its steps are done (the log of an interrupted run is
# kept, `uavlab.runner`), so CI does not wait for the whole duration.
SIM_SECONDS = 60.0

selenium = pytest.importorskip(
    "selenium", reason="selenium is not installed (pip install -e .[test])")

pytestmark = pytest.mark.skipif(
    not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
    reason="Debian's chromium and chromium-driver are not installed "
           "(scripts/system-deps.sh installs them as root)")


# navigator.getGamepads replaced by one standard-mapping pad with the
# given axes (arguments[0]), as the Gamepad API would report it
FAKE_GAMEPAD = """
const axes = arguments[0];
const pad = {index: 0, id: "fake pad (standard mapping)", connected: true,
             mapping: "standard", axes: axes,
             buttons: Array.from({length: 17}, () => ({value: 0, pressed: false}))};
Object.defineProperty(navigator, "getGamepads",
                      {value: () => [pad, null, null, null], configurable: true});
"""


def _browser(profile: Path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    options.page_load_strategy = "eager"  # not waiting for the iframe
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={profile}")
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)),
                            options=options)


def _wait(predicate, timeout: float, what: str, step: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def _live_run(out: Path, module: str = "uavlab.scenarios.tracking",
              args=("--duration", str(SIM_SECONDS))):
    env = dict(os.environ, UAVLAB_GROUND_STATION_WAIT="90",
               PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", module, "--live", "--quiet",
         "--no-plots", "--no-replay", *args, "--out", str(out)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    lines: queue.Queue = queue.Queue()
    output: list[str] = []

    def read():
        for line in proc.stdout:
            output.append(line)
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    end = time.monotonic() + 120
    while time.monotonic() < end:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            if proc.poll() is not None:
                break
            continue
        m = re.search(r"ground station at (http://\S+)", line)
        if m:
            return proc, m.group(1), output
    proc.kill()
    raise AssertionError("the live run printed no ground station URL:\n"
                         + "".join(output))


def _stop(proc) -> None:
    """Ends the live run as a user would (Ctrl-C): it writes the log of
    what it flew (exit 130), or it had finished (exit 0)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    proc.wait(timeout=120)


def test_live_page_plots_and_controls_reach_the_log(tmp_path):
    from selenium.webdriver.common.by import By

    out = tmp_path / "run"
    proc, url, output = _live_run(out)
    driver = None
    try:
        driver = _browser(tmp_path / "profile")
        driver.get(url)
        # The page is the ground station: Meshcat embedded, every control
        # on the page with its unit.
        frame = driver.find_element(By.ID, "meshcat")
        assert frame.get_attribute("src").startswith("http://localhost:")
        slider = driver.find_element(
            By.CSS_SELECTOR, 'input[type=range][data-control="k_px"]')
        assert slider.is_displayed()
        for name in ("Take off (T)", "Land (L)", "Switch control law (C)",
                     "Manual / auto (M)"):
            button = driver.find_element(
                By.CSS_SELECTOR, f'button[data-control="{name}"]')
            assert button.is_displayed(), name
        assert "[1/s^2]" in driver.find_element(By.ID, "controls").text

        def points():
            return driver.execute_script(
                "const d = document.getElementById('plot-position');"
                "return d && d.data ? d.data[0].x.length : 0;")

        first = _wait(points, 60, "the position plot's first samples")
        _wait(lambda: points() > first, 30, "the plots to update")
        axis = driver.execute_script(
            "return document.getElementById('plot-position')"
            ".layout.yaxis.title.text")
        assert axis == "x [m]"
        names = driver.execute_script(
            "return document.getElementById('plot-position')"
            ".data.map(t => t.name)")
        assert "x reference" in names and "x true" in names
        t_page = driver.execute_script("return window.__uavlab.t")
        assert t_page is not None and t_page > 0
        assert driver.find_element(By.ID, "rtf").text.endswith("x")

        slider.click()  # the middle of 0..8: k_px = 4
        _wait(lambda: driver.execute_script(
            "return document.querySelector("
            "'input[type=range][data-control=\"k_px\"]').value") == "4",
            30, "the slider to move")
        time.sleep(0.3)
        driver.find_element(By.CSS_SELECTOR,
                            'button[data-control="Land (L)"]').click()
        time.sleep(0.3)
        driver.find_element(By.TAG_NAME, "body").send_keys("c")  # law
        # A gamepad read by the page itself (a fake navigator.getGamepads:
        # headless Chromium has no pad): left stick 80 % up takes over.
        assert "mode 2" in driver.find_element(By.ID, "gamepad").text
        driver.execute_script(FAKE_GAMEPAD, [0.0, -0.8, 0.0, 0.0])
        _wait(lambda: "MANUAL" in driver.find_element(By.ID, "status").text,
              60, "the gamepad to take over (status MANUAL)")
        assert "fake pad" in driver.find_element(By.ID, "gamepad").text
        driver.save_screenshot(str(tmp_path / "ground_station.png"))
        _stop(proc)
    finally:
        if driver is not None:
            driver.quit()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, 130), "".join(output)

    from uavlab.runner import load_log

    log = load_log(out)
    changed = [(str(log["live/names"][i]), t, v) for t, i, v in zip(
        log["live/t"], log["live/parameter_index"], log["live/value"])]
    by_name = {}
    for name, t, v in changed:
        by_name.setdefault(name, []).append((t, v))
    assert by_name["k_px"][-1][1] == pytest.approx(4.0)
    assert "Land (L)" in by_name and by_name["flight"][-1][1] == 0.0
    assert "Switch control law (C)" in by_name
    assert by_name["control law"][-1][1] == 1.0
    # The page's gamepad flew the pilot's command: manual, climbing.
    assert by_name["manual"][-1][1] == 1.0
    assert by_name["pilot climb rate [m/s]"][-1][1] == pytest.approx(0.56)
    # Landing reached the reference the drone flies: grounded after it.
    t_land = by_name["Land (L)"][0][0]
    after = log["reference/t"] > t_land + 0.02
    assert after.any()
    assert np.all(log["reference/position"][after, 2] == 0.0)


GPS_SECONDS = 20.0  # ended by SIGINT once the map is checked


def test_gps_fusion_live_map_shows_the_three_tracks_updating(tmp_path):
    from selenium.webdriver.common.by import By

    out = tmp_path / "run"
    proc, url, output = _live_run(out, "uavlab.scenarios.gps_fusion",
                                  ("--set", f"duration={GPS_SECONDS}"))
    driver = None
    try:
        driver = _browser(tmp_path / "profile")
        driver.get(url)
        assert driver.find_element(By.ID, "map-section").is_displayed()
        for name in ("k1 (x, y) [1/s]", "reference offset x [m]"):
            assert driver.find_element(
                By.CSS_SELECTOR,
                f'input[type=range][data-control="{name}"]').is_displayed()
        for name in ("Take off (T)", "Land (L)", "Switch control law (C)"):
            assert driver.find_element(
                By.CSS_SELECTOR, f'button[data-control="{name}"]') \
                .is_displayed()

        def counts():
            return driver.execute_script(
                "const d = document.getElementById('map');"
                "if (!d || !d.data) return null;"
                "const out = {};"
                "for (const t of d.data) out[t.name] = t.x.length;"
                "return out;")

        def tracks_drawn():
            c = counts()
            return c if c and all(c.get(k, 0) >= 2 for k in (
                "true", "GPS fixes", "EKF")) else None

        first = _wait(tracks_drawn, 60, "the map's true, GPS and EKF tracks")
        later = _wait(lambda: (lambda c: c if c and all(
            c[k] > first[k] for k in ("true", "GPS fixes", "EKF"))
            else None)(counts()), 30, "the three tracks to grow")
        assert set(later) >= {"reference", "true", "GPS fixes", "EKF", "PF",
                              "bias EKF", "bias PF"}
        layout = driver.execute_script(
            "const l = document.getElementById('map').layout;"
            "return [l.xaxis.title.text, l.yaxis.title.text];")
        assert layout == ["longitude [deg]", "latitude [deg]"]
        # near the map origin (the default GeoOrigin), metres apart
        lon, lat = driver.execute_script(
            "const t = document.getElementById('map').data"
            ".find(t => t.name === 'true');"
            "return [t.x[t.x.length - 1], t.y[t.y.length - 1]];")
        assert abs(lat - 49.40033) < 1e-3 and abs(lon - 2.80049) < 1e-3
        names = driver.execute_script(
            "return document.getElementById('plot-estimator_error')"
            ".data.map(t => t.name)")
        assert "x EKF" in names and "x GPS fix" in names
        driver.save_screenshot(str(tmp_path / "gps_ground_station.png"))
        _stop(proc)
    finally:
        if driver is not None:
            driver.quit()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode in (0, 130), "".join(output)
    from uavlab.runner import load_log

    log = load_log(out)
    assert "live/names" in log and "k1 (x, y) [1/s]" in list(
        log["live/names"])
