"""uavlab.live and the stations without a browser: the live Meshcat's
`ControlPanel` (what the live systems read, written in a run by the page's
relay only) driven from the test: sliders set, buttons clicked, a gamepad
state set."""

from dataclasses import dataclass

import msgpack
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from uavlab.config import ConfigError
from uavlab.ground_station import live_capable, live_meshcat
from uavlab.live.adapters import CommandSwitch, ControlLaw, TunableLaw
from uavlab.live.controls import (
    CENTER_BUTTON,
    MANUAL_BUTTON,
    PILOT_NAMES,
    LiveButton,
    LiveParameters,
    LiveSelector,
    LiveSlider,
    PilotParams,
    gamepad_command,
    value_history,
)
from uavlab.live.scene_plot import LivePlot, nice_ticks, plot_polyline
from uavlab.live.view import VIEW_ASPECT, VIEW_FOV_DEG, fit_camera
from uavlab.recording import SignalRecorder
from uavlab.runner import load_log, run_scenario
from uavlab.scenario import BuiltRun, Scenario
from uavlab.scenarios._gps_fusion_station import TunableSlidingMode
from uavlab.scenarios._tracking_station import (
    TRACKING_GAINS,
    add_tracking_ground_station,
)
from uavlab.systems.controllers.pd import PDGains
from uavlab.systems.operators.control_panel import ControlPanel, inputs_of
from uavlab.systems.plants.ardrone import ArDrone
from uavlab.systems.references import Hold, ReferenceSource

PERIOD = 0.01


@pytest.fixture(scope="module")
def meshcat():
    return live_meshcat()


def panel(meshcat):
    """The controls the live systems read (not Meshcat's own)."""
    found = inputs_of(meshcat)
    assert isinstance(found, ControlPanel)
    return found


def click(meshcat, name):
    panel(meshcat).Click(name)


def gamepad(meshcat, axes):
    """A gamepad state; no axes: the pad is released (no index)."""
    panel(meshcat).SetGamepad(0 if axes else None, axes, [0.0] * 4)


@dataclass(frozen=True)
class ToyGains:
    kp: float = 1.0
    offset: float = 0.0


def toy_law(state, reference, gains):
    return [gains.kp * (reference[0] - state[0]) + gains.offset, 0.0, 0.0,
            0.0]


def _toy_diagram(meshcat, **kwargs):
    builder = DiagramBuilder()
    params = builder.AddSystem(LiveParameters(
        meshcat, sliders=[LiveSlider("kp", 0.0, 5.0, 1.0, step=0.1)],
        selectors=[LiveSelector("law", ("a", "b"))],
        buttons=[LiveButton("Jump", sets=(("kp", 4.0), ("law", 1))),
                 LiveButton("Next law", cycles="law")],
        period=PERIOD, **kwargs))
    law = builder.AddSystem(TunableLaw(
        [ControlLaw("a", toy_law, ToyGains()),
         ControlLaw("b", toy_law, ToyGains(offset=100.0))],
        ["kp"], period=PERIOD))
    state = builder.AddSystem(ConstantVectorSource(np.zeros(12)))
    ref = builder.AddSystem(ConstantVectorSource([2.0] + [0.0] * 8))
    builder.Connect(state.get_output_port(), law.GetInputPort("state"))
    builder.Connect(ref.get_output_port(), law.GetInputPort("reference"))
    builder.Connect(params.GetOutputPort("values"),
                    law.GetInputPort("gains"))
    builder.Connect(params.GetOutputPort("selections"),
                    law.GetInputPort("law"))
    diagram = builder.Build()
    return diagram, params, law


def _command(diagram, law, simulator):
    ctx = law.GetMyContextFromRoot(simulator.get_context())
    return law.GetOutputPort("command").Eval(ctx)


def test_slider_change_takes_effect_within_one_control_period(meshcat):
    diagram, params, law = _toy_diagram(meshcat, pilot=None)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.2049)
    assert _command(diagram, law, simulator)[0] == pytest.approx(2.0)
    panel(meshcat).SetSliderValue("kp", 3.0)  # the user moves the slider
    t_change = simulator.get_context().get_time()
    simulator.AdvanceTo(t_change + PERIOD)
    assert _command(diagram, law, simulator)[0] == pytest.approx(6.0)
    rows = params.changes(simulator.get_context())
    assert len(rows) == 1
    t, index, value = rows[0]
    assert params.names[index] == "kp" and value == pytest.approx(3.0)
    assert t_change < t <= t_change + PERIOD + 1e-9


def test_button_sets_values_and_switches_the_law(meshcat):
    diagram, params, law = _toy_diagram(meshcat, pilot=None)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.105)
    click(meshcat, "Jump")
    simulator.AdvanceTo(0.105 + PERIOD)
    # kp = 4 and law b (offset 100): 4 * 2 + 100.
    assert _command(diagram, law, simulator)[0] == pytest.approx(108.0)
    assert panel(meshcat).GetSliderValue("kp") == pytest.approx(4.0)
    log = params.collect(simulator.get_context())
    changed = {str(log["live/names"][i]): v for i, v in
               zip(log["live/parameter_index"], log["live/value"])}
    assert changed == {"Jump": 1.0, "kp": 4.0, "law": 1.0}
    assert np.all(log["live/t"] == pytest.approx(0.11))
    t, v = value_history(log, "kp", 1.0)
    assert list(v) == [1.0, 4.0] and t[0] == 0.0
    click(meshcat, "Next law")  # law b -> a (cycles over two choices)
    simulator.AdvanceTo(0.105 + 2 * PERIOD)
    assert _command(diagram, law, simulator)[0] == pytest.approx(8.0)


def _pilot_diagram(meshcat, pilot=PilotParams()):
    builder = DiagramBuilder()
    params = builder.AddSystem(LiveParameters(meshcat, pilot=pilot,
                                                  period=PERIOD))
    auto = builder.AddSystem(ConstantVectorSource([0.01, 0.02, 0.03, 0.04]))
    switch = builder.AddSystem(CommandSwitch(4))
    builder.Connect(auto.get_output_port(),
                    switch.GetInputPort("auto_command"))
    builder.Connect(params.GetOutputPort("pilot_command"),
                    switch.GetInputPort("pilot_command"))
    builder.Connect(params.GetOutputPort("manual"),
                    switch.GetInputPort("manual"))
    return builder.Build(), params, switch


def test_keyboard_pilot_and_manual_toggle(meshcat):
    diagram, params, switch = _pilot_diagram(meshcat)
    simulator = Simulator(diagram)
    ctx = switch.GetMyContextFromRoot(simulator.get_context())
    out = switch.GetOutputPort("command")
    simulator.AdvanceTo(0.055)  # mid-period: no event on the boundary
    np.testing.assert_allclose(out.Eval(ctx), [0.01, 0.02, 0.03, 0.04])
    # Two presses of W (a pilot slider's increment key) and M (manual).
    panel(meshcat).SetSliderValue(PILOT_NAMES[1], 2 * 0.21 / 5)
    click(meshcat, MANUAL_BUTTON)
    simulator.AdvanceTo(0.055 + PERIOD)
    np.testing.assert_allclose(out.Eval(ctx), [0.0, 0.084, 0.0, 0.0],
                               atol=1e-9)
    click(meshcat, CENTER_BUTTON)
    simulator.AdvanceTo(0.055 + 3 * PERIOD)
    np.testing.assert_allclose(out.Eval(ctx), [0, 0, 0, 0], atol=1e-12)
    click(meshcat, MANUAL_BUTTON)  # back to autonomous flight
    simulator.AdvanceTo(0.055 + 4 * PERIOD)
    np.testing.assert_allclose(out.Eval(ctx), [0.01, 0.02, 0.03, 0.04])
    names = [params.names[i] for _, i, _ in
             params.changes(simulator.get_context())]
    assert names.count("manual") == 2


def test_gamepad_takes_over(meshcat):
    pilot = PilotParams()
    diagram, params, switch = _pilot_diagram(meshcat, pilot)
    simulator = Simulator(diagram)
    ctx = switch.GetMyContextFromRoot(simulator.get_context())
    simulator.AdvanceTo(0.055)  # mid-period: no event on the boundary
    gamepad(meshcat, [0.0, -1.0, 0.5, 0.05])  # full climb, half roll right
    simulator.AdvanceTo(0.055 + PERIOD)
    np.testing.assert_allclose(
        switch.GetOutputPort("command").Eval(ctx),
        [0.5 * pilot.max_tilt, 0.0, pilot.max_climb_rate, 0.0], atol=1e-12)
    gamepad(meshcat, [])  # released: the keyboard sliders fly again
    click(meshcat, MANUAL_BUTTON)
    simulator.AdvanceTo(0.055 + 2 * PERIOD)
    np.testing.assert_allclose(
        switch.GetOutputPort("command").Eval(ctx), [0.01, 0.02, 0.03, 0.04])


def test_gamepad_mapping_signs():
    p = PilotParams(deadzone=0.1)
    assert gamepad_command([0.05, 0.0, -0.09, 0.0], p) is None
    roll, pitch, climb, yaw = gamepad_command([1.0, 1.0, -1.0, -1.0], p)
    assert roll == -p.max_tilt  # right stick left: roll left
    assert pitch == p.max_tilt  # right stick up: forward
    assert climb == -p.max_climb_rate  # left stick down: sink
    assert yaw == -p.max_yaw_rate  # left stick right: yaw right


def test_bad_specs_name_the_field(meshcat):
    with pytest.raises(ConfigError, match="kp.value"):
        LiveSlider("kp", 0.0, 1.0, 2.0)
    with pytest.raises(ConfigError, match="Go.sets"):
        LiveParameters(meshcat, buttons=[LiveButton(
            "Go", sets=(("nothing", 1.0),))], pilot=None)
    with pytest.raises(ConfigError, match="Go.cycles"):
        LiveParameters(meshcat, buttons=[LiveButton(
            "Go", cycles="nothing")], pilot=None)


def test_live_plot_window_and_drawing(meshcat):
    builder = DiagramBuilder()
    from pydrake.systems.primitives import Sine

    sine = builder.AddSystem(Sine(np.array([1.0, 2.0]), np.array([1.0, 1.0]),
                                  np.zeros(2)))
    plot = builder.AddSystem(LivePlot(
        meshcat, title="toy", size=2, signals={"a": 0, "b": 1}, window=1.0,
        sample_period=0.05))
    builder.Connect(sine.get_output_port(0), plot.GetInputPort("signal"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(2.0)
    t, values = plot.window_data(
        plot.GetMyContextFromRoot(simulator.get_context()))
    assert len(t) == plot.samples == 21  # a full 1 s window at 20 Hz
    assert t[-1] - t[0] == pytest.approx(1.0)
    assert 2.0 - 0.05 - 1e-9 <= t[-1] <= 2.0
    np.testing.assert_allclose(values[:, 1], 2.0 * np.sin(t), atol=1e-9)
    assert meshcat.HasPath("/live_plots/toy/grid")
    # The drawn polyline (what the browser gets): inside the panel, the
    # newest sample at its right edge, higher values higher up.
    packed = msgpack.unpackb(meshcat._GetPackedObject(
        "/live_plots/toy/signal1"), raw=False)
    ext = packed["object"]["geometries"][0]["data"]["attributes"][
        "position"]["array"]
    xyz = np.frombuffer(ext.data, np.float32).reshape(-1, 3)
    x0, y0, z0 = -2.0, 3.0, 0.5  # the default origin
    assert len(xyz) == len(t)
    assert np.all((xyz[:, 0] >= x0 - 1e-5) & (xyz[:, 0] <= x0 + 4.0 + 1e-5))
    assert np.all((xyz[:, 2] >= z0 - 1e-5) & (xyz[:, 2] <= z0 + 2.0 + 1e-5))
    assert np.allclose(xyz[:, 1], y0 - 0.01)
    assert xyz[-1, 0] == pytest.approx(x0 + 4.0, abs=1e-5)
    order = np.argsort(values[:, 1])
    assert np.all(np.diff(xyz[order, 2]) >= -1e-5)
    assert meshcat.GetSliderValue(plot.readout_names[1]) == pytest.approx(
        2.0 * np.sin(t[-1]), abs=1e-3)
    u, v = plot_polyline(t, values[:, 0], t[-1], window=1.0, lo=-1.0,
                             hi=1.0, width=4.0, height=2.0)
    assert u[0] == pytest.approx(0.0) and u[-1] == pytest.approx(4.0)
    assert np.all((v >= 0) & (v <= 2.0))
    assert nice_ticks(-0.3, 1.7) == pytest.approx([0.0, 0.5, 1.0, 1.5])


def test_tracking_ground_station_flies_lands_and_retunes(meshcat):
    builder = DiagramBuilder()
    drone = builder.AddSystem(ArDrone(initial_state=[0, 0, 1.0] + [0] * 9))
    ref = builder.AddSystem(ReferenceSource(Hold((0.5, 0.0, 1.0))))
    station = add_tracking_ground_station(
        builder, meshcat, state_port=drone.GetOutputPort("state"),
        reference_port=ref.GetOutputPort("reference"),
        command_port=drone.GetInputPort("command"), gains=PDGains())
    simulator = Simulator(builder.Build())
    root = simulator.get_context()
    state = drone.GetOutputPort("state")
    dctx = drone.GetMyContextFromRoot(root)
    simulator.AdvanceTo(6.0)
    np.testing.assert_allclose(state.Eval(dctx)[:3], [0.5, 0.0, 1.0],
                               atol=0.1)
    panel(meshcat).SetSliderValue("reference offset z [m]", 0.5)
    simulator.AdvanceTo(12.0)
    assert state.Eval(dctx)[2] == pytest.approx(1.5, abs=0.1)
    click(meshcat, "Land (L)")
    simulator.AdvanceTo(20.0)
    assert state.Eval(dctx)[2] < 0.1
    # A gain slider reaches the controller: k_px = 0 removes the x action.
    panel(meshcat).SetSliderValue("flight (0 landed, 1 flying)", 1)
    panel(meshcat).SetSliderValue("k_px", 0.0)
    simulator.AdvanceTo(20.0 + 2 * PERIOD)
    law_ctx = station.controller.GetMyContextFromRoot(root)
    gains = station.controller.GetInputPort("gains").Eval(law_ctx)
    assert gains[list(TRACKING_GAINS).index("k_px")] == 0.0
    log = station.collect(root)
    names = [str(log["live/names"][i]) for i in log["live/parameter_index"]]
    assert names[:3] == ["reference offset z [m]", "Land (L)", "flight"]
    assert sorted(names[3:]) == ["flight", "k_px"]  # the same poll
    assert list(np.diff(log["live/t"]) >= 0) == [True] * 4


@dataclass(frozen=True)
class LiveToyConfig:
    duration: float = 1.0
    seed: int = 0


@live_capable
def _live_toy_build(config, session):
    """A toy scenario that opts in to the ground station when live."""
    builder = DiagramBuilder()
    assert session.live and session.meshcat is not None
    params = builder.AddSystem(LiveParameters(
        session.meshcat, sliders=[LiveSlider("rate", 0.0, 2.0, 0.0)],
        pilot=None, period=PERIOD))
    rec = SignalRecorder(builder)
    rec.add("gain", params.GetOutputPort("values"), {"rate": 0},
            period=PERIOD)

    def on_chunk(t):  # the user, half a second in
        panel(session.meshcat).SetSliderValue("rate", 1.5)

    return BuiltRun(builder.Build(), rec, collect=params.collect,
                    on_chunk=on_chunk)


def test_live_run_logs_the_change_in_the_run_folder(meshcat, tmp_path):
    toy = Scenario("live-toy", "", LiveToyConfig, _live_toy_build,
                   lambda config, log: {})
    result = run_scenario(toy, out=tmp_path, live=True, meshcat=meshcat,
                          quiet=True, replay=False, plots=False)
    assert result.metrics["wall_time"]["value"] >= 0.9  # paced
    log = load_log(tmp_path)
    assert list(log["live/names"]) == ["rate"]
    assert log["live/value"].tolist() == [1.5]
    t_change = log["live/t"][0]
    assert 0.5 - 1e-9 <= t_change <= 0.5 + PERIOD + 1e-9
    rate = log["gain/rate"]
    assert np.all(rate[log["gain/t"] < t_change] == 0.0)
    # A sample logged at t_change itself was published before the update.
    assert np.all(rate[log["gain/t"] > t_change] == 1.5)


def test_live_tracking_run_logs_a_gain_change(meshcat, tmp_path):
    import dataclasses

    from uavlab.scenarios.tracking import SCENARIO

    @live_capable
    def build(config, session):
        built = SCENARIO.build(config, session)
        names = [s.get_name() for s in built.diagram.GetSystems()]
        assert "live_parameters" in names  # the ground station is wired

        def on_chunk(t):  # the user raises the altitude offset at 0.5 s
            panel(session.meshcat).SetSliderValue(
                "reference offset z [m]", 0.3)

        built.on_chunk = on_chunk
        return built

    scenario = dataclasses.replace(SCENARIO, build=build)
    result = run_scenario(scenario, out=tmp_path, duration=1.0, live=True,
                          meshcat=meshcat, quiet=True, replay=False,
                          plots=False)
    assert result.diverged is None
    log = load_log(tmp_path)
    names = [str(log["live/names"][i]) for i in log["live/parameter_index"]]
    assert names == ["reference offset z [m]"]
    t_change = log["live/t"][0]
    ref_z = log["reference/position"][:, 2]
    after = log["reference/t"] > t_change
    np.testing.assert_allclose(ref_z[after], ref_z[0] + 0.3)
    assert np.all(ref_z[log["reference/t"] < t_change] == ref_z[0])
    # The command reacts within one control period: climb demanded.
    tc = log["command/t"]
    assert np.all(log["command/zdot_d"][tc > t_change + PERIOD] > 0.1)


# ------------------------------------------------ the ground station page

def _http(page, path, data=None):
    """`path` of the station `page` as its page asks (the run's token,
    a JSON body)."""
    import json
    import urllib.request

    from uavlab.station_http import TOKEN_HEADER

    request = urllib.request.Request(
        page.origin + path,
        data=None if data is None else json.dumps(data).encode(),
        headers={"Content-Type": "application/json",
                 TOKEN_HEADER: page.token})
    try:
        with urllib.request.urlopen(request, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def test_meshcat_messages_reach_no_live_control(meshcat):
    """The live Meshcat's controls are its panel's: a slider, button or
    gamepad message on Meshcat's own websocket (which any page in the
    browser can open) changes nothing the live systems read."""
    diagram, params, _ = _toy_diagram(meshcat)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.05)
    for message in (
            {"type": "slider", "name": "kp", "value": 3.0},
            {"type": "slider", "name": PILOT_NAMES[2], "value": 0.5},
            {"type": "button", "name": "Jump"},
            {"type": "button", "name": MANUAL_BUTTON},
            {"type": "gamepad", "name": "", "gamepad": {
                "index": 0, "button_values": [0.0],
                "axes": [0.0, -1.0, 0.5, 0.5]}}):
        meshcat._InjectWebsocketMessage(msgpack.packb(message))
    simulator.AdvanceTo(0.2)
    assert params.changes(simulator.get_context()) == ()
    assert panel(meshcat).GetSliderValue("kp") == 1.0
    assert panel(meshcat).GetButtonClicks("Jump") == 0
    assert panel(meshcat).GetGamepad().index is None
    click(meshcat, "Jump")  # the page's click (through the relay) does
    simulator.AdvanceTo(0.25)
    assert panel(meshcat).GetSliderValue("kp") == pytest.approx(4.0)


def test_ground_station_page_changes_reach_the_panel_and_the_log(meshcat):
    """The page's POSTs go through the relay to the panel's controls the
    live systems poll; /api/data serves the plots, values and clock;
    plotly.min.js comes from the wheel."""
    import json

    from uavlab import ground_station as gs

    builder = DiagramBuilder()
    drone = builder.AddSystem(ArDrone(initial_state=[0, 0, 1.0] + [0] * 9))
    ref = builder.AddSystem(ReferenceSource(Hold((0.5, 0.0, 1.0))))
    station = add_tracking_ground_station(
        builder, meshcat, state_port=drone.GetOutputPort("state"),
        reference_port=ref.GetOutputPort("reference"),
        command_port=drone.GetInputPort("command"), gains=PDGains(),
        title="toy station", duration=1.0)
    page = station.station
    assert page is gs.station_of(meshcat)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.3)
    status, body = _http(page, "/")
    assert status == 200 and b"/plotly.min.js" in body
    status, body = _http(page, "/plotly.min.js")
    assert status == 200 and len(body) > 1_000_000  # from the wheel
    spec = json.loads(_http(page, "/api/spec")[1])
    assert spec["title"] == "toy station"
    controls = {c["name"]: c for c in spec["controls"]}
    assert controls["k_px"]["unit"] == "1/s^2"
    assert controls["reference offset z [m]"]["unit"] == "m"
    assert controls["control law"]["choices"][1] == "set-point PD (5.13)"
    assert controls[PILOT_NAMES[0]]["group"] == "manual piloting"
    plots = {p["key"]: p for p in spec["plots"]}
    assert set(plots) == {"position", "tracking_error", "attitude",
                          "commands"}  # no estimator: no estimator error
    assert [r["ylabel"] for r in plots["position"]["rows"]] == [
        "x [m]", "y [m]", "z [m]"]
    data = json.loads(_http(page, "/api/data?since=0")[1])
    assert len(data["plots"]["position"]) >= 5
    t, values = data["plots"]["position"][-1]
    assert values[1] == pytest.approx(0.5)  # x reference
    assert data["t"] == pytest.approx(0.3, abs=0.051)
    assert data["status"]["flight"] == "flying"
    # The page's changes, applied in the simulation thread.
    assert _http(page, "/api/set", {"name": "k_px", "value": 3.0})[0] \
        == 200
    assert _http(page, "/api/set", {"name": "Land (L)"})[0] == 200
    assert _http(page, "/api/set", {"name": "nothing", "value": 1})[0] \
        == 400
    assert _http(page, "/api/set", {"name": "k_px", "value": "x"})[0] \
        == 400
    simulator.AdvanceTo(0.45)
    assert panel(meshcat).GetSliderValue("k_px") == pytest.approx(3.0)
    log = station.collect(simulator.get_context())
    names = [str(log["live/names"][i]) for i in log["live/parameter_index"]]
    assert names[:1] == ["k_px"] and "Land (L)" in names
    data = json.loads(_http(page, f"/api/data?since={data['seq']}")[1])
    assert data["values"]["k_px"] == pytest.approx(3.0)
    assert data["status"]["flight"] == "landed"
    assert all(row[0] > t for row in data["plots"]["position"])  # new only


def test_map_probe_sends_geodetic_tracks(meshcat):
    from pydrake.systems.primitives import ConstantVectorSource

    from uavlab import ground_station as gs
    from uavlab.geo import GeoOrigin

    page = gs.open_station(meshcat, "map toy")
    origin = GeoOrigin()
    page.add_map(origin, [gs.MapTrack("true", "true"),
                          gs.MapTrack("gps", "measured", mode="markers")])
    builder = DiagramBuilder()
    probe = builder.AddSystem(gs.MapProbe(page, sizes={"gps": 4}))
    east = builder.AddSystem(ConstantVectorSource([100.0, 0.0, 1.0]))
    lost = builder.AddSystem(ConstantVectorSource([0.0, 100.0, 1.0, 0.0]))
    builder.Connect(east.get_output_port(), gs.map_port(probe, "true"))
    builder.Connect(lost.get_output_port(), gs.map_port(probe, "gps"))
    Simulator(builder.Build()).AdvanceTo(0.5)
    data = page.data(0)
    assert data["map"]["gps"] == []  # invalid fixes are not drawn
    _, lat, lon = data["map"]["true"][-1]
    assert lat == pytest.approx(origin.latitude, abs=1e-5)
    assert lon > origin.longitude  # 100 m east
    assert page.spec()["map"]["tracks"][1]["color"] == "#d62728"


def test_live_refused_with_one_line_where_not_wired(tmp_path, capsys):
    from uavlab.discovery import get_scenario
    from uavlab.runner import main

    collision_free = get_scenario("collision-free")
    with pytest.raises(ConfigError, match="--live"):
        run_scenario(collision_free, out=tmp_path / "a", live=True)
    assert not (tmp_path / "a").exists()
    assert main(collision_free, ["--live", "--out", str(tmp_path / "b")]) \
        == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uavlab: error: ")
    assert "--live" in err[0]
    assert "collision-free has no live ground station" in err[0]
    assert "haptic-teleop" in err[0] and "tracking" in err[0]


def test_replay_frames_the_path_enlarges_a_tiny_drone_opens_timeline(
        tmp_path):
    from uavlab.replay import Replay, framing_camera, visible_scale

    eye, target = framing_camera([-1.5, -1, 1], [1.5, 1, 1])
    np.testing.assert_allclose(target, [0, 0, 1])
    assert 2.0 < np.linalg.norm(eye - target) < 6.0 and eye[2] > 1.0
    assert visible_scale(3.0, 0.18) == 1.0  # the lemniscate: as is
    assert visible_scale(400.0, 0.25) == pytest.approx(20.0)
    rep = Replay()
    t = np.linspace(0, 10, 50)
    path = np.column_stack([40 * np.cos(t), 40 * np.sin(t), 0 * t + 3])
    rep.add_trajectory_line("path", path)
    rep.add_drone("drone", t, path, 0 * path, arm_length=0.25)
    html = rep.save(tmp_path / "replay.html").read_text()
    assert rep.drone_scale == pytest.approx(80 / 40 / 0.5, rel=0.01)
    assert "viewer.gui.open()" in html and "drone drawn x" in html
    lower, upper = rep.bounding_box()
    assert upper[0] - lower[0] == pytest.approx(80.0, rel=0.01)


# ------------------------------------------- the page's gamepad (no browser)

def test_page_gamepad_reaches_the_pilot_and_the_live_log(meshcat):
    """A gamepad state POSTed by the page (what its Gamepad API poll
    sends) is handed to the panel by the relay, flies the pilot's command
    (manual taken over) and is in ``live/*``; a release gives the sticks
    back."""
    from uavlab import ground_station as gs

    builder = DiagramBuilder()
    drone = builder.AddSystem(ArDrone(initial_state=[0, 0, 1.0] + [0] * 9))
    ref = builder.AddSystem(ReferenceSource(Hold((0.0, 0.0, 1.0))))
    station = add_tracking_ground_station(
        builder, meshcat, state_port=drone.GetOutputPort("state"),
        reference_port=ref.GetOutputPort("reference"),
        command_port=drone.GetInputPort("command"), gains=PDGains(),
        title="gamepad toy", duration=1.0)
    page = station.station
    gamepad(meshcat, [])  # no pad left over from an earlier test
    assert page.spec()["gamepad"].startswith("mode 2")
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.1)
    url = "/api/gamepad"
    assert _http(page, url, {"index": 0, "axes": [0, 0, 0],
                             "buttons": []})[0] == 200  # < 4 axes: no stick
    assert _http(page, url, {"index": 0, "axes": ["x"]})[0] == 400
    assert _http(page, url, {"index": 0, "axes": [float("nan")]})[0] \
        == 400
    # left stick 80 % up: climb at 0.8 of the limit
    assert _http(page, url, {"index": 0, "axes": [0.0, -0.8, 0.0, 0.0],
                             "buttons": [0.0] * 17})[0] == 200
    simulator.AdvanceTo(0.3)
    assert page.gamepad_messages == 1  # the newest of the two POSTs only
    pad = panel(meshcat).GetGamepad()
    assert pad.index == 0 and list(pad.axes)[1] == pytest.approx(-0.8)
    log = station.collect(simulator.get_context())
    rows = [(str(log["live/names"][i]), t, v) for i, t, v in zip(
        log["live/parameter_index"], log["live/t"], log["live/value"])]
    climb = [(t, v) for n, t, v in rows if n == "pilot climb rate [m/s]"]
    manual = [(t, v) for n, t, v in rows if n == "manual"]
    assert manual and manual[-1][1] == 1.0 and 0.1 <= manual[0][0] <= 0.2
    assert climb[-1][1] == pytest.approx(0.8 * PilotParams().max_climb_rate)
    command = station.command_port.Eval(
        station.switch.GetMyContextFromRoot(simulator.get_context()))
    assert command[2] == pytest.approx(0.56)
    # The pad is unplugged: no gamepad, the sliders fly.
    assert _http(page, url, {"index": None})[0] == 200
    simulator.AdvanceTo(0.4)
    assert panel(meshcat).GetGamepad().index is None  # no gamepad
    log = station.collect(simulator.get_context())
    names = [str(log["live/names"][i]) for i in log["live/parameter_index"]]
    # the climb rate back to its slider's 0 after the release
    assert names[-1] == "pilot climb rate [m/s]"
    assert log["live/value"][-1] == 0.0 and log["live/t"][-1] > 0.3


def test_page_gamepad_moves_the_haptic_hand_point(meshcat):
    """haptic-teleop's handle reads the page's gamepad too; a run that
    reads none refuses it."""
    from uavlab.systems.operators.meshcat_handle import (
        MeshcatHandle,
        MeshcatHandleParams,
    )
    from uavlab import ground_station as gs

    page = gs.open_station(meshcat, "no gamepad")
    status, body = _http(page, "/api/gamepad", {"index": 0,
                                                "axes": [0, 0, 0, 1]})
    assert status == 400 and b"reads no gamepad" in body
    page = gs.open_station(meshcat, "handle toy")
    page.accept_gamepad("right stick: hand point")
    gamepad(meshcat, [])
    builder = DiagramBuilder()
    params = MeshcatHandleParams()
    handle = builder.AddSystem(MeshcatHandle(meshcat, params))
    still = builder.AddSystem(ConstantVectorSource([0.0] * 6))
    builder.Connect(still.get_output_port(),
                    handle.GetInputPort("handle_state"))
    gs.add_relay(builder, meshcat, page)
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.1)
    # right stick fully up: the hand point reaches forward
    assert _http(page, "/api/gamepad", {
        "index": 0, "axes": [0.0, 0.0, 0.0, -1.0]})[0] == 200
    simulator.AdvanceTo(0.3)
    point = handle.GetOutputPort("hand_point").Eval(
        handle.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(point, [params.reach, 0.0, 0.0], atol=1e-12)
    gamepad(meshcat, [])


# ------------------------------------------------ gps-fusion's station

def test_gps_ground_station_tunes_lands_and_maps(meshcat):
    """gps-fusion --live without a browser: the page's controls are the
    sliding mode's, a gain change reaches the flying controller, Land
    grounds the flown reference, the map gets every track in degrees."""
    import json

    from uavlab.scenarios import gps_fusion
    from uavlab.config import load_config
    from uavlab.geo import GeoOrigin
    from uavlab.scenario import Session

    config = load_config(gps_fusion.GpsFusionConfig, None, ["duration=2"])
    built = gps_fusion.build(config, Session(live=True, meshcat=meshcat))
    h = built.handles
    assert isinstance(h.controller, TunableSlidingMode)  # flying
    from uavlab import ground_station as gs

    page = gs.station_of(meshcat)
    spec = page.spec()
    controls = {c["name"]: c for c in spec["controls"]}
    assert controls["k1 (x, y) [1/s]"]["unit"] == "1/s"
    assert controls["k1 (x, y) [1/s]"]["value"] == pytest.approx(2.0)
    assert list(controls["control law"]["choices"]) == ["twisting",
                                                        "super_twisting"]
    assert {"Take off (T)", "Land (L)"} <= set(controls)
    assert not spec["gamepad"]  # no manual piloting outdoors
    assert {p["key"] for p in spec["plots"]} == {
        "position", "estimator_error", "tracking_error", "attitude",
        "commands"}
    assert [t["name"] for t in spec["map"]["tracks"]] == [
        "reference", "true", "GPS fixes", "EKF", "bias EKF", "PF",
        "bias PF"]
    simulator = Simulator(built.diagram)
    simulator.AdvanceTo(0.5)
    assert _http(page, "/api/set", {"name": "k1 (x, y) [1/s]",
                                    "value": 3.0})[0] == 200
    assert _http(page, "/api/set", {"name": "Land (L)"})[0] == 200
    simulator.AdvanceTo(1.0)
    context = h.controller.GetMyContextFromRoot(simulator.get_context())
    assert h.controller.params.twisting.k1[:2] == (3.0, 3.0)
    flown = built.handles.controller.GetInputPort("reference").Eval(context)
    assert flown[2] == 0.0  # landed: the reference on the ground
    log = built.collect(simulator.get_context())
    names = [str(log["live/names"][i]) for i in log["live/parameter_index"]]
    assert "k1 (x, y) [1/s]" in names and "Land (L)" in names
    data = json.loads(_http(page, "/api/data?since=0")[1])
    origin = GeoOrigin()
    for name in ("true", "GPS fixes", "EKF", "PF"):
        rows = data["map"][name]
        assert len(rows) >= 3, name
        _, lat, lon = rows[-1]
        assert abs(lat - origin.latitude) < 1e-3, name
        assert abs(lon - origin.longitude) < 1e-3, name
    assert data["status"]["GPS"] in ("fix", "lost")
    assert data["status"]["control law"] == "twisting"


def test_fit_camera_sees_every_corner():
    lower, upper = np.array([-3.0, -2.0, 0.0]), np.array([2.7, 2.0, 2.5])
    eye, target = fit_camera(lower, upper, (-1.0, -0.8, 0.7))
    np.testing.assert_allclose(target, 0.5 * (lower + upper))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = np.tan(np.radians(VIEW_FOV_DEG) / 2)
    worst = 0.0
    for corner in np.array(np.meshgrid(*zip(lower, upper))).T.reshape(-1, 3):
        c = corner - eye
        depth = c @ forward
        assert depth > 0
        worst = max(worst, abs(c @ up) / (depth * tan_v),
                    abs(c @ right) / (depth * tan_v * VIEW_ASPECT))
    assert 0.8 < worst <= 1.0  # inside, and not needlessly far


def test_haptic_live_flies_from_the_page_keys_not_meshcats(meshcat):
    """haptic-teleop in live mode with the live Meshcat: the handle keys
    clicked on the page push the drone toward the wall; the same clicks
    sent as Meshcat's own button messages reach nothing."""
    import uavlab.scenarios.haptic_teleop as haptic
    from uavlab import ground_station as gs
    from uavlab.config import load_config
    from uavlab.scenario import Session

    config = load_config(haptic.HapticTeleopConfig, None,
                         ["wall.face_x=1.5"])
    built = haptic.build(config, Session(live=True, meshcat=meshcat))
    page = gs.station_of(meshcat)
    simulator = Simulator(built.diagram)
    built.initialize(simulator.get_context())
    simulator.Initialize()
    for _ in range(4):  # a foreign page's clicks: nothing
        meshcat._InjectWebsocketMessage(msgpack.packb(
            {"type": "button", "name": "handle forward (W)"}))
    from uavlab.systems.operators.meshcat_handle import MeshcatHandle

    handle, = [s for s in built.diagram.GetSystems()
               if isinstance(s, MeshcatHandle)]

    def hand_point():
        return handle.GetOutputPort("hand_point").Eval(
            handle.GetMyContextFromRoot(simulator.get_context()))

    simulator.AdvanceTo(1.0)
    assert list(hand_point()) == [0.0, 0.0, 0.0]  # hands off
    for _ in range(4):  # the page's: four presses of W
        assert _http(page, "/api/set", {"name": "handle forward (W)"})[0] \
            == 200
    simulator.AdvanceTo(4.0)
    assert hand_point()[0] == pytest.approx(
        4 * handle.params.step)  # 4 steps forward
    x = built.recorder.collect(simulator.get_context())["truth/position"]
    assert x[:, 0].max() > 0.3  # flown forward, toward the wall
