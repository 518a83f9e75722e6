"""ControlPanel: Meshcat's slider, button and gamepad API, its values
changed only through its own methods (never by a websocket message)."""

import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat

from uavlab.systems.operators.control_panel import (
    ControlPanel,
    attach_panel,
    inputs_of,
)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def test_sliders_clamp_and_round_as_meshcat_does(meshcat):
    """Same values as Drake's Meshcat, bit for bit, on random sliders and
    settings (ranges not multiples of the step, values outside them)."""
    rng = np.random.default_rng(0)
    panel = ControlPanel()
    for k in range(200):
        lo = float(rng.uniform(-3, 1))
        hi = lo + float(rng.uniform(0.01, 4))
        step = float(rng.choice([1.0, 0.1, 0.01, 0.042, 0.3,
                                 rng.uniform(1e-3, 1)]))
        start = float(rng.uniform(lo - 1, hi + 1))
        name = f"s{k}"
        meshcat.DeleteSlider(name, strict=False)
        assert panel.AddSlider(name, lo, hi, step, start) == \
            meshcat.AddSlider(name, lo, hi, step, start)
        for v in rng.uniform(lo - 2, hi + 2, 5):
            assert panel.SetSliderValue(name, float(v)) == \
                meshcat.SetSliderValue(name, float(v))
            assert panel.GetSliderValue(name) == \
                meshcat.GetSliderValue(name)
        meshcat.DeleteSlider(name)


def test_buttons_gamepad_and_errors():
    panel = ControlPanel()
    panel.AddButton("Go", "KeyG")
    panel.Click("Go")
    panel.Click("Go")
    assert panel.GetButtonClicks("Go") == 2
    panel.AddButton("Go")  # re-added: its count restarts, as Meshcat's
    assert panel.GetButtonClicks("Go") == 0
    assert panel.GetGamepad().index is None
    panel.SetGamepad(1, [0.5, -1], [1])
    pad = panel.GetGamepad()
    assert (pad.index, pad.axes, pad.button_values) == (1, [0.5, -1.0],
                                                        [1.0])
    with pytest.raises(ValueError, match="no button 'x'"):
        panel.Click("x")
    with pytest.raises(ValueError, match="no slider 'x'"):
        panel.GetSliderValue("x")
    with pytest.raises(ValueError, match="'Go' already exists"):
        panel.AddSlider("Go", 0, 1, 0.1, 0)
    panel.DeleteButton("Go")
    panel.DeleteButton("Go", strict=False)
    with pytest.raises(ValueError):
        panel.DeleteSlider("nothing")


def test_inputs_of_a_meshcat_with_a_panel_ignore_its_websocket():
    plain = Meshcat()  # no panel yet: the live systems' call attaches one
    found = inputs_of(plain)
    assert isinstance(found, ControlPanel) and found is not plain
    assert inputs_of(plain) is found and attach_panel(plain) is found
    live = Meshcat()
    panel = attach_panel(live)
    assert inputs_of(live) is panel
    panel.AddSlider("k", 0.0, 5.0, 0.1, 1.0)
    panel.AddButton("Go")
    live.AddSlider("k", 0.0, 5.0, 0.1, 1.0)  # one in Meshcat, same name
    live._InjectWebsocketMessage(msgpack.packb(
        {"type": "slider", "name": "k", "value": 3.0}))
    live._InjectWebsocketMessage(msgpack.packb(
        {"type": "button", "name": "Go"}))
    live._InjectWebsocketMessage(msgpack.packb(
        {"type": "gamepad", "name": "", "gamepad": {
            "index": 0, "button_values": [], "axes": [1.0] * 4}}))
    assert live.GetSliderValue("k") == pytest.approx(3.0)  # Meshcat's moved
    assert panel.GetSliderValue("k") == 1.0  # the panel's did not
    assert panel.GetButtonClicks("Go") == 0
    assert panel.GetGamepad().index is None
