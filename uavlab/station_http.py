"""Who may talk to a live run's ground station server, and what a request
may carry (`uavlab.ground_station`).

The server listens on 127.0.0.1 only, but every web page the user has
open can still send it requests (a ``text/plain`` POST is a "simple"
cross-site request the browser sends without asking) and a DNS-rebinding
site can read its answers. So, as Jupyter does:

- a random per-run token (`new_token`, 256 bits) is in the printed URL
  (``?token=...``); the page's script sends it back in the
  ``X-Uavlab-Token`` header of every API call (`check_token`); only the
  static ``plotly.min.js`` is served without it;
- ``Host`` must name this server (``127.0.0.1:PORT`` or
  ``localhost:PORT``) and ``Origin``, when sent, be the page's own
  (`check_peer`), else 403;
- a POST body must be ``application/json`` (else 403), of a
  ``Content-Length`` of at most `BODY_CAP` bytes (no chunked bodies, no
  negative or repeated lengths: 400/411/413), strict JSON (no NaN or
  Infinity, integers of at most 30 digits; nesting deeper than Python's
  parser takes is a 400 too: `read_json`);
- each field is checked by type and range (`integer`, `number`, `text`,
  `fields`): a boolean is not a number, an integer is bounded, a float
  finite, a string short; a bad one is a 400 naming it (`Refused`).
"""

from __future__ import annotations

import hmac
import json
import math
import re
import secrets
from urllib.parse import parse_qs

LOOPBACK = "127.0.0.1"  # the only interface the page and Meshcat serve on

BODY_CAP = 64 * 1024  # bytes of a POST body
TOKEN_HEADER = "X-Uavlab-Token"
TEXT_CAP = 200  # characters of a string field
_LENGTH = re.compile(r"[0-9]{1,12}")
_MEDIA = re.compile(r"application/json\s*(;.*)?", re.IGNORECASE)


class Refused(Exception):
    """A request the server answers with `status` and a short `reason`."""

    def __init__(self, status: int, reason: str):
        super().__init__(reason)
        self.status, self.reason = status, reason


def new_token() -> str:
    return secrets.token_urlsafe(32)


def _one(headers, name: str) -> str | None:
    values = headers.get_all(name) or []
    if len(values) > 1:
        raise Refused(400, f"more than one {name} header")
    return values[0] if values else None


def check_peer(headers, port: int) -> None:
    """403 unless ``Host`` is this server and ``Origin`` (if any) the
    page's own: no DNS rebinding, no request from another site's page."""
    names = (f"127.0.0.1:{port}", f"localhost:{port}")
    host = _one(headers, "Host")
    if host is None or host.strip().lower() not in names:
        raise Refused(403, f"Host must be one of {', '.join(names)}")
    origin = _one(headers, "Origin")
    if origin is not None and origin.strip().lower() not in {
            f"http://{n}" for n in names}:
        raise Refused(403, "cross-origin requests are refused")


def check_token(headers, query: str, token: str) -> None:
    """403 unless the request carries the run's token (the
    ``X-Uavlab-Token`` header, or ``?token=`` as in the printed URL)."""
    given = _one(headers, TOKEN_HEADER)
    if given is None:
        values = parse_qs(query, max_num_fields=20).get("token", [])
        given = values[0] if len(values) == 1 else None
    if given is None or not hmac.compare_digest(
            given.encode("utf-8", "replace"), token.encode("utf-8")):
        raise Refused(403, "missing or wrong token: open the URL the run "
                           "printed (with its ?token=)")


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def _bounded_int(digits: str) -> int:
    if len(digits.lstrip("-")) > 30:
        raise ValueError("an integer of more than 30 digits")
    return int(digits)


def read_json(headers, rfile):
    """The POST body, parsed; `Refused` if it is not a JSON document of
    at most `BODY_CAP` bytes with a JSON content type."""
    media = _one(headers, "Content-Type")
    if media is None or not _MEDIA.fullmatch(media.strip()):
        raise Refused(403, "Content-Type must be application/json")
    if _one(headers, "Transfer-Encoding") is not None:
        raise Refused(411, "send the body with a Content-Length")
    length = _one(headers, "Content-Length")
    if length is None:
        raise Refused(411, "Content-Length required")
    if not _LENGTH.fullmatch(length.strip()):
        raise Refused(400, "Content-Length must be a byte count")
    n = int(length)
    if n > BODY_CAP:
        raise Refused(413, f"body over {BODY_CAP} bytes")
    raw = rfile.read(n)
    if len(raw) != n:
        raise Refused(400, "body shorter than its Content-Length")
    try:
        return json.loads(raw.decode("utf-8"), parse_constant=_no_constant,
                          parse_int=_bounded_int)
    except RecursionError:
        raise Refused(400, "JSON nested too deep") from None
    except ValueError as e:  # JSONDecodeError, UnicodeDecodeError
        raise Refused(400, f"malformed JSON: {str(e)[:80]}") from None


# ------------------------------------------------------------ fields

def fields(body, allowed: tuple, what: str) -> dict:
    """`body` as a JSON object with no key outside `allowed`."""
    if not isinstance(body, dict):
        raise Refused(400, f"expected {what}")
    unknown = sorted(str(k)[:40] for k in body if k not in allowed)
    if unknown:
        raise Refused(400, f"unknown field {unknown[0]!r}; allowed: "
                           f"{', '.join(allowed)}")
    return body


def integer(value, name: str, lo: int, hi: int) -> int:
    """A JSON integer in [lo, hi] (not a boolean, not 1.0)."""
    if type(value) is not int or not lo <= value <= hi:
        raise Refused(400, f"{name} must be an integer in [{lo}, {hi}]")
    return value


def number(value, name: str) -> float:
    """A finite JSON number (not a boolean)."""
    if type(value) not in (int, float):
        raise Refused(400, f"{name} must be a number")
    try:
        value = float(value)
    except OverflowError:
        value = math.inf
    if not math.isfinite(value):
        raise Refused(400, f"{name} must be finite")
    return value


def numbers(value, name: str, lo: float, hi: float,
            cap: int = 64) -> list[float]:
    """A list of at most `cap` finite numbers, each clamped to [lo, hi]."""
    if not isinstance(value, list) or len(value) > cap:
        raise Refused(400, f"{name} must be a list of at most {cap} numbers")
    return [min(hi, max(lo, number(v, name))) for v in value]


def text(value, name: str, cap: int = TEXT_CAP) -> str:
    if not isinstance(value, str) or len(value) > cap:
        raise Refused(400, f"{name} must be a string of at most {cap} "
                           "characters")
    return value
