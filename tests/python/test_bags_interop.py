"""Bags written by radar-bags open in independent readers, and the reverse.

* The sample bag (every radar_msgs registry type, split into several files) is written by
  the radar-bags example `write_sample_bag`, then read with rosbags'
  `AnyReader` (types registered from the MCAP schemas, empty typestore), rosbags' rosbag2
  `Reader` (metadata.yaml version 8) and `mcap_ros2.reader.read_ros2_messages`; every
  message is decoded and compared field by field, with the per-topic counts.
* Bags written by rosbags' `Writer` (MCAP storage, metadata version 8 and 9, chunks plain
  or zstd) are read by the radar-bags example `read_bag`, and every message's
  bytes and decoded fields are compared with what rosbags serialized.
* A bag whose last file is cut short is refused by rosbags, repaired by `read_bag
  --recover` (radar_bags::recover), then read by rosbags.

Self-contained apart from `cargo_artifacts`, which builds the examples once per session with
the workspace (CARGO_TARGET_DIR is honoured). Run with `.venv/bin/python -m pytest tests/python`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import cargo_artifacts

ROOT = Path(__file__).resolve().parents[2]
MSG_DIR = ROOT / "msgs" / "radar_msgs" / "msg"


# --- running the Rust side ---------------------------------------------------------------


def _run(exe: Path, *args: str) -> str:
    """Runs a built example; fails the test with its stderr."""
    cmd = [str(exe), *args]
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"timed out: {' '.join(cmd)}")
    if done.returncode != 0:
        pytest.fail(f"`{' '.join(cmd)}` failed with status {done.returncode}:\n{done.stderr[-6000:]}")
    return done.stdout


@pytest.fixture(scope="session")
def bags_examples() -> dict[str, Path]:
    """radar-bags' examples, built with the workspace (see cargo_artifacts)."""
    try:
        return {n: cargo_artifacts.executable(n) for n in ("write_sample_bag", "read_bag")}
    except RuntimeError as e:
        pytest.fail(str(e))


def write_sample_bag(bags_examples, bag: Path, *args: str) -> list[dict]:
    out = _run(bags_examples["write_sample_bag"], str(bag), *args)
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def read_bag(bags_examples, bag: Path, mode: str | None = None) -> list[dict]:
    args = [mode, str(bag)] if mode else [str(bag)]
    out = _run(bags_examples["read_bag"], *args)
    return [json.loads(line) for line in out.splitlines() if line.strip()]


# --- comparing messages ------------------------------------------------------------------


def to_plain(value):
    """A decoded message (rosbags dataclass or mcap_ros2 dynamic object) as JSON-like data."""
    if isinstance(value, np.ndarray):
        return [to_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: to_plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith("__") and not f.name.isupper()  # constants are not fields
        }
    slots = getattr(type(value), "__slots__", None)
    if slots and not isinstance(value, (str, bytes)):
        return {
            name: to_plain(getattr(value, name))
            for name in slots
            if not name.startswith("_") and not name.isupper()
        }
    return value


def assert_same(got, want, path: str = "message") -> None:
    """Field-by-field equality; floats within float32 rounding."""
    if isinstance(want, dict):
        assert isinstance(got, dict), f"{path}: expected a message, got {got!r}"
        assert set(got) == set(want), f"{path}: fields {sorted(got)} != {sorted(want)}"
        for key in want:
            assert_same(got[key], want[key], f"{path}.{key}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{path}: {got!r} != {want!r}"
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same(g, w, f"{path}[{i}]")
    elif isinstance(want, bool) or isinstance(got, bool):
        assert bool(got) == bool(want) and isinstance(got, (bool, int)), f"{path}: {got!r} != {want!r}"
    elif isinstance(want, float) or isinstance(got, float):
        assert math.isclose(float(got), float(want), rel_tol=1e-6, abs_tol=1e-9), f"{path}: {got!r} != {want!r}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


def counts(messages) -> dict[str, int]:
    out: dict[str, int] = {}
    for m in messages:
        out[m["topic"]] = out.get(m["topic"], 0) + 1
    return out


# --- our bags in other readers -----------------------------------------------------------


@pytest.fixture(scope="module")
def bags_sample(tmp_path_factory, bags_examples):
    """The sample bag, split into several files by a small --max-bag-size."""
    bag = tmp_path_factory.mktemp("bags") / "sample"
    expected = write_sample_bag(bags_examples, bag, "--steps", "30", "--max-bag-size", "12000", "--chunk-size", "4096")
    assert len(list(bag.glob("*.mcap"))) >= 2, "the sample bag should split into several files"
    return bag, expected


def test_bags_sample_anyreader_decodes_every_message(bags_sample):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag, expected = bags_sample
    typestore = get_typestore(Stores.EMPTY)  # every type comes from the bag's schemas
    got = []
    with AnyReader([bag], default_typestore=typestore) as reader:
        assert reader.message_count == len(expected)
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {m["topic"]: m["type"] for m in expected}
        for connection, timestamp, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            got.append({"topic": connection.topic, "type": connection.msgtype, "log_time": timestamp, "message": to_plain(message)})
    assert counts(got) == counts(expected)
    got.sort(key=lambda m: (m["log_time"], m["topic"]))
    want = sorted(expected, key=lambda m: (m["log_time"], m["topic"]))
    for g, w in zip(got, want):
        assert (g["topic"], g["type"], g["log_time"]) == (w["topic"], w["type"], w["log_time"])
        assert_same(g["message"], w["message"], f"{w['topic']}@{w['log_time']}")
    all_types = {m["type"] for m in expected}
    assert {"radar_msgs/msg/Observation", "rosgraph_msgs/msg/Clock", "std_msgs/msg/Float64MultiArray"} <= all_types


def test_bags_sample_metadata_reads_in_rosbags_rosbag2_reader(bags_sample):
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2 import Reader

    bag, expected = bags_sample
    with Reader(bag) as reader:
        assert reader.message_count == len(expected)
        assert reader.ros_distro == "jazzy"
        assert reader.compression_mode is None or reader.compression_mode == ""
        assert reader.start_time == min(m["log_time"] for m in expected)
        by_topic = {c.topic: c for c in reader.connections}
        assert {t: c.msgcount for t, c in by_topic.items()} == counts(expected)
        latched = by_topic["/radar/safety/status"].ext.offered_qos_profiles[0]
        assert latched.reliability == QosReliability.RELIABLE
        assert latched.durability == QosDurability.TRANSIENT_LOCAL
        assert latched.depth == 1
        state_qos = by_topic["/radar/state"].ext.offered_qos_profiles[0]
        assert state_qos.durability == QosDurability.TRANSIENT_LOCAL
        assert state_qos.depth == 1000
        assert by_topic["/radar/sensor/raw"].ext.offered_qos_profiles[0].durability == QosDurability.VOLATILE
        assert all(c.ext.serialization_format == "cdr" for c in reader.connections)
        n = sum(1 for _ in reader.messages())
    assert n == len(expected)


def test_bags_sample_mcap_ros2_decodes_every_file(bags_sample):
    from mcap_ros2.reader import read_ros2_messages

    bag, expected = bags_sample
    got = []
    for path in sorted(bag.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1])):
        for m in read_ros2_messages(str(path)):
            assert m.schema.encoding == "ros2msg" and m.channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in m.channel.metadata
            got.append({
                "topic": m.channel.topic,
                "type": m.schema.name,
                "log_time": m.log_time_ns,
                "publish_time": m.publish_time_ns,
                "message": to_plain(m.ros_msg),
            })
    assert len(got) == len(expected)
    assert counts(got) == counts(expected)
    for g, w in zip(got, expected):  # file order is log-time order here
        assert (g["topic"], g["type"], g["log_time"], g["publish_time"]) == (w["topic"], w["type"], w["log_time"], w["publish_time"])
        assert_same(g["message"], w["message"], f"{w['topic']}@{w['log_time']}")


def test_bags_mcap_library_sees_ros2_profile_and_summary(bags_sample):
    from mcap.reader import make_reader

    bag, _ = bags_sample
    first = sorted(bag.glob("*.mcap"))[0]
    with open(first, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        names = {m.name for m in reader.iter_metadata()}
        assert names == {"rosbag2"}


# --- rosbags' bags in our reader ---------------------------------------------------------


def radar_typestore():
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for msg in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(msg.read_text(), f"radar_msgs/msg/{msg.stem}"))
    typestore.register(types)
    return typestore


def rosbags_messages(ts):
    """(topic, type, message) triples of several radar and standard types."""
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Obs = ts.types["radar_msgs/msg/Observation"]
    State = ts.types["radar_msgs/msg/PlantState"]
    Status = ts.types["radar_msgs/msg/SafetyStatus"]
    Clock = ts.types["rosgraph_msgs/msg/Clock"]
    Array = ts.types["std_msgs/msg/Float64MultiArray"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    out = []
    for i in range(25):
        header = Header(stamp=Time(sec=i, nanosec=1000 * i), frame_id="")
        out.append(("/radar/sensor/raw", "radar_msgs/msg/Observation", Obs(
            header=header, episode=0, step=i, env="lane_keeping", names=["y[m]", "psi[rad]"],
            values=np.array([0.25 * i, -0.5]), attacked=False)))
        out.append(("/radar/state", "radar_msgs/msg/PlantState", State(
            header=header, episode=0, step=i, env="lane_keeping", names=["y[m]"], values=np.array([0.125 * i]),
            reward=-1.5, cost=0.0, collapsed=False, truncated=i == 24)))
        out.append(("/radar/safety/status", "radar_msgs/msg/SafetyStatus", Status(
            header=header, episode=0, step=i, step_cost=0.5, cumulative_cost=0.5 * i, threshold=10.0,
            violated=False, violating_steps=i, stale_nodes=["/policy"] if i % 5 == 0 else [], level=1)))
        out.append(("/clock", "rosgraph_msgs/msg/Clock", Clock(clock=Time(sec=i, nanosec=5))))
        out.append(("/radar/sample/array", "std_msgs/msg/Float64MultiArray", Array(
            layout=Layout(dim=[Dim(label="x", size=2, stride=2)], data_offset=0), data=np.array([1.0, float(i)]))))
    return out


@pytest.mark.parametrize("version,compressed", [(8, False), (9, False), (9, True)])
def test_bags_rosbags_writer_bag_reads_in_radar_bags(tmp_path, bags_examples, version, compressed):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    ts = radar_typestore()
    bag = tmp_path / f"rosbags_v{version}"
    never = QosTime(sec=9223372036, nsec=854775807)
    qos = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, never, never,
              QosLiveliness.AUTOMATIC, never, False)
    written = []
    writer = Writer(bag, version=version, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        connections = {}
        for n, (topic, msgtype, message) in enumerate(rosbags_messages(ts)):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=ts, offered_qos_profiles=[qos])
            data = bytes(ts.serialize_cdr(message, msgtype))
            timestamp = 1_700_000_000_000_000_000 + n * 1_000_000
            writer.write(connections[topic], timestamp, data)
            written.append({"topic": topic, "type": msgtype, "log_time": timestamp, "cdr": data.hex(), "message": to_plain(message)})

    got = read_bag(bags_examples, bag)
    assert len(got) == len(written)
    for g, w in zip(got, written):
        assert (g["topic"], g["type"], g["log_time"]) == (w["topic"], w["type"], w["log_time"])
        assert g["cdr"] == w["cdr"], f"{w['topic']}@{w['log_time']}: payload bytes differ"
        assert_same(g["message"], w["message"], f"{w['topic']}@{w['log_time']}")

    info = read_bag(bags_examples, bag, "--info")[0]
    assert info["message_count"] == len(written)
    assert {t["name"]: t["message_count"] for t in info["topics"]} == counts(written)
    assert info["compression"] == (["zstd"] if compressed else [""])
    report = read_bag(bags_examples, bag, "--verify")[0]
    assert report["problems"] == [] and all(f["problems"] == [] for f in report["files"]), report


def test_bags_recovered_bag_reads_in_rosbags(tmp_path, bags_examples):
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "cut"
    expected = write_sample_bag(bags_examples, bag, "--steps", "40", "--chunk-size", "2048", "--quiet")
    assert expected == []  # --quiet
    from mcap.reader import make_reader

    mcap_file = bag / "cut_0.mcap"
    with open(mcap_file, "rb") as f:
        chunks = sorted(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)
    assert len(chunks) > 4
    with open(mcap_file, "r+b") as f:
        # As a killed recorder leaves it: no summary, no footer, the last chunk cut short.
        f.truncate(chunks[len(chunks) // 2] + 100)
    with pytest.raises(AnyReaderError, match="magic"):
        with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
            list(reader.messages())
    report = read_bag(bags_examples, bag, "--recover")[0]
    assert report["files"][0]["action"] == "rewritten", report
    assert (bag / "cut_0.mcap.damaged").is_file()
    kept = report["message_count"]
    assert 0 < kept < 40 * 16
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        assert reader.message_count == kept
        n = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            n += 1
    assert n == kept
    shutil.rmtree(bag)
