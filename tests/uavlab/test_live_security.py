"""A live station only its user can drive (issue 24, items 6 and 8).

- **a real ``--live`` run** (`test_live_run_refuses_other_pages`):
  ``python -m uavlab.scenarios.tracking --live`` as a subprocess; its page server
  and Meshcat listen on 127.0.0.1 only; a cross-site ``text/plain`` POST,
  a foreign ``Host``, requests without or with a wrong token, an
  out-of-range gamepad index, a ``true`` for a gain, a negative, missing,
  huge or chunked body length are each refused (403/400/411/413); a page
  of a foreign origin opens Meshcat's own websocket (accepted: Drake's
  server checks nothing) and sends Meshcat's slider, button and gamepad
  messages for every control; the flight's log (``live/*``) holds the one
  change made with the token and nothing from them;
- **the server alone** (no simulation): each refusal in detail, and
  Hypothesis fuzzing of bodies and headers with a fixed budget
  (``UAVLAB_FUZZ_EXAMPLES=N`` runs a longer one): whatever is sent, the
  answer is a short JSON 2xx/4xx and what reaches the simulation's side
  (`GroundStationServer.drain`, `drain_gamepad`) is a valid value only
  (finite, in range, a gamepad the relay can hand over).
"""

from __future__ import annotations

import json
import math
import os
import queue
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from uavlab import ground_station as gs
from uavlab.station_http import BODY_CAP, TOKEN_HEADER

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = int(os.environ.get("UAVLAB_FUZZ_EXAMPLES", "0")) or None


def raw(port: int, request: bytes) -> tuple[int, bytes]:
    """Sends `request` as is (any header, any length) and reads the
    answer: (status, body)."""
    with socket.create_connection(("127.0.0.1", port), timeout=15) as s:
        s.sendall(request)
        s.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), body


AUTO = object()


def request(port: int, method: str, path: str, *, token=None, body=None,
            host=None, origin=None, content_type="application/json",
            length=AUTO, extra=()) -> tuple[int, bytes]:
    """A request with exactly the given headers (None: header left
    out); `body` bytes, str or a JSON value; `length`: the
    Content-Length sent (default: the body's)."""
    if body is not None and not isinstance(body, (bytes, str)):
        body = json.dumps(body)
    if isinstance(body, str):
        body = body.encode()
    lines = [f"{method} {path} HTTP/1.1",
             f"Host: {f'127.0.0.1:{port}' if host is None else host}"]
    if token is not None:
        lines.append(f"{TOKEN_HEADER}: {token}")
    if origin is not None:
        lines.append(f"Origin: {origin}")
    if method == "POST":
        if content_type is not None:
            lines.append(f"Content-Type: {content_type}")
        if length is AUTO:
            length = None if body is None else len(body)
        if length is not None:
            lines.append(f"Content-Length: {length}")
    lines += list(extra)
    head = ("\r\n".join(lines) + "\r\n\r\n").encode()
    return raw(port, head + (body or b""))


# ------------------------------------------------------- a real --live run

PROC_NET = Path("/proc/net/tcp").exists()  # Linux


def _listening(pid: int) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket process `pid` listens on
    (/proc: its socket inodes against /proc/net/tcp and tcp6)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
        except OSError:
            continue
        if m:
            inodes.add(m.group(1))
    found = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] != "0A" or cols[9] not in inodes:  # 0A: LISTEN
                continue
            addr, port = cols[1].split(":")
            if table == "tcp":
                addr = socket.inet_ntop(socket.AF_INET,
                                        bytes.fromhex(addr)[::-1])
            else:
                addr = "ipv6:" + addr
            found.add((addr, int(port, 16)))
    return found


def _start_live(out: Path, seconds: float):
    env = dict(os.environ, UAVLAB_GROUND_STATION_WAIT="120",
               PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "uavlab.scenarios.tracking", "--live", "--quiet",
         "--no-plots", "--no-replay", "--duration", str(seconds),
         "--out", str(out)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    lines: queue.Queue = queue.Queue()
    output: list[str] = []

    def read():
        for line in proc.stdout:
            output.append(line)
            lines.put(line)

    threading.Thread(target=read, daemon=True).start()
    end = time.monotonic() + 180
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
    raise AssertionError("no ground station URL:\n" + "".join(output))


def _attacks(port: int, token: str) -> list[tuple[str, int, bytes]]:
    """Every refused request: (what, status, body)."""
    take_off = {"name": "Take off (T)"}
    pad = {"index": 0, "axes": [0.0, -1.0, 0.0, 0.0], "buttons": []}
    evil = "http://evil.example"
    sent = [
        # another site's page: a "simple" request, no preflight, no token
        ("cross-site text/plain POST", request(
            port, "POST", "/api/set", body=take_off, origin=evil,
            content_type="text/plain;charset=UTF-8")),
        ("text/plain POST with the token", request(
            port, "POST", "/api/set", body=take_off, token=token,
            content_type="text/plain")),
        ("foreign Origin with the token", request(
            port, "POST", "/api/gamepad", body=pad, token=token,
            origin=evil)),
        ("form POST", request(
            port, "POST", "/api/set", body="name=Take+off+(T)", origin=evil,
            content_type="application/x-www-form-urlencoded")),
        # DNS rebinding: the site's name, resolved to 127.0.0.1
        ("foreign Host", request(port, "GET", "/api/data?since=0",
                                 token=token, host=f"evil.example:{port}")),
        ("foreign Host, page", request(port, "GET", f"/?token={token}",
                                       host=f"evil.example:{port}")),
        ("no token, telemetry", request(port, "GET", "/api/data?since=0")),
        ("no token, page", request(port, "GET", "/")),
        ("no token, POST", request(port, "POST", "/api/set", body=take_off)),
        ("wrong token", request(port, "POST", "/api/gamepad", body=pad,
                                token=token[:-2] + "xx")),
        # with the token, but malformed
        ("gamepad index 2**70", request(
            port, "POST", "/api/gamepad", token=token,
            body={**pad, "index": 1180591620717411303424})),
        ("gamepad index true", request(
            port, "POST", "/api/gamepad", token=token,
            body={**pad, "index": True})),
        ("gamepad index 400 digits", request(
            port, "POST", "/api/gamepad", token=token,
            body='{"index": ' + "9" * 400 + ', "axes": []}')),
        ("gamepad axes Infinity", request(
            port, "POST", "/api/gamepad", token=token,
            body='{"index": 0, "axes": [Infinity, 0, 0, 0]}')),
        ("gain true", request(port, "POST", "/api/set", token=token,
                              body={"name": "k_px", "value": True})),
        ("deep nesting", request(port, "POST", "/api/set", token=token,
                                 body="[" * 60000)),
        ("negative Content-Length", request(
            port, "POST", "/api/set", token=token,
            body=json.dumps(take_off) + " " * 100, length=-1)),
        ("huge Content-Length", request(
            port, "POST", "/api/set", token=token, body=take_off,
            length=10 ** 12)),
        ("no Content-Length", request(port, "POST", "/api/set",
                                      token=token, body=take_off,
                                      length=None)),
        ("chunked body", request(
            port, "POST", "/api/set", token=token, length=None,
            body=b"17\r\n" + json.dumps(take_off).encode()
            + b"\r\n0\r\n\r\n", extra=("Transfer-Encoding: chunked",))),
        ("chunked and a length", request(
            port, "POST", "/api/set", token=token, body=take_off,
            extra=("Transfer-Encoding: chunked",))),
        ("two lengths", request(
            port, "POST", "/api/set", token=token, body=take_off,
            extra=("Content-Length: 0",))),
    ]
    return [(what, status, body) for what, (status, body) in sent]


def _websocket_send(port: int, messages, *, origin: str) -> int:
    """Opens ``ws://127.0.0.1:port`` as a page of `origin` would (a raw
    RFC 6455 handshake), sends each of `messages` (bytes) as one masked
    binary frame, waits a moment and closes; returns the handshake's
    HTTP status (101: the server took the websocket)."""
    import base64
    import struct

    key = base64.b64encode(os.urandom(16)).decode()
    with socket.create_connection(("127.0.0.1", port), timeout=15) as s:
        s.sendall((f"GET / HTTP/1.1\r\nHost: localhost:{port}\r\n"
                   "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                   f"Sec-WebSocket-Key: {key}\r\n"
                   "Sec-WebSocket-Version: 13\r\n"
                   f"Origin: {origin}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = s.recv(4096)
            if not chunk:
                break
            head += chunk
        status = int(head.split(b" ", 2)[1]) if head else 0
        if status != 101:
            return status
        for payload in messages:
            mask = os.urandom(4)
            n = len(payload)
            frame = bytes([0x82])  # FIN, binary
            if n < 126:
                frame += bytes([0x80 | n])
            else:
                frame += bytes([0x80 | 126]) + struct.pack(">H", n)
            frame += mask + bytes(b ^ mask[i % 4]
                                  for i, b in enumerate(payload))
            s.sendall(frame)
        time.sleep(0.5)  # Meshcat's thread handles them
        s.sendall(b"\x88\x80" + os.urandom(4))  # close
    return status


def _meshcat_attacks() -> list[bytes]:
    """A foreign page's Meshcat messages: every live control of tracking
    moved (sliders, selectors, buttons) and a gamepad stick pushed."""
    import msgpack

    from uavlab.live import controls, flight

    sliders = {"k_px": 0.0, "reference offset z [m]": 1.5,
               "flight (0 landed, 1 flying)": 0.0}
    sliders.update({name: 0.1 for name in controls.PILOT_NAMES})
    sent = [msgpack.packb({"type": "slider", "name": n, "value": v})
            for n, v in sliders.items()]
    sent += [msgpack.packb({"type": "button", "name": n}) for n in (
        flight.LAND, flight.SWITCH_LAW, controls.MANUAL_BUTTON,
        flight.TAKE_OFF)]
    sent.append(msgpack.packb({"type": "gamepad", "name": "", "gamepad": {
        "index": 0, "button_values": [0.0] * 4,
        "axes": [0.0, -1.0, 0.8, 0.8]}}))
    return sent


def test_live_run_refuses_other_pages(tmp_path):
    out = tmp_path / "run"
    proc, url, output = _start_live(out, seconds=4.0)
    try:
        m = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/\?token=([\w-]{40,})",
                         url)
        assert m, url
        port, token = int(m.group(1)), m.group(2)
        meshcat = re.search(r"Meshcat \(3-D view\) at (http://\S+)",
                            "".join(output))
        assert meshcat and meshcat.group(1).startswith("http://localhost:")
        if PROC_NET:  # the page and Meshcat, on 127.0.0.1 only
            bound = _listening(proc.pid)
            assert {addr for addr, _ in bound} == {"127.0.0.1"}, bound
            meshcat_port = int(meshcat.group(1).rsplit(":", 1)[1]
                               .strip("/"))
            assert {port, meshcat_port} <= {p for _, p in bound}

        before = _attacks(port, token)  # the run waits for its page
        status, _ = request(port, "GET", "/api/data?since=0", token=token)
        assert status == 200  # the page polls: the flight starts
        during = _attacks(port, token)
        # another page opens Meshcat's own websocket (no token, Host or
        # Origin check there) and sends its slider/button/gamepad messages
        meshcat_port = int(meshcat.group(1).rsplit(":", 1)[1].strip("/"))
        assert _websocket_send(meshcat_port, _meshcat_attacks(),
                               origin="http://evil.example") == 101
        status, body = request(port, "POST", "/api/set", token=token,
                               body={"name": "k_px", "value": 4.0})
        assert (status, json.loads(body)) == (200, {"ok": True})
        # the page itself, with its token in the URL
        status, body = request(port, "GET", f"/?token={token}")
        assert status == 200 and b"X-Uavlab-Token" in body
        proc.wait(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(output)
    assert proc.returncode == 0, text
    assert "Traceback" not in text and "Exception" not in text, text
    for what, status, body in before + during:
        assert status in (400, 403, 411, 413), (what, status, body)
        assert len(json.loads(body)["error"]) < 120, (what, body)
    statuses = {what: status for what, status, _ in before}
    assert statuses["cross-site text/plain POST"] == 403
    assert statuses["foreign Host"] == 403
    assert statuses["no token, POST"] == 403
    assert statuses["gamepad index 2**70"] == 400
    assert statuses["negative Content-Length"] == 400

    from uavlab.runner import load_log

    log = load_log(out)
    changed = [(str(log["live/names"][i]), v) for i, v in zip(
        log["live/parameter_index"], log["live/value"])]
    assert changed == [("k_px", 4.0)]  # the token's change, only it
    assert log["reference/position"][-1, 2] > 0.5  # still flying


# --------------------------------------------------- the server alone

@pytest.fixture(scope="module")
def station():
    server = gs.GroundStationServer(announce=False)
    yield server
    server.close()


@pytest.fixture
def page(station):
    """A fresh page: a slider, a selector, a button, a gamepad."""
    station.begin("security toy")
    station.add_control(gs.ControlSpec("k [1/s]", "slider", min=0.0,
                                       max=8.0, value=1.0))
    station.add_control(gs.ControlSpec("law", "selector",
                                       choices=("a", "b", "c")))
    station.add_control(gs.ControlSpec("Go (G)", "button"))
    station.accept_gamepad("sticks: fly")
    return station


def _reached(page) -> tuple[list, object]:
    return page.drain(), page.drain_gamepad()


def _hand_over(pad) -> None:
    """What `StationRelay` does with a drained gamepad state."""
    from uavlab.systems.operators.control_panel import ControlPanel

    ControlPanel().SetGamepad(pad.get("index"), pad.get("axes", ()),
                              pad.get("button_values", ()))


def test_refusals_in_detail(page):
    port, token = page.port, page.token
    cases = [
        (403, "GET", "/api/spec", {}),  # no token
        (403, "GET", "/api/spec", {"token": "x" * 43}),
        (403, "GET", "/api/spec", {"token": token, "host": "127.0.0.1"}),
        (403, "GET", "/api/spec", {"token": token, "host": "[::1]:1"}),
        (403, "GET", "/api/spec", {"token": token, "origin": "null"}),
        (403, "GET", "/api/spec", {"token": token,
                                   "origin": f"http://127.0.0.1:{port}.x"}),
        (400, "GET", "/api/data?since=-1", {"token": token}),
        (400, "GET", "/api/data?since=" + "9" * 40, {"token": token}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "k [1/s]", "value": float("inf")}}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "k [1/s]", "value": "1"}}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "law", "value": 3}}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "law", "value": 1.0}}),  # an index is an integer
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "Go (G)", "value": 1}}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "k [1/s]", "value": 1, "extra": 0}}),
        (400, "POST", "/api/set", {"token": token, "body": {
            "name": "x" * 10_000, "value": 1}}),
        (400, "POST", "/api/set", {"token": token, "body": "[]"}),
        (400, "POST", "/api/set", {"token": token, "body": b"\xff\xfe"}),
        (400, "POST", "/api/gamepad", {"token": token, "body": {
            "index": 16, "axes": []}}),
        (400, "POST", "/api/gamepad", {"token": token, "body": {
            "index": -1}}),
        (400, "POST", "/api/gamepad", {"token": token, "body": {
            "index": 0, "axes": [0.0] * 65}}),
        (400, "POST", "/api/gamepad", {"token": token, "body": {
            "index": 0, "buttons": [False]}}),
        (400, "POST", "/api/gamepad", {"token": token, "body": {
            "index": None, "axes": [1.0]}}),
        (413, "POST", "/api/set", {"token": token,
                                   "body": " " * (BODY_CAP + 1)}),
        (400, "POST", "/api/set", {"token": token, "body": "{}",
                                   "length": "+2"}),
    ]
    for status, method, path, kwargs in cases:
        got, body = request(port, method, path, **kwargs)
        assert got == status, (path, kwargs, got, body)
        assert json.loads(body)["error"], body
    # 64 KiB exactly is read and answered (here: a bad body, 400)
    got, _ = request(port, "POST", "/api/set", token=token,
                     body=" " * (BODY_CAP - 2) + "{}")
    assert got == 400
    assert _reached(page) == ([], None)
    # the page's own requests pass
    for path, body in (("/api/set", {"name": "k [1/s]", "value": 99}),
                       ("/api/set", {"name": "law", "value": 2}),
                       ("/api/set", {"name": "Go (G)"}),
                       ("/api/gamepad", {"index": 15, "axes": [2, -0.5],
                                         "buttons": [1, 0.5]})):
        got, answer = request(port, "POST", path, token=token, body=body,
                              origin=f"http://localhost:{port}",
                              host=f"localhost:{port}")
        assert got == 200, answer
    inbox, pad = _reached(page)
    assert [(c.name, v) for c, v in inbox] == [
        ("k [1/s]", 8.0), ("law", 2.0), ("Go (G)", None)]  # clamped
    assert pad == {"index": 15, "axes": [1.0, -0.5],
                   "button_values": [1.0, 0.5]}
    _hand_over(pad)  # what the relay hands to the panel
    got, body = request(port, "GET", "/plotly.min.js")
    assert got == 200  # static code: no token needed


@pytest.mark.skipif(not PROC_NET, reason="reads Linux's /proc/net/tcp")
def test_live_meshcat_listens_on_loopback_only():
    meshcat = gs.live_meshcat()
    assert meshcat.web_url().startswith("http://localhost:")
    assert {addr for addr, port in _listening(os.getpid())
            if port == meshcat.port()} == {"127.0.0.1"}


def test_wait_env_is_bounded(page, monkeypatch):
    from uavlab.config import ConfigError

    for bad in ("inf", "nan", "-1", "1e9", "soon"):
        monkeypatch.setenv(gs.WAIT_ENV, bad)
        with pytest.raises(ConfigError, match=gs.WAIT_ENV):
            page.wait_for_page()
    monkeypatch.setenv(gs.WAIT_ENV, "0")
    assert page.wait_for_page() in (True, False)


# ------------------------------------------------------------ fuzzing

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.text(max_size=30)
    | st.floats(allow_nan=True, allow_infinity=True),
    lambda kids: st.lists(kids, max_size=6)
    | st.dictionaries(st.text(max_size=8), kids, max_size=5),
    max_leaves=20)
NAMES = st.sampled_from(["k [1/s]", "law", "Go (G)"])
# (the page's kind of body, other bodies): drawn half and half
SET_BODIES = (
    st.fixed_dictionaries({"name": NAMES}, optional={
        "value": st.integers(-1, 3) | st.floats(-20, 20) | st.none()}),
    st.fixed_dictionaries({"name": JSON | NAMES | st.just("")}, optional={
        "value": JSON, "extra": JSON}) | JSON)
PAD_BODIES = (
    st.fixed_dictionaries({"index": st.integers(-1, 16) | st.none()},
                          optional={
        "axes": st.lists(st.floats(-2, 2) | st.integers(-2, 2), max_size=8),
        "buttons": st.lists(st.floats(-1, 2), max_size=20)}),
    st.fixed_dictionaries({}, optional={
        "index": JSON, "axes": st.lists(JSON, max_size=70) | JSON,
        "buttons": st.lists(st.floats() | st.integers() | st.booleans(),
                            max_size=70), "other": JSON}) | JSON)


def _check_reached(page, controls) -> None:
    """What reached the simulation's side is valid, whatever was sent."""
    inbox, pad = _reached(page)
    for control, value in inbox:
        assert control.name in controls
        if control.kind == "button":
            assert value is None
        else:
            assert type(value) is float and math.isfinite(value)
            if control.kind == "selector":
                assert value in range(len(control.choices))
            else:
                assert control.min <= value <= control.max
    if pad is not None:
        assert pad["index"] is None or pad["index"] in range(16)
        for key, lo in (("axes", -1.0), ("button_values", 0.0)):
            assert len(pad[key]) <= 64
            assert all(type(v) is float and lo <= v <= 1.0
                       for v in pad[key])
        _hand_over(pad)  # the relay cannot fail on it


@settings(max_examples=EXAMPLES or 80, deadline=None,
          derandomize=EXAMPLES is None,
          suppress_health_check=[HealthCheck.too_slow,
                                 HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(["/api/set", "/api/gamepad"]),
       data=st.data())
def test_fuzz_bodies_never_reach_the_run_unchecked(page, path, data):
    plausible, other = SET_BODIES if path == "/api/set" else PAD_BODIES
    body = data.draw(plausible if data.draw(st.booleans(), label="page's")
                     else other, label="body")
    text = json.dumps(body)  # NaN, Infinity, huge integers included
    if data.draw(st.integers(0, 3), label="mangle") == 0:
        cut = data.draw(st.integers(0, len(text)), label="cut")
        text = text[:cut] + data.draw(st.text(max_size=5), label="junk")
    status, answer = request(page.port, "POST", path, token=page.token,
                             body=text)
    assert status in (200, 400, 413), (status, answer)
    event(f"{path} {status}")
    reply = json.loads(answer)
    assert reply == {"ok": True} or len(reply["error"]) < 200
    _check_reached(page, {c.name: c for c in page.controls})


HEADER_TEXT = st.text(st.characters(min_codepoint=33, max_codepoint=126),
                      max_size=40)


@settings(max_examples=EXAMPLES or 80, deadline=None,
          derandomize=EXAMPLES is None,
          suppress_health_check=[HealthCheck.too_slow,
                                 HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_headers_refuse_all_but_the_page(page, data):
    port, token = page.port, page.token
    good_host = [f"127.0.0.1:{port}", f"localhost:{port}"]
    good_origin = [f"http://{h}" for h in good_host]
    body = json.dumps({"name": "Go (G)"})
    # The page's own headers, some of them (often none) replaced.
    good = {"host": st.sampled_from(good_host),
            "origin": st.none() | st.sampled_from(good_origin),
            "token": st.just(token),
            "media": st.sampled_from(["application/json",
                                      "application/json; charset=utf-8"]),
            "length": st.just(len(body))}
    bad = {"host": HEADER_TEXT | st.just("127.0.0.1"),
           "origin": HEADER_TEXT | st.just("null"),
           "token": st.none() | HEADER_TEXT,
           "media": st.none() | HEADER_TEXT | st.sampled_from(
               ["text/plain", "multipart/form-data",
                "application/x-www-form-urlencoded"]),
           "length": st.none() | st.integers(-10 ** 6, 10 ** 12).map(str)
           | HEADER_TEXT}
    replaced = data.draw(st.sets(st.sampled_from(sorted(good)),
                                 max_size=3), label="replaced")
    value = {k: data.draw(bad[k] if k in replaced else good[k], label=k)
             for k in sorted(good)}
    host, origin, given_token, media, length = (
        value[k] for k in ("host", "origin", "token", "media", "length"))
    post = data.draw(st.booleans(), label="POST (else GET /api/data)")
    if post:
        status, answer = request(port, "POST", "/api/set", body=body,
                                 token=given_token, host=host, origin=origin,
                                 content_type=media, length=length)
    else:  # the telemetry: no body, so no content type or length
        status, answer = request(port, "GET", "/api/data?since=0",
                                 token=given_token, host=host, origin=origin)
    reply = json.loads(answer)
    inbox, _ = _reached(page)
    media = (media or "").lower()
    allowed = (host.lower() in good_host
               and (origin is None or origin.lower() in good_origin)
               and given_token == token
               and (not post or (media == "application/json"
                                 or media.startswith("application/json;"))
                    and re.fullmatch(r"[0-9]{1,12}", str(length))
                    is not None and int(length) == len(body)))
    event(f"{'POST' if post else 'GET'} {'allowed' if allowed else 'refused'}")
    if allowed:
        assert status == 200, (status, answer)
        assert len(inbox) == 1 if post else "plots" in reply
    else:
        assert status in (400, 403, 411, 413) and inbox == [], (
            status, answer)
