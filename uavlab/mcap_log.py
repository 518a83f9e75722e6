"""A run's log as ``log.mcap`` for Foxglove and PlotJuggler.

`write_mcap` writes the same data as ``log.npz`` into one MCAP file, JSON
encoded with Foxglove's well-known schemas (written out below: nothing is
fetched at run time), so Foxglove's 3-D, image and plot panels and
PlotJuggler open it as is:

================================  =========================  ==============
log                               topic                      schema
================================  =========================  ==============
``truth/position`` + ``rpy``      ``/tf/drone``              foxglove.FrameTransform
``<name>_truth/*``                ``/tf/<name>``             foxglove.FrameTransform
``payload_position/position``     ``/tf/payload``            foxglove.FrameTransform
``<estimate>/position`` + ``rpy`` ``/<estimate>/pose``       foxglove.PoseInFrame
``map/points`` (N x 3, world)     ``/map/points``            foxglove.PointCloud
``map/points_M`` (map frame)      ``/map/points_M``          foxglove.PointCloud
``frames/<prefix>_<t>.png``       ``/camera/<prefix>``       foxglove.CompressedImage
every group with ``<group>/t``    ``/<group>``               uavlab.<group>
any other array                   ``/<group>/<signal>``      uavlab.array
================================  =========================  ==============

Transforms go from the fixed frame ``world`` to the body (rotation from the
logged roll-pitch-yaw, Z-Y-X as in (1.3)); poses are in ``world``. Every
timed group is also written as plain JSON, one message per logged sample
with one field per signal (a number, or a list for a vector signal), so
``/truth.position[2]`` or ``/command.zdot_d`` plot directly; non-finite
values are written as ``null``. The timestamps are the simulation's
(seconds from 0). The sparse map is the run's final map: it is stamped at
the start of the run so the 3-D panel shows it over the whole timeline.

The file is written in bulk: each topic's messages are JSON text made from
one template per topic (the numbers formatted once per logged value, as
``json.dumps`` writes them), and the records (zstd chunks of ~1 MiB, their
message indexes, the summary) are assembled with numpy and mcap's record
classes: ~0.1 s for a 60 s tracking run (24 000 messages) where one
``Writer.add_message`` and one ``json.dumps`` per message took ~0.5 s.
"""

from __future__ import annotations

import json
import re
import struct
import zlib
from pathlib import Path

import numpy as np

# ------------------------------------------------- Foxglove JSON schemas

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0,
                                 "maximum": 999999999}}}


def _xyz(title, names="xyz"):
    return {"title": title, "type": "object",
            "properties": {n: {"type": "number"} for n in names}}


_VECTOR3 = _xyz("foxglove.Vector3")
_QUATERNION = _xyz("foxglove.Quaternion", "xyzw")
_POSE = {"title": "foxglove.Pose", "type": "object",
         "properties": {"position": _VECTOR3, "orientation": _QUATERNION}}
_NUMERIC_TYPES = ("UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32",
                  "INT32", "FLOAT32", "FLOAT64")
FLOAT64 = _NUMERIC_TYPES.index("FLOAT64")


def _schema(title, description, properties):
    return {"title": title, "description": description, "type": "object",
            "properties": properties}


SCHEMAS = {
    "foxglove.FrameTransform": _schema(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space", {
            "timestamp": _TIME,
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": _VECTOR3,
            "rotation": _QUATERNION}),
    "foxglove.PoseInFrame": _schema(
        "foxglove.PoseInFrame", "A timestamped pose for an object or "
        "reference frame in 3D space", {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": _POSE}),
    "foxglove.PointCloud": _schema(
        "foxglove.PointCloud", "A collection of N-dimensional points", {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": _POSE,
            "point_stride": {"type": "integer", "minimum": 0},
            "fields": {"type": "array", "items": {
                "title": "foxglove.PackedElementField", "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "offset": {"type": "integer", "minimum": 0},
                    "type": {"title": "foxglove.NumericType", "oneOf": [
                        {"title": n, "const": i}
                        for i, n in enumerate(_NUMERIC_TYPES)]}}}},
            "data": {"type": "string", "contentEncoding": "base64"}}),
    "foxglove.CompressedImage": _schema(
        "foxglove.CompressedImage", "A compressed image", {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"}}),
}


def group_schema(group: str, log: dict) -> dict:
    """The JSON schema of a plain group's messages (one field per signal)."""
    props = {"timestamp": _TIME}
    for signal in _signals(log, group):
        value = np.asarray(log[f"{group}/{signal}"])
        number = {"type": ["number", "null"]}
        props[signal] = (number if value.ndim == 1 else
                         {"type": "array", "items": number})
    return _schema(f"uavlab.{group}", f"uavlab log group '{group}'", props)


_ARRAY_SCHEMA = _schema("uavlab.array", "an array of the log without time",
                        {"timestamp": _TIME, "shape": {"type": "array"},
                         "data": {"type": "array"}})

# --------------------------------------------------------------- helpers


def stamp(t: float) -> dict:
    """A Foxglove time from simulated seconds."""
    ns = nanoseconds(t)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def nanoseconds(t: float) -> int:
    return max(0, int(round(float(t) * 1e9)))


def quaternion_from_rpy(rpy) -> np.ndarray:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll); rows for (N, 3)."""
    rpy = np.asarray(rpy, float)
    hr, hp, hy = (0.5 * rpy[..., i] for i in range(3))
    cr, sr, cp, sp = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp)
    cy, sy = np.cos(hy), np.sin(hy)
    return np.stack([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy], axis=-1)


def _plain(values: np.ndarray) -> list:
    """Rows as JSON-ready lists, non-finite entries as None."""
    values = np.asarray(values)
    if values.dtype == bool:
        return values.astype(int).tolist()
    if not np.issubdtype(values.dtype, np.number):
        return values.tolist()
    bad = ~np.isfinite(values)
    if bad.any():
        values = values.astype(object)
        values[bad] = None
    return values.tolist()


def _groups(log: dict) -> list[str]:
    """Groups that have a ``<group>/t``, in the log's order."""
    return [k[:-2] for k in log if k.endswith("/t")
            and np.asarray(log[k]).ndim == 1]


def _signals(log: dict, group: str) -> list[str]:
    """The signals of a timed group (one row per sample)."""
    n = len(np.asarray(log[f"{group}/t"]))
    out = []
    for key in log:
        g, _, signal = key.rpartition("/")
        if g == group and signal != "t":
            value = np.asarray(log[key])
            if value.ndim >= 1 and value.shape[0] == n:
                out.append(signal)
    return out


def body_frames(log: dict) -> dict[str, tuple[str, str | None]]:
    """``{child frame: (position key, rpy key or None)}`` of the bodies:
    ``truth`` is the drone, ``<name>_truth`` is ``<name>``, the payload's
    ``payload_position/position`` is ``payload``."""
    out = {}
    for group in _groups(log):
        if group == "truth" or group.endswith("_truth"):
            child = "drone" if group == "truth" else group[:-len("_truth")]
            if f"{group}/position" in log:
                rpy = f"{group}/rpy"
                out[child] = (f"{group}/position",
                              rpy if rpy in log else None)
    if "payload_position/position" in log:
        out["payload"] = ("payload_position/position", None)
    return out


def estimate_groups(log: dict) -> list[str]:
    """Timed groups with ``position`` and ``rpy`` that are not a truth."""
    return [g for g in _groups(log)
            if f"{g}/position" in log and f"{g}/rpy" in log
            and not (g == "truth" or g.endswith("_truth"))]


def saved_frames(frames_dir) -> dict[str, list[tuple[float, Path]]]:
    """``{prefix: [(t, path), ...]}`` of the camera frames a run saved as
    ``<prefix>_<t>.png`` (`uavlab.systems.sensors.cameras.ImageSnapshots`)."""
    out: dict[str, list] = {}
    folder = Path(frames_dir) if frames_dir is not None else None
    if folder is None or not folder.is_dir():
        return out
    for path in sorted(folder.iterdir()):
        m = re.fullmatch(r"(.+)_(\d+(?:\.\d*)?)\.(png|jpe?g)", path.name)
        if m:
            out.setdefault(m.group(1), []).append((float(m.group(2)), path))
    for frames in out.values():
        frames.sort(key=lambda f: f[0])
    return out


def _image_bytes(image) -> tuple[bytes, str]:
    """(encoded bytes, format) of PNG/JPEG bytes, a path or an RGB(A)
    uint8 array (encoded as PNG)."""
    if isinstance(image, (str, Path)):
        image = Path(image).read_bytes()
    if isinstance(image, (bytes, bytearray)):
        data = bytes(image)
        fmt = "jpeg" if data[:2] == b"\xff\xd8" else "png"
        return data, fmt
    import cv2

    rgb = np.ascontiguousarray(np.asarray(image, np.uint8)[..., :3])
    ok, buf = cv2.imencode(".png", rgb[..., ::-1] if rgb.ndim == 3 else rgb)
    if not ok:
        raise ValueError("could not encode the image as PNG")
    return buf.tobytes(), "png"


# ------------------------------------------------------- bulk JSON text

_SLOT = "\x00slot\x00"  # a placeholder leaf of a message skeleton


def _template(skeleton) -> str:
    """``skeleton`` (a message with `_SLOT` leaves) as JSON text with a
    ``%s`` per slot, in document order: ``template % row`` is
    ``json.dumps(message, separators=(",", ":"))`` of the filled message."""
    text = json.dumps(skeleton, separators=(",", ":")).replace("%", "%%")
    return text.replace(json.dumps(_SLOT), "%s")


def _real(v: np.ndarray) -> bool:
    """Booleans, integers or floats: written number by number."""
    return v.dtype == bool or np.issubdtype(v.dtype, np.integer) or \
        np.issubdtype(v.dtype, np.floating)


def _json_columns(values) -> list[list[str]]:
    """The JSON text of each sample of `values` (N, ...), one list of N
    strings per slot: one slot for (N,), ``w`` for (N, w) (numbers as
    ``json.dumps`` writes them, non-finite as ``null``), one per sample
    holding the whole nested value otherwise."""
    v = np.asarray(values)
    if not _real(v) or v.ndim > 2:
        return [[json.dumps(x, separators=(",", ":")) for x in _plain(v)]]
    flat = v.reshape(v.shape[0], v.shape[1] if v.ndim == 2 else 1)
    if v.dtype == bool:
        text = ["1" if b else "0" for b in flat.ravel().tolist()]
    elif np.issubdtype(v.dtype, np.integer):
        text = list(map(str, flat.ravel().tolist()))
    else:
        text = list(map(float.__repr__, flat.ravel().tolist()))
        for i in np.flatnonzero(~np.isfinite(flat.ravel())).tolist():
            text[i] = "null"
    w = flat.shape[1]
    return [text[j::w] for j in range(w)]


def _slots(values):
    """The skeleton leaf of a column of `_json_columns`: a slot, or a list
    of ``w`` slots for an (N, w) array."""
    v = np.asarray(values)
    return [_SLOT] * v.shape[1] if v.ndim == 2 and _real(v) else _SLOT


def _stamps(t):
    """The sec and nsec columns (text) of Foxglove times (`stamp`) and the
    nanoseconds (int64) of simulated times `t`."""
    ns = np.maximum(0.0, np.rint(np.asarray(t, float) * 1e9)).astype(np.int64)
    sec, nsec = np.divmod(ns, 1_000_000_000)
    return [list(map(str, sec.tolist())), list(map(str, nsec.tolist()))], ns


_STAMP_SKELETON = {"sec": _SLOT, "nsec": _SLOT}

# ---------------------------------------------------------------- writer

CHUNK_SIZE = 1 << 20  # uncompressed bytes of messages per chunk
_MESSAGE_HEADER = np.dtype([("opcode", "u1"), ("length", "<u8"),
                            ("channel", "<u2"), ("sequence", "<u4"),
                            ("log_time", "<u8"), ("publish_time", "<u8")])


class _Messages:
    """Schemas, channels and the messages of a file, collected by batch
    (one batch: a channel's messages with their times) and written in bulk
    in time order (a time's messages in the order they were added)."""

    def __init__(self):
        self.schemas: dict[str, tuple[int, str]] = {}  # text: (id, name)
        self.channels: dict[str, tuple[int, int]] = {}  # topic: (id, schema)
        self.batches: list[tuple[int, np.ndarray, list]] = []
        self._text: dict[str, list] = {}

    def columns(self, log: dict, key: str, as_float: bool = False
                ) -> list[list[str]]:
        """`_json_columns` of ``log[key]`` (as float64 if asked), encoded
        once per file."""
        value = np.asarray(log[key])
        if as_float and value.dtype != np.float64:
            return _json_columns(value.astype(float))
        if key not in self._text:
            self._text[key] = _json_columns(value)
        return self._text[key]

    def channel(self, topic: str, schema: dict) -> int:
        key = json.dumps(schema, sort_keys=True)
        if key not in self.schemas:
            self.schemas[key] = (len(self.schemas) + 1, schema["title"])
        if topic not in self.channels:
            self.channels[topic] = (len(self.channels) + 1,
                                    self.schemas[key][0])
        return self.channels[topic][0]

    def add(self, channel: int, t: float, message: dict) -> None:
        """One message (JSON-encoded here)."""
        self.batches.append((channel, np.array([nanoseconds(t)], np.int64),
                             [json.dumps(message, separators=(",", ":"))]))

    def add_many(self, channel: int, t, skeleton: dict, columns) -> None:
        """One message per time of `t`: `skeleton` (with its timestamp) with
        its slots filled, in order, from `columns` (lists of JSON text,
        one entry per time)."""
        template = _template(skeleton)
        stamps, ns = _stamps(t)
        self.batches.append((channel, ns, [
            template % row for row in zip(*stamps, *columns)]))

    def write(self, stream, metadata: dict | None = None) -> None:
        """The whole MCAP file: magic, header, schemas and channels, the
        messages in zstd chunks each followed by its message indexes,
        metadata, then the summary (schemas, channels, statistics, chunk and
        metadata indexes, their offsets) and the footer (MCAP spec)."""
        import zstandard
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import (
            Channel,
            Chunk,
            ChunkIndex,
            DataEnd,
            Footer,
            Header,
            Metadata,
            MetadataIndex,
            Schema,
            Statistics,
            SummaryOffset,
        )
        from mcap.writer import MCAP0_MAGIC

        schemas = [Schema(id=i, name=name, encoding="jsonschema",
                          data=key.encode())
                   for key, (i, name) in self.schemas.items()]
        channels = [Channel(id=i, topic=topic, message_encoding="json",
                            schema_id=s, metadata={})
                    for topic, (i, s) in self.channels.items()]
        channel = np.concatenate(
            [np.full(len(ns), c, np.uint16) for c, ns, _ in self.batches]
            or [np.zeros(0, np.uint16)])
        log_time = np.concatenate([ns for _, ns, _ in self.batches]
                                  or [np.zeros(0, np.int64)])
        data = [d.encode() for _, _, texts in self.batches for d in texts]
        order = np.argsort(log_time, kind="stable")
        channel, log_time = channel[order], log_time[order]
        data = [data[i] for i in order.tolist()]
        sequence = np.zeros(len(data), np.uint32)
        counts: dict[int, int] = {}
        for c in np.unique(channel).tolist():
            at = np.flatnonzero(channel == c)
            sequence[at] = np.arange(len(at))
            counts[c] = len(at)
        size = np.array([len(d) for d in data], np.int64) + _MESSAGE_HEADER \
            .itemsize
        end = np.cumsum(size)
        chunk_of = (end - 1) // CHUNK_SIZE if len(data) else end

        out = bytearray(MCAP0_MAGIC)
        rb = RecordBuilder()
        Header(profile="", library="uavlab").write(rb)
        for record in (*schemas, *channels):
            record.write(rb)
        out += rb.end()
        chunk_indexes = []
        for k in np.unique(chunk_of).tolist():
            at = np.flatnonzero(chunk_of == k)
            head = np.zeros(len(at), _MESSAGE_HEADER)
            head["opcode"] = Opcode.MESSAGE
            head["length"] = size[at] - 9
            head["channel"] = channel[at]
            head["sequence"] = sequence[at]
            head["log_time"] = log_time[at]
            head["publish_time"] = log_time[at]
            hb, n = head.tobytes(), _MESSAGE_HEADER.itemsize
            parts = []
            for j, i in enumerate(at.tolist()):
                parts.append(hb[j * n:(j + 1) * n])
                parts.append(data[i])
            records = b"".join(parts)
            offset = end[at] - size[at] - (end[at[0]] - size[at[0]])
            t0, t1 = int(log_time[at].min()), int(log_time[at].max())
            compressed = zstandard.compress(records)
            start = len(out)
            Chunk(compression="zstd", data=compressed, message_start_time=t0,
                  message_end_time=t1, uncompressed_crc=zlib.crc32(records),
                  uncompressed_size=len(records)).write(rb)
            out += rb.end()
            index_start, offsets = len(out), {}
            for c in dict.fromkeys(channel[at].tolist()):
                mine = channel[at] == c
                pairs = np.column_stack([log_time[at][mine],
                                         offset[mine]]).astype("<u8")
                offsets[c] = len(out)
                out += struct.pack("<BQHI", Opcode.MESSAGE_INDEX,
                                   6 + pairs.nbytes, c, pairs.nbytes)
                out += pairs.tobytes()
            chunk_indexes.append(ChunkIndex(
                message_start_time=t0, message_end_time=t1,
                chunk_start_offset=start, chunk_length=index_start - start,
                message_index_offsets=offsets,
                message_index_length=len(out) - index_start,
                compression="zstd", compressed_size=len(compressed),
                uncompressed_size=len(records)))
        metadata_indexes = []
        if metadata:
            start = len(out)
            Metadata(name="uavlab", metadata={
                str(k): str(v) for k, v in metadata.items()}).write(rb)
            out += rb.end()
            metadata_indexes.append(MetadataIndex(
                offset=start, length=len(out) - start, name="uavlab"))
        DataEnd(data_section_crc=zlib.crc32(out)).write(rb)
        out += rb.end()

        summary_start = len(out)
        summary = RecordBuilder()
        groups = []
        statistics = Statistics(
            message_count=len(data), schema_count=len(schemas),
            channel_count=len(channels), attachment_count=0,
            metadata_count=len(metadata_indexes),
            chunk_count=len(chunk_indexes),
            message_start_time=int(log_time.min()) if len(data) else 0,
            message_end_time=int(log_time.max()) if len(data) else 0,
            channel_message_counts=counts)
        for opcode, records in ((Opcode.SCHEMA, schemas),
                                (Opcode.CHANNEL, channels),
                                (Opcode.STATISTICS, [statistics]),
                                (Opcode.CHUNK_INDEX, chunk_indexes),
                                (Opcode.METADATA_INDEX, metadata_indexes)):
            if records:
                begin = summary.count
                for record in records:
                    record.write(summary)
                groups.append(SummaryOffset(
                    group_opcode=opcode, group_start=summary_start + begin,
                    group_length=summary.count - begin))
        summary_offset_start = summary_start + summary.count
        for group in groups:
            group.write(summary)
        text = summary.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20,
                                     summary_start, summary_offset_start),
                         zlib.crc32(text))
        out += text
        Footer(summary_start=summary_start,
               summary_offset_start=summary_offset_start,
               summary_crc=crc).write(rb)
        out += rb.end()
        out += MCAP0_MAGIC
        stream.write(out)


def _transforms(m: _Messages, log: dict) -> None:
    for child, (pos_key, rpy_key) in body_frames(log).items():
        group = pos_key.rpartition("/")[0]
        t = np.asarray(log[f"{group}/t"], float)
        q = (quaternion_from_rpy(log[rpy_key]) if rpy_key
             else np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)))
        ch = m.channel(f"/tf/{child}", SCHEMAS["foxglove.FrameTransform"])
        m.add_many(ch, t, {
            "timestamp": _STAMP_SKELETON, "parent_frame_id": "world",
            "child_frame_id": child,
            "translation": dict(zip("xyz", [_SLOT] * 3)),
            "rotation": dict(zip("xyzw", [_SLOT] * 4))},
            m.columns(log, pos_key, True) + _json_columns(q))


def _poses(m: _Messages, log: dict) -> None:
    for group in estimate_groups(log):
        t = np.asarray(log[f"{group}/t"], float)
        q = quaternion_from_rpy(log[f"{group}/rpy"])
        ch = m.channel(f"/{group}/pose", SCHEMAS["foxglove.PoseInFrame"])
        m.add_many(ch, t, {
            "timestamp": _STAMP_SKELETON, "frame_id": "world",
            "pose": {"position": dict(zip("xyz", [_SLOT] * 3)),
                     "orientation": dict(zip("xyzw", [_SLOT] * 4))}},
            m.columns(log, f"{group}/position", True)
            + _json_columns(q))


def _timed_group(m: _Messages, log: dict, group: str) -> list[str]:
    """A plain group's messages (one field per signal); its keys."""
    t = np.asarray(log[f"{group}/t"], float)
    signals = _signals(log, group)
    ch = m.channel(f"/{group}", group_schema(group, log))
    skeleton: dict = {"timestamp": _STAMP_SKELETON}
    columns = []
    for s in signals:
        value = np.asarray(log[f"{group}/{s}"])
        skeleton[s] = _slots(value)
        columns += m.columns(log, f"{group}/{s}")
    m.add_many(ch, t, skeleton, columns)
    return [f"{group}/{s}" for s in ("t", *signals)]


def point_cloud(points, t: float, frame_id: str) -> dict:
    """A foxglove.PointCloud message of (N, 3) points (float64 x, y, z)."""
    import base64

    pts = np.ascontiguousarray(np.asarray(points, "<f8").reshape(-1, 3))
    return {
        "timestamp": stamp(t), "frame_id": frame_id,
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "point_stride": 24,
        "fields": [{"name": n, "offset": 8 * i, "type": FLOAT64}
                   for i, n in enumerate("xyz")],
        "data": base64.b64encode(pts.tobytes()).decode("ascii")}


def write_mcap(path, log: dict, *, frames_dir=None, images=None,
               metadata: dict | None = None) -> Path:
    """Writes `log` (a run's ``{"group/signal": array}``) to `path` as
    MCAP (module docstring), with the camera frames saved in `frames_dir`
    and `images` (``{topic: [(t, image), ...]}``, an image being PNG/JPEG
    bytes, a file path or an RGB uint8 array) as foxglove.CompressedImage.
    `metadata` (str -> str) goes into an MCAP metadata record ``uavlab``.
    Returns the path."""
    import base64

    path = Path(path)
    timed = _groups(log)
    starts = [float(np.asarray(log[f"{g}/t"])[0]) for g in timed
              if len(np.asarray(log[f"{g}/t"]))]
    t0 = min(starts) if starts else 0.0
    m = _Messages()
    _transforms(m, log)
    _poses(m, log)
    for key, frame in (("map/points", "world"),
                       ("map/points_M", "slam_map")):
        if key in log and np.asarray(log[key]).size:
            ch = m.channel(f"/{key}", SCHEMAS["foxglove.PointCloud"])
            m.add(ch, t0, point_cloud(log[key], t0, frame))
    all_images = {f"/camera/{prefix}": frames for prefix, frames
                  in saved_frames(frames_dir).items()}
    all_images.update(images or {})
    for topic, frames in all_images.items():
        ch = m.channel(topic, SCHEMAS["foxglove.CompressedImage"])
        for t, image in frames:
            data, fmt = _image_bytes(image)
            m.add(ch, t, {"timestamp": stamp(t), "frame_id": "camera",
                          "data": base64.b64encode(data).decode("ascii"),
                          "format": fmt})
    used = set()
    for group in timed:
        used.update(_timed_group(m, log, group))
    for key in log:
        if key in used or key in ("map/points", "map/points_M"):
            continue
        value = np.asarray(log[key])
        if not (np.issubdtype(value.dtype, np.number)
                or value.dtype == bool):
            continue
        ch = m.channel(f"/{key}", _ARRAY_SCHEMA)
        m.add(ch, t0, {"timestamp": stamp(t0),
                       "shape": list(value.shape),
                       "data": _plain(value.reshape(-1))})
    with open(path, "wb") as stream:
        m.write(stream, metadata)
    return path


def read_mcap(path) -> dict[str, list[tuple[int, dict]]]:
    """``{topic: [(log_time ns, decoded JSON message), ...]}`` (tests,
    quick looks)."""
    from mcap.reader import make_reader

    out: dict[str, list] = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(
                log_time_order=True):
            out.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data)))
    return out


__all__ = ["SCHEMAS", "write_mcap", "read_mcap", "quaternion_from_rpy",
           "body_frames", "estimate_groups", "saved_frames", "point_cloud",
           "stamp"]
