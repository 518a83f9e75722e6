"""The ground station page of ``--live`` (ch. 2.1.2, 2.2.2, Figs. 2-3 to 2-5).

One page, served by a small HTTP server the live run starts on 127.0.0.1
(its URL printed as ``uavlab: ground station at
http://127.0.0.1:PORT/?token=...``, the run's token in it: only the user
who has the URL drives the run, `uavlab.station_http`),
holds what the thesis's Qt ground station held in three tabs, side by side:

- the Meshcat 3-D view (an iframe of ``meshcat.web_url()``);
- live plots drawn by Plotly (its ``plotly.min.js`` comes from the
  ``plotly`` wheel and is served by this server: nothing is fetched from
  the internet) with axes, units, legends and signal names: position and
  reference, attitude, commands, tracking and estimator errors (Fig. 2-4);
- the tuning panel (Fig. 2-3): the running controller's gains and
  references as sliders with their units, selectors (control law, flight),
  command buttons (take-off, landing, law switch) and manual piloting, all
  on the page (no hidden panel), each with its keyboard key (pressed with
  the page, not the 3-D view, focused);
- a map panel (Fig. 2-5) with the true, measured and estimated tracks on
  geodetic axes (latitude/longitude, `uavlab.geo`), when the run has a GPS;
- the run's simulated clock and its real-time factor.

Inputs come from this page only. The live systems (`uavlab.live`,
`uavlab.systems.operators.meshcat_handle`) read their sliders, buttons and
gamepad from their Meshcat's `ControlPanel`
(`uavlab.systems.operators.control_panel`: every Meshcat a live system is given
gets one, whoever made it), not from Meshcat: Drake's Meshcat server
takes a websocket from any page in the user's browser (it checks no
token, ``Host`` or ``Origin``), and its slider, button and gamepad
messages reach no control (none is made in Meshcat). Meshcat is the 3-D
view only.

Threads: the panel, like Drake's `Meshcat`, is used from the simulation
thread only; the HTTP thread never touches either. The page POSTs a
change to ``/api/set``; the server puts it in a lock-protected inbox;
`StationRelay`, a LeafSystem with a periodic publish event in the
simulation, drains the inbox and applies each change to the panel's
slider or button the live systems poll, so every change is logged the
same way (``live/*``). The relay also copies the controls' current
values, the status inputs and the clock to the server; `StationProbe`
systems sample the plotted signals. The page polls ``/api/data?since=N``
(JSON) four times a second.

A gamepad plugged into the pilot's computer is read by the page itself
(the browser's Gamepad API, ``navigator.getGamepads()`` polled by the
page's script): when the run reads one
(`GroundStationServer.accept_gamepad`, e.g. tracking's manual piloting
and haptic-teleop's handle), the page POSTs each new stick/button state to
``/api/gamepad`` and the relay hands it to the panel, whose
``GetGamepad`` the live systems poll; its changes are logged like the
keys'.

Endpoints: ``/?token=...`` (the page), ``/plotly.min.js`` (the only one
served without the token), ``/api/spec`` (controls, plots, map: what the
page draws), ``/api/data?since=N`` (new samples, control values, status,
clock), ``POST /api/set`` (``{"name": ..., "value": ...}``: a slider's
number, clamped to its range; a selector's choice index; no value for a
button: one click), ``POST /api/gamepad`` (``{"index": 0..15, "axes":
[...], "buttons": [...]}``, at most 64 numbers each, axes clamped to
[-1, 1] and button values to [0, 1]; ``"index": null``: the gamepad is
gone). Each API call carries the token (header ``X-Uavlab-Token``), a
``Host`` naming this server and no foreign ``Origin``; a POST a JSON body
of at most 64 KiB. Anything else is refused (403, or 400/411/413 with a
one-line reason) before it reaches the run: the simulation thread only
ever sees validated values (`uavlab.station_http`).

The live run's Meshcat (`live_meshcat`) listens on 127.0.0.1 too. Its
websocket still serves the 3-D scene to any page that opens it (another
page could watch the flight: README, "--live"); nothing sent on it
reaches the run.
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Sequence
from urllib.parse import parse_qs, urlparse

import numpy as np
from pydrake.systems.framework import LeafSystem

from uavlab import station_http as http
from uavlab.config import ConfigError
from uavlab.scenario import live_capable  # noqa: F401 - re-exported
from uavlab.systems.operators.control_panel import attach_panel, inputs_of

# ------------------------------------------------------------------ specs


@dataclass
class Trace:
    """One plotted signal: ``scale * sum(coef * v[index])`` of the probe's
    input vector `v` (`terms` an index or ``((index, coef), ...)``)."""

    name: str
    terms: object
    scale: float = 1.0
    dash: str = "solid"  # solid | dash | dot
    color: str = ""
    offset: float = 0.0  # added after scaling (a constant line: terms ())

    def value(self, v) -> float:
        if isinstance(self.terms, int):
            return self.scale * float(v[self.terms]) + self.offset
        return (self.scale * float(sum(c * v[i] for i, c in self.terms))
                + self.offset)


@dataclass
class PlotRow:
    """One axis of a plot: its y label (signal and unit) and its traces.
    `min_span`: the smallest y range drawn, so a flat signal is not
    magnified into noise (0: autoscale)."""

    ylabel: str
    traces: list
    min_span: float = 0.0


@dataclass
class PlotSpec:
    key: str
    title: str
    rows: list
    window: float = 20.0  # seconds shown
    note: str = ""  # shown under the plot (what it reproduces, caveats)


@dataclass
class ControlSpec:
    """A control on the page; `input_name` the `ControlPanel` slider or
    button it drives (a selector's label)."""

    name: str
    kind: str  # slider | selector | button
    input_name: str = ""
    group: str = ""
    min: float = 0.0
    max: float = 1.0
    step: float = 0.01
    value: float = 0.0
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    keys: tuple = ()  # (decrement, increment) for sliders, (key,) buttons

    def __post_init__(self):
        if not self.input_name:
            self.input_name = self.name


_TRACK_COLORS = {"true": "#1f1f1f", "measured": "#d62728",
                 "estimated": "#1f77b4", "reference": "#7f7f7f"}


@dataclass
class MapTrack:
    name: str
    kind: str  # true | measured | estimated | reference
    color: str = ""
    mode: str = "lines"  # lines | markers


# ---------------------------------------------------------- the server

# seconds a live run waits for its page before simulating (tests, demos)
WAIT_ENV = "UAVLAB_GROUND_STATION_WAIT"
MAX_WAIT = 86400.0
LOOPBACK = http.LOOPBACK  # (there: `uavlab.replay` does not import this)
GAMEPAD_INDICES = 16  # the browser's gamepad slots, index 0..15


def wait_seconds() -> float:
    """``$UAVLAB_GROUND_STATION_WAIT`` (0 when unset): seconds in
    [0, MAX_WAIT], else a one-line ConfigError naming it."""
    raw = os.environ.get(WAIT_ENV, "") or "0"
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= MAX_WAIT:  # nan and inf fail too
        raise ConfigError(WAIT_ENV, f"got {raw[:40]!r}; expected seconds "
                          f"in [0, {MAX_WAIT:g}]")
    return value


def live_meshcat():
    """Drake's Meshcat for a live run, listening on 127.0.0.1 only (its
    default is every interface, IPv4 and IPv6).

    Its URL names the same address ``localhost``: a site other than the
    page's (127.0.0.1), so the browser draws the 3-D view in a process of
    its own (a site is a host without its port) and its software WebGL
    does not starve the page's plots and controls."""
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(
        host=LOOPBACK, web_url_pattern="http://localhost:{port}"))
    attach_panel(meshcat)  # the live systems' inputs: the page's only
    return meshcat


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


class GroundStationServer:
    """The page's server and the thread-safe store between it and the
    simulation. Build-time calls (`add_*`, `begin`) and the relay's and
    probes' calls run in the simulation thread; the HTTP handlers in the
    server's threads; every shared field is guarded by one lock."""

    def __init__(self, meshcat=None, *, port: int = 0,
                 announce: bool = True):
        self._lock = threading.Lock()
        self._page_seen = threading.Event()
        self._meshcat_url = meshcat.web_url() if meshcat is not None else ""
        self.begin("uavlab")
        self.token = http.new_token()
        self._httpd = _QuietServer((LOOPBACK, port), _handler(self))
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        name="ground-station", daemon=True)
        self._thread.start()
        self.port = self._httpd.server_address[1]
        # `origin` + "/api/...": the API; `url`: the page, token included
        self.origin = f"http://{LOOPBACK}:{self.port}"
        self.url = f"{self.origin}/?token={self.token}"
        if announce:
            print(f"uavlab: ground station at {self.url} (3-D view "
                  f"{self._meshcat_url})", flush=True)

    # -- build time
    def begin(self, title: str, *, duration: float | None = None,
              thesis: str = "") -> None:
        """Starts a new run's page (clears controls, plots, map)."""
        with self._lock:
            self.title, self.duration, self.thesis = title, duration, thesis
            self.controls: list[ControlSpec] = []
            self.plots: dict[str, PlotSpec] = {}
            self.map_tracks: list[MapTrack] = []
            self.map_origin = None
            self.notes: list[str] = []
            self._samples: dict[str, deque] = {}
            self._map_samples: dict[str, deque] = {}
            self._seq = 0
            self._inbox: list = []
            self.gamepad_doc = ""  # what the run's gamepad does ("": none)
            self._gamepad = None  # the newest state not yet handed over
            self.gamepad_messages = 0  # states handed to the run
            self._values: dict[str, float] = {}
            self._status: dict[str, str] = {}
            self._clock = deque(maxlen=200)  # (sim t, wall t)
            self.generation = getattr(self, "generation", 0) + 1
            self.finished = False
            self._page_seen.clear()

    def add_control(self, control: ControlSpec) -> ControlSpec:
        with self._lock:
            if any(c.name == control.name for c in self.controls):
                raise ConfigError(f"live.{control.name}",
                                  "a control of that name is already on "
                                  "the page")
            self.controls.append(control)
            self._values[control.name] = float(control.value)
        return control

    def add_plot(self, plot: PlotSpec) -> PlotSpec:
        with self._lock:
            if plot.key in self.plots:
                raise ConfigError(f"live.plot.{plot.key}", "already added")
            self.plots[plot.key] = plot
            self._samples[plot.key] = deque()
        return plot

    def add_map(self, origin, tracks: Sequence[MapTrack]) -> None:
        with self._lock:
            self.map_origin = origin
            self.map_tracks = list(tracks)
            for track in self.map_tracks:
                track.color = track.color or _TRACK_COLORS.get(track.kind,
                                                               "#444")
                self._map_samples[track.name] = deque(maxlen=20000)

    def add_note(self, text: str) -> None:
        with self._lock:
            self.notes.append(text)

    def accept_gamepad(self, doc: str) -> None:
        """The run reads a gamepad (`doc`: what its sticks do): the page
        then polls the browser's gamepad and sends it here."""
        with self._lock:
            self.gamepad_doc = str(doc)

    # -- the simulation's side
    def record(self, key: str, t: float, values) -> None:
        """One sample of a plot (values: one per trace, row by row)."""
        with self._lock:
            self._seq += 1
            samples = self._samples[key]
            samples.append((self._seq, float(t),
                            [_finite(v) for v in values]))
            window = self.plots[key].window
            while samples and samples[0][1] < t - window - 1.0:
                samples.popleft()

    def record_map(self, name: str, t: float, lat_lon) -> None:
        with self._lock:
            self._seq += 1
            lat, lon = lat_lon
            self._map_samples[name].append(
                (self._seq, float(t), _finite(lat), _finite(lon)))

    def tick(self, t: float, values: dict, status: dict) -> None:
        """The relay's report: sim time, control values, status text."""
        with self._lock:
            self._clock.append((float(t), time.monotonic()))
            self._values.update(values)
            self._status.update(status)
            if self.duration is not None and t >= self.duration - 1e-6:
                self.finished = True

    def drain(self) -> list:
        """The page's changes since the last call: ``[(control, value)]``."""
        with self._lock:
            inbox, self._inbox = self._inbox, []
        return inbox

    def drain_gamepad(self):
        """The page's newest gamepad state since the last call, or None:
        ``{"index": int | None, "axes": [...], "button_values": [...]}``."""
        with self._lock:
            pad, self._gamepad = self._gamepad, None
            if pad is not None:
                self.gamepad_messages += 1
        return pad

    def finish(self) -> None:
        with self._lock:
            self.finished = True

    # -- the page's side
    def post(self, body) -> str | None:
        """Queues a change from the page, ``{"name": ..., "value": ...}``
        (a slider's finite number, clamped to its range; a selector's
        choice index; no value for a button); an error text or None."""
        try:
            body = http.fields(body, ("name", "value"),
                               '{"name": ..., "value": ...}')
            name = http.text(body.get("name"), "name")
            value = body.get("value")
            with self._lock:
                control = next((c for c in self.controls
                                if c.name == name), None)
                if control is None:
                    return f"no control named {name!r}"
                if control.kind == "button":
                    if value is not None:
                        return f"{name}: a button takes no value"
                elif control.kind == "selector":
                    value = float(http.integer(
                        value, f"{name}: value", 0,
                        len(control.choices) - 1))
                else:
                    value = min(control.max, max(control.min, http.number(
                        value, f"{name}: value")))
                self._inbox.append((control, value))
        except http.Refused as e:
            return e.reason
        return None

    def post_gamepad(self, body) -> str | None:
        """Queues the page's gamepad state (only the newest one counts):
        ``{"index": 0..15, "axes": [...], "buttons": [...]}`` or
        ``{"index": null}``; an error text or None."""
        try:
            body = http.fields(body, ("index", "axes", "buttons"),
                               '{"index": ..., "axes": [...]}')
            pad = {"index": None, "axes": [], "button_values": []}
            index = body.get("index")
            if index is None:
                if body.get("axes") or body.get("buttons"):
                    return "a gamepad without an index has no axes or buttons"
            else:
                pad["index"] = http.integer(index, "gamepad index", 0,
                                            GAMEPAD_INDICES - 1)
                pad["axes"] = http.numbers(body.get("axes", []),
                                           "gamepad axes", -1.0, 1.0)
                pad["button_values"] = http.numbers(
                    body.get("buttons", []), "gamepad buttons", 0.0, 1.0)
        except http.Refused as e:
            return e.reason
        with self._lock:
            if not self.gamepad_doc:
                return "this run reads no gamepad"
            self._gamepad = pad
        return None

    def spec(self) -> dict:
        with self._lock:
            return {
                "title": self.title, "thesis": self.thesis,
                "duration": self.duration, "meshcat_url": self._meshcat_url,
                "generation": self.generation,
                "controls": [asdict(c) for c in self.controls],
                "plots": [{"key": p.key, "title": p.title,
                           "window": p.window, "note": p.note,
                           "rows": [{"ylabel": r.ylabel,
                                     "min_span": r.min_span,
                                     "traces": [{"name": tr.name,
                                                 "dash": tr.dash,
                                                 "color": tr.color}
                                                for tr in r.traces]}
                                    for r in p.rows]}
                          for p in self.plots.values()],
                "map": None if self.map_origin is None else {
                    "origin": [self.map_origin.latitude,
                               self.map_origin.longitude],
                    "tracks": [asdict(t) for t in self.map_tracks]},
                "notes": list(self.notes),
                "gamepad": self.gamepad_doc,
            }

    def data(self, since: int = 0) -> dict:
        with self._lock:
            plots = {k: [[t, v] for s, t, v in d if s > since]
                     for k, d in self._samples.items()}
            tracks = {k: [[t, lat, lon] for s, t, lat, lon in d if s > since]
                      for k, d in self._map_samples.items()}
            clock = list(self._clock)
            out = {"seq": self._seq, "generation": self.generation,
                   "plots": plots, "map": tracks,
                   "values": dict(self._values),
                   "status": dict(self._status),
                   "finished": self.finished}
        t, rtf = None, None
        if clock:
            t = clock[-1][0]
            # real-time factor over the last ~2 s of wall time
            newest = clock[-1]
            old = next((c for c in clock if newest[1] - c[1] <= 2.0),
                       clock[0])
            if newest[1] - old[1] > 0.2:
                rtf = (newest[0] - old[0]) / (newest[1] - old[1])
        out["t"], out["realtime_factor"] = t, rtf
        return out

    def wait_for_page(self, timeout: float | None = None) -> bool:
        """Blocks until a page polls this run's data, up to `timeout` s
        (default: ``$UAVLAB_GROUND_STATION_WAIT``, 0 when unset: no wait).
        Call it before the simulation starts (`BuiltRun.initialize`), so
        that real-time pacing starts after the wait."""
        if timeout is None:
            try:
                timeout = float(os.environ.get(WAIT_ENV, "0") or 0)
            except ValueError:
                timeout = math.nan
            if not 0.0 <= timeout <= MAX_WAIT:
                raise ConfigError(WAIT_ENV, "must be a number of seconds "
                                  f"in [0, {MAX_WAIT:g}]")
        if not timeout > 0:
            return self._page_seen.is_set()
        print(f"uavlab: waiting up to {timeout:g} s for the ground station "
              "page", flush=True)
        return self._page_seen.wait(timeout)

    def close(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()


def plotly_js() -> str:
    """plotly.min.js from the installed ``plotly`` wheel (no network)."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def page_html() -> str:
    return resources.files("uavlab").joinpath(
        "ground_station.html").read_text(encoding="utf-8")


class _QuietServer(ThreadingHTTPServer):
    """A connection that fails (reset, timeout) is dropped without a
    traceback on the run's stderr; each is closed lingering."""

    def handle_error(self, request, client_address):
        pass

    def shutdown_request(self, request):
        """A lingering close (as Apache's): after the answer, what the
        client still sends (an unread refused body) is read and dropped
        until it closes (<= 1 MiB, <= 1 s of silence), so that closing
        does not reset the connection before the client has read the
        answer."""
        try:
            request.shutdown(socket.SHUT_WR)
            request.settimeout(1.0)
            left = 1 << 20
            while left > 0 and (chunk := request.recv(65536)):
                left -= len(chunk)
        except OSError:
            pass
        self.close_request(request)


_PAGE_HEADERS = (("X-Content-Type-Options", "nosniff"),
                 ("Referrer-Policy", "no-referrer"),  # the token stays
                 ("X-Frame-Options", "DENY"),  # no other site frames it
                 ("Content-Security-Policy", "frame-ancestors 'none'"))


def _handler(server: GroundStationServer):
    cache = {}

    class Handler(BaseHTTPRequestHandler):
        timeout = 10.0  # s a client may take to send its request

        def log_message(self, *args):  # quiet
            pass

        def _send(self, body, content_type, status=200):
            if isinstance(body, str):
                body = body.encode("utf-8")
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            for name, value in _PAGE_HEADERS:
                self.send_header(name, value)
            self.end_headers()
            self.wfile.write(body)

        def _json(self, data, status=200):
            self._send(json.dumps(data), "application/json", status)

        def _answer(self, route):
            """Runs `route` (after the Host/Origin check); a refusal or
            any error is a short 4xx, never a traceback."""
            try:
                http.check_peer(self.headers, server.port)
                route(urlparse(self.path))
            except http.Refused as e:
                self._json({"error": e.reason}, e.status)
            except Exception:  # noqa: BLE001 - nothing reaches the run
                self._json({"error": "bad request"}, 400)

        def do_GET(self):
            self._answer(self._get)

        def do_POST(self):
            self._answer(self._post)

        def _get(self, url):
            if url.path == "/plotly.min.js":  # public code, no token
                if "plotly" not in cache:
                    cache["plotly"] = plotly_js().encode("utf-8")
                self._send(cache["plotly"], "application/javascript")
                return
            if url.path == "/favicon.ico":  # what a browser asks first
                self._send("not found", "text/plain", 404)
                return
            http.check_token(self.headers, url.query, server.token)
            if url.path in ("/", "/index.html"):
                self._send(page_html(), "text/html; charset=utf-8")
            elif url.path == "/api/spec":
                self._json(server.spec())
            elif url.path == "/api/data":
                since = parse_qs(url.query, max_num_fields=20).get(
                    "since", ["0"])
                if len(since) != 1 or not re.fullmatch(r"[0-9]{1,16}",
                                                       since[0]):
                    raise http.Refused(400, "since must be a sample "
                                            "number (0 or more)")
                server._page_seen.set()
                self._json(server.data(int(since[0])))
            else:
                self._send("not found", "text/plain", 404)

        def _post(self, url):
            http.check_token(self.headers, url.query, server.token)
            if url.path == "/api/set":
                post = server.post
            elif url.path == "/api/gamepad":
                post = server.post_gamepad
            else:
                self._send("not found", "text/plain", 404)
                return
            error = post(http.read_json(self.headers, self.rfile))
            if error:
                self._json({"error": error}, 400)
            else:
                self._json({"ok": True})

    return Handler


# ---------------------------------------------------- one per Meshcat

_STATIONS: dict[int, GroundStationServer] = {}


def open_station(meshcat, title: str, *, duration: float | None = None,
                 thesis: str = "") -> GroundStationServer:
    """The ground station of `meshcat` (started on first use, then
    reused: one server per Meshcat, reset for each new run)."""
    key = id(meshcat)
    station = _STATIONS.get(key)
    if station is None:
        station = _STATIONS[key] = GroundStationServer(meshcat)
    station.begin(title, duration=duration, thesis=thesis)
    return station


def station_of(meshcat) -> GroundStationServer | None:
    return _STATIONS.get(id(meshcat))



# ------------------------------------------------------------ systems

class StationRelay(LeafSystem):
    """Applies the page's changes to the live Meshcat's `ControlPanel`
    (what the live systems read) and reports back, in the simulation
    thread, every `period`.

    Sliders and selectors: ``SetSliderValue``; buttons: ``Click`` (the
    live systems count it like any click); the page's newest gamepad
    state: ``SetGamepad``. Then every registered control's current value,
    each status input (``status_<name>``, shown with its `status`
    formatter) and the clock go to the server.

    .. pydrake_system::
        name: StationRelay
        input_ports:
        - status_<name> (one per status entry)
    """

    def __init__(self, meshcat, station: GroundStationServer, *,
                 period: float = 0.05, status: dict | None = None):
        super().__init__()
        self._panel = inputs_of(meshcat)  # what the live systems read
        self._station = station
        self._status = {}
        for name, (size, formatter) in (status or {}).items():
            port = self.DeclareVectorInputPort(f"status_{name}", size)
            self._status[name] = (port, formatter)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context):
        panel, station = self._panel, self._station
        pad = station.drain_gamepad()
        if pad is not None:
            panel.SetGamepad(pad.get("index"), pad.get("axes", ()),
                             pad.get("button_values", ()))
        for control, value in station.drain():
            if control.kind == "button":
                panel.Click(control.input_name)
            else:
                panel.SetSliderValue(control.input_name, float(value))
        values = {}
        for control in station.controls:
            if control.kind == "button":
                values[control.name] = float(panel.GetButtonClicks(
                    control.input_name))
            else:
                values[control.name] = float(panel.GetSliderValue(
                    control.input_name))
        status = {name: formatter(port.Eval(context))
                  for name, (port, formatter) in self._status.items()}
        station.tick(context.get_time(), values, status)


class StationProbe(LeafSystem):
    """Samples a vector signal every `period` into one plot of the page.

    .. pydrake_system::
        name: StationProbe
        input_ports:
        - signal
    """

    def __init__(self, station: GroundStationServer, plot: PlotSpec,
                 size: int, period: float = 0.05):
        super().__init__()
        self._station = station
        self._key = plot.key
        self._traces = [tr for row in plot.rows for tr in row.traces]
        for tr in self._traces:
            idx = ([tr.terms] if isinstance(tr.terms, int)
                   else [i for i, _ in tr.terms])
            if any(not 0 <= i < size for i in idx):
                raise ConfigError(f"live.plot.{plot.key}.{tr.name}",
                                  f"index outside the signal's {size} "
                                  "entries")
        self._signal = self.DeclareVectorInputPort("signal", size)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context):
        v = self._signal.Eval(context)
        self._station.record(self._key, context.get_time(),
                             [tr.value(v) for tr in self._traces])


class MapProbe(LeafSystem):
    """Samples ENU positions (3 per track, in `station.map_tracks`'
    order) every `period` and sends them as latitude/longitude.

    .. pydrake_system::
        name: MapProbe
        input_ports:
        - <track name> (one per track: the ENU position in its first 3
          entries; a 4-vector's 4th entry is a validity flag, < 0.5 skips
          the sample; longer vectors, a 12-state or a 9-reference, are
          read for their first 3 only)
    """

    def __init__(self, station: GroundStationServer, *,
                 sizes: dict | None = None, period: float = 0.2):
        super().__init__()
        self._station = station
        self._ports = []
        for track in station.map_tracks:
            size = (sizes or {}).get(track.name, 3)
            self._ports.append((track.name, self.DeclareVectorInputPort(
                _port_name(track.name), size)))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context):
        from uavlab.geo import enu_to_geodetic

        origin = self._station.map_origin
        t = context.get_time()
        for name, port in self._ports:
            v = port.Eval(context)
            if len(v) == 4 and v[3] < 0.5:
                continue
            if not np.all(np.isfinite(v[:3])):
                continue
            lat, lon, _ = enu_to_geodetic(np.asarray(v[:3]).reshape(1, 3),
                                          origin)
            self._station.record_map(name, t, (float(np.ravel(lat)[0]),
                                               float(np.ravel(lon)[0])))


def _port_name(name: str) -> str:
    return re.sub(r"\W+", "_", name).strip("_") or "track"


def map_port(probe: MapProbe, name: str):
    return probe.GetInputPort(_port_name(name))


# ---------------------------------------------------- wiring helpers

def add_plot(builder, station: GroundStationServer, port, plot: PlotSpec,
             *, period: float = 0.05) -> StationProbe:
    """Registers `plot` and wires a probe sampling `port` into it."""
    station.add_plot(plot)
    probe = builder.AddSystem(StationProbe(station, plot, port.size(),
                                           period))
    probe.set_name(f"station_plot_{plot.key}")
    builder.Connect(port, probe.GetInputPort("signal"))
    return probe


def unit_of(name: str) -> str:
    """The unit in a control's name: ``"offset x [m]"`` -> ``"m"``."""
    m = re.search(r"\[([^\]]+)\]\s*$", name)
    return m.group(1) if m else ""


def add_relay(builder, meshcat, station: GroundStationServer, *,
              status: dict | None = None, period: float = 0.05
              ) -> StationRelay:
    """The relay, its status inputs given as ``{name: (port, formatter)}``
    (connected here)."""
    relay = builder.AddSystem(StationRelay(
        meshcat, station, period=period,
        status={n: (p.size(), f) for n, (p, f) in (status or {}).items()}))
    relay.set_name("station_relay")
    for name, (port, _) in (status or {}).items():
        builder.Connect(port, relay.GetInputPort(f"status_{name}"))
    return relay


@dataclass
class StationWiring:
    """What a scenario added to the page (handles, for tests)."""

    station: GroundStationServer
    relay: StationRelay
    probes: list = field(default_factory=list)
