"""log.mcap read back with mcap's reader equals log.npz: one message per
logged sample on each topic, the same values, Foxglove's schemas."""

import base64
import json

import numpy as np
import pytest

from uavlab.mcap_log import (
    SCHEMAS,
    quaternion_from_rpy,
    read_mcap,
    write_mcap,
)


def _schemas(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: (summary.schemas[c.schema_id].name, c.message_encoding,
                      summary.schemas[c.schema_id].encoding)
            for c in summary.channels.values()}


def _same(values, decoded):
    """`decoded` (JSON, null for non-finite) equals the logged `values`."""
    values = np.asarray(values, float)
    got = np.array([np.nan if v is None else v
                    for v in np.ravel(np.array(decoded, dtype=object))],
                   float).reshape(values.shape)
    np.testing.assert_array_equal(got, values)


def _check_against_log(path, log):
    topics = read_mcap(path)
    groups = [k[:-2] for k in log if k.endswith("/t")]
    for g in groups:
        t = log[f"{g}/t"]
        msgs = topics[f"/{g}"]
        assert len(msgs) == len(t), g
        assert [ns for ns, _ in msgs] == [round(x * 1e9) for x in t]
        for key in log:
            group, _, signal = key.rpartition("/")
            if group == g and signal != "t":
                _same(log[key], [m[signal] for _, m in msgs])
    return topics


def test_tracking_run_log_mcap_equals_log_npz(tmp_path):
    from uavlab.runner import load_log, run_scenario

    run_scenario("tracking", duration=1.0, out=tmp_path, plots=False,
                 replay=False, quiet=True,
                 overrides=["estimator=ekf"])
    path = tmp_path / "log.mcap"
    assert path.is_file()
    log = load_log(tmp_path)
    topics = _check_against_log(path, log)
    schemas = _schemas(path)
    assert schemas["/tf/drone"] == ("foxglove.FrameTransform", "json",
                                    "jsonschema")
    assert schemas["/ekf/pose"][0] == "foxglove.PoseInFrame"
    tf = topics["/tf/drone"]
    assert len(tf) == len(log["truth/t"])
    last = tf[-1][1]
    assert last["parent_frame_id"] == "world"
    np.testing.assert_array_equal(
        [last["translation"][a] for a in "xyz"], log["truth/position"][-1])
    np.testing.assert_allclose(
        [last["rotation"][a] for a in "xyzw"],
        quaternion_from_rpy(log["truth/rpy"][-1]))
    assert len(topics["/ekf/pose"]) == len(log["ekf/t"])


def test_hand_built_log_with_map_image_payload(tmp_path):
    n = 50
    t = np.arange(n) * 0.02
    rng = np.random.default_rng(0)
    est_pos = rng.normal(size=(n, 3))
    est_pos[3, 1] = np.nan  # a lost estimate is written as null
    log = {
        "truth/t": t, "truth/position": rng.normal(size=(n, 3)),
        "truth/rpy": rng.normal(size=(n, 3)) * 0.2,
        "follower_truth/t": t, "follower_truth/position": np.ones((n, 3)),
        "follower_truth/rpy": np.zeros((n, 3)),
        "payload_position/t": t[::2],
        "payload_position/position": rng.normal(size=(n // 2, 3)),
        "slam/t": t, "slam/position": est_pos,
        "slam/rpy": np.zeros((n, 3)), "slam/valid": np.ones(n),
        "command/t": t, "command/zdot_d": np.linspace(-1, 1, n),
        "map/points": rng.normal(size=(30, 3)),
        "vision/timings_ms": np.arange(6.0),  # no vision/t: an array
    }
    image = np.zeros((8, 10, 3), np.uint8)
    image[2:4, 3:7] = (255, 0, 0)
    frames = tmp_path / "frames"
    frames.mkdir()
    import cv2

    cv2.imwrite(str(frames / "frame_004.00.png"), image[..., ::-1])
    path = write_mcap(tmp_path / "log.mcap", log, frames_dir=frames,
                      images={"/camera/down": [(0.5, image)]},
                      metadata={"scenario": "hand"})
    topics = _check_against_log(path, log)
    schemas = _schemas(path)
    for topic, name in (("/tf/drone", "foxglove.FrameTransform"),
                        ("/tf/follower", "foxglove.FrameTransform"),
                        ("/tf/payload", "foxglove.FrameTransform"),
                        ("/slam/pose", "foxglove.PoseInFrame"),
                        ("/map/points", "foxglove.PointCloud"),
                        ("/camera/frame", "foxglove.CompressedImage"),
                        ("/camera/down", "foxglove.CompressedImage")):
        assert schemas[topic][0] == name, topic
    assert len(topics["/tf/payload"]) == n // 2
    assert topics["/slam/pose"][3][1]["pose"]["position"]["y"] is None
    cloud = topics["/map/points"][0][1]
    pts = np.frombuffer(base64.b64decode(cloud["data"]), "<f8").reshape(-1, 3)
    np.testing.assert_array_equal(pts, log["map/points"])
    assert cloud["point_stride"] == 24 and cloud["frame_id"] == "world"
    (ns, frame), = topics["/camera/frame"]
    assert ns == 4_000_000_000 and frame["format"] == "png"
    decoded = cv2.imdecode(np.frombuffer(base64.b64decode(frame["data"]),
                                         np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(decoded[..., ::-1], image)
    (_, down), = topics["/camera/down"]
    decoded = cv2.imdecode(np.frombuffer(base64.b64decode(down["data"]),
                                         np.uint8), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(decoded[..., ::-1], image)
    (_, arr), = topics["/vision/timings_ms"]
    assert arr["data"] == list(range(6))


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_schemas_are_json_schema_objects(name):
    schema = SCHEMAS[name]
    assert schema["title"] == name and schema["type"] == "object"
    assert "timestamp" in schema["properties"]
    json.dumps(schema)


def test_quaternion_matches_drake_rpy():
    from pydrake.math import RollPitchYaw

    rpy = [0.3, -0.2, 1.1]
    q = RollPitchYaw(rpy).ToQuaternion()
    np.testing.assert_allclose(quaternion_from_rpy(rpy),
                               [q.x(), q.y(), q.z(), q.w()], atol=1e-12)


def _raw_records(path):
    """(chunk records decompressed, message indexes) of an MCAP file, read
    record by record with mcap's stream reader (CRCs checked)."""
    import zstandard
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader

    chunks, indexes = [], []
    with open(path, "rb") as f:
        for record in StreamReader(f, emit_chunks=True,
                                   validate_crcs=True).records:
            if isinstance(record, Chunk):
                chunks.append(zstandard.decompress(
                    record.data, max_output_size=record.uncompressed_size))
                indexes.append([])
            elif isinstance(record, MessageIndex):
                indexes[-1].append(record)
    return chunks, indexes


@pytest.mark.parametrize("chunk_size", [1 << 20, 2000])
def test_bulk_writer_matches_json_dumps_and_indexes(tmp_path, monkeypatch,
                                                    chunk_size):
    """The bulk-encoded messages are byte for byte json.dumps of their
    decoded value (so Foxglove/PlotJuggler read what they read before);
    every message index entry points at a message with its log time;
    both readers (summary and streaming) see the same messages."""
    import struct

    from mcap.reader import NonSeekingReader, make_reader

    n = 40
    rng = np.random.default_rng(2)
    t = np.arange(n) * 0.25
    log = {"truth/t": t, "truth/position": rng.normal(size=(n, 3)),
           "truth/rpy": rng.normal(size=(n, 3)),
           "c/t": t, "c/flag": rng.normal(size=n) > 0,
           "c/count": np.arange(n), "c/f32": rng.normal(size=(n, 2))
           .astype(np.float32), "c/cube": rng.normal(size=(n, 2, 2)),
           "c/bad": np.where(np.arange(n) % 3, 1.5, np.nan),
           "c/%odd": np.full(n, -0.0)}
    log["truth/position"][5, 0] = np.nan
    monkeypatch.setattr("uavlab.mcap_log.CHUNK_SIZE", chunk_size)
    path = write_mcap(tmp_path / "log.mcap", log)
    _check_against_log(path, log)
    with open(path, "rb") as f:
        seeking = [(c.topic, m.log_time, m.sequence, m.data)
                   for _, c, m in make_reader(f, validate_crcs=True)
                   .iter_messages(log_time_order=True)]
    with open(path, "rb") as f:
        streamed = [(c.topic, m.log_time, m.sequence, m.data)
                    for _, c, m in NonSeekingReader(f, validate_crcs=True)
                    .iter_messages()]
    assert seeking == streamed and len(seeking) == 3 * n
    for _, _, _, data in seeking:
        assert data == json.dumps(json.loads(data),
                                  separators=(",", ":")).encode()
    counts = {}
    for topic, _, seq, _ in seeking:
        assert seq == counts.get(topic, 0)
        counts[topic] = seq + 1
    chunks, indexes = _raw_records(path)
    assert (len(chunks) > 3) == (chunk_size < 10000)
    entries = 0
    for records, chunk_indexes in zip(chunks, indexes):
        for index in chunk_indexes:
            for log_time, offset in index.records:
                opcode, _, channel, _, stamp_ns = struct.unpack_from(
                    "<BQHIQ", records, offset)
                assert (opcode, channel, stamp_ns) == (
                    0x05, index.channel_id, log_time)
                entries += 1
    assert entries == 3 * n
    msgs = read_mcap(path)
    assert msgs["/c"][3][1]["bad"] is None
    assert msgs["/c"][1][1]["flag"] in (0, 1)
    assert msgs["/c"][2][1]["cube"] == log["c/cube"][2].tolist()
    # non-finite numbers are null, as before
    from uavlab.mcap_log import _json_columns

    assert _json_columns(np.array([[np.inf, -np.inf], [np.nan, 2.0]])) == [
        ["null", "null"], ["null", "2.0"]]
