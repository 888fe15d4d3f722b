"""A bag written by `rosbags` (Python) replays through `radar replay` and reaches our nodes.

rosbags' Writer (MCAP storage, metadata version 9) records Observations on
/radar/sensor/attacked, with radar_msgs' `.msg` files registered in its typestore, plus a
std_msgs/msg/String topic outside radar_msgs' registry. `radar replay` publishes the bag on
the test's own DDS domain; our policy node (`radar-policy`, a linear policy written here)
answers each observation with a Command on /radar/cmd/raw, which a Cyclone DDS peer reads.
Checked: one command per recorded observation, with its episode, step and stamp, and the
policy's value; the foreign topic is skipped with its type named; the replay's report.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import cargo_artifacts

import radar_idl as msg
from conftest import ROOT, NodeProcess, take_raw, wait_for

N = 30
STEP_NS = 20_000_000
MSG_DIR = ROOT / "msgs" / "radar_msgs" / "msg"
WEIGHT = [0.5, -0.25]
BIAS = 0.125


@pytest.fixture(scope="session")
def binaries() -> dict[str, Path]:
    """`radar` and `radar-policy` (built with the workspace, see cargo_artifacts)."""
    try:
        return {b: cargo_artifacts.executable(b) for b in ("radar", "radar-policy")}
    except RuntimeError as e:
        pytest.fail(str(e))


def write_policy(d: Path) -> Path:
    """A linear policy: action = clip(0.5 o0 - 0.25 o1 + 0.125, -1, 1), exact in f32."""
    d.mkdir(parents=True, exist_ok=True)
    tensors = {"pi.mean.bias": ([1], [BIAS]), "pi.mean.weight": ([1, 2], WEIGHT)}
    header, data, off = {}, b"", 0
    for name in sorted(tensors):
        shape, vals = tensors[name]
        raw = struct.pack(f"<{len(vals)}f", *vals)
        header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [off, off + len(raw)]}
        data += raw
        off += len(raw)
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    (d / "policy.safetensors").write_bytes(struct.pack("<Q", len(h)) + h + data)
    meta = {
        "format": "radar-policy-v1", "env": "replay_test", "method": "linear_test",
        "obs_dim": 2, "act_dim": 1,
        "obs_norm": {"mean": [0.0, 0.0], "std": [1.0, 1.0], "clip": 10.0},
        "action_low": [-1.0], "action_high": [1.0],
        "layers": [{"weight": "pi.mean.weight", "bias": "pi.mean.bias", "activation": "identity"}],
        "smoothing": None, "seed": 0, "steps": 0, "config": {}, "commit": "", "metrics": {},
    }
    (d / "policy.json").write_text(json.dumps(meta))
    return d / "policy.json"


def observation_values(i: int) -> list[float]:
    return [0.25 * i - 2.0, 0.5]


def expected_action(i: int) -> float:
    o = observation_values(i)
    return min(1.0, max(-1.0, WEIGHT[0] * o[0] + WEIGHT[1] * o[1] + BIAS))


def write_rosbags_bag(bag: Path) -> None:
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"radar_msgs/msg/{f.stem}"))
    ts.register(types)
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    Obs, String = ts.types["radar_msgs/msg/Observation"], ts.types["std_msgs/msg/String"]
    never = QosTime(sec=9223372036, nsec=854775807)
    qos = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, never, never,
              QosLiveliness.AUTOMATIC, never, False)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        obs = writer.add_connection("/radar/sensor/attacked", "radar_msgs/msg/Observation", typestore=ts,
                                    offered_qos_profiles=[qos])
        chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts, offered_qos_profiles=[qos])
        for i in range(N):
            t = 1_700_000_000_000_000_000 + i * STEP_NS
            m = Obs(header=Header(stamp=Time(sec=100 + i, nanosec=7 * i), frame_id="rosbags"), episode=3, step=i,
                    env="replay_test", names=["a", "b"], values=np.array(observation_values(i)), attacked=True)
            writer.write(obs, t, bytes(ts.serialize_cdr(m, "radar_msgs/msg/Observation")))
            writer.write(chatter, t + 1, bytes(ts.serialize_cdr(String(data=f"hello {i}"), "std_msgs/msg/String")))


def test_rosbags_bag_replays_into_our_policy_node(binaries, domain, peer, tmp_path):
    bag = tmp_path / "rosbags_obs"
    write_rosbags_bag(bag)
    policy = write_policy(tmp_path / "policy")
    reader = peer.reader("rt/radar/cmd/raw", msg.Command, depth=1000)
    node = NodeProcess(binaries["radar-policy"], domain, ["--ros-args", "-p", f"policy:={policy}"])
    try:
        wait_for("the policy node's Command writer", lambda: len(reader.get_matched_publications()) >= 1)
        # The policy node starts taking observations once it sees our reader too.
        time.sleep(1.0)
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        env.pop("ROS_LOCALHOST_ONLY", None)
        env["LD_LIBRARY_PATH"] = f"{ROOT / '.libtorch' / 'lib'}:{env.get('LD_LIBRARY_PATH', '')}"
        report_path = tmp_path / "play.json"
        done = subprocess.run(
            [str(binaries["radar"]), "replay", str(bag), "--wait-for-subscribers", "20", "--json", str(report_path)],
            env=env, capture_output=True, text=True, timeout=120, check=False,
        )
        assert done.returncode == 0, done.stderr
        assert "not replaying /chatter: type std_msgs/msg/String is not one of radar_msgs' registry" in done.stderr
        assert "no subscriber after" not in done.stderr, done.stderr
        assert "messages/s" in done.stdout
        report = json.loads(report_path.read_text())
        assert report["messages"] == N and report["topics"] == {"/radar/sensor/attacked": N}, report
        assert "/chatter" in report["skipped"], report

        got: dict[int, object] = {}

        def check():
            for raw in take_raw(reader):
                c = msg.Command.deserialize(raw)
                got[c.step] = c
            if node.proc.poll() is not None:
                pytest.fail(f"radar-policy exited with {node.proc.returncode}:\n{node.output()}")
            return len(got) >= N

        wait_for(f"{N} Commands on /radar/cmd/raw", check)
        time.sleep(0.3)
        check()
    finally:
        node.stop()
    assert sorted(got) == list(range(N)), sorted(got)
    for i, c in got.items():
        assert c.episode == 3
        assert (c.header.stamp.sec, c.header.stamp.nanosec) == (100 + i, 7 * i)
        assert len(c.values) == 1 and c.values[0] == pytest.approx(expected_action(i), abs=1e-12), (i, c.values)
    assert any(c.values[0] == 1.0 for c in got.values()), "some actions are clipped"
