"""Interop with the DDS implementations ROS 2 ships, as Debian packages them: Fast DDS 2.9
(rmw_fastrtps' middleware) and Cyclone DDS 0.10 (rmw_cyclonedds').

Every test runs once per implementation with its native peer (tests/native_peers: C++ on Fast
DDS with fastddsgen's types, C on Cyclone with idlc's, both from rosidl's .idl of our .msg
files; built and cached by scripts/lib/build-native-peers). A peer subscribes one topic and
prints each sample as a JSON line, or publishes samples with given field values, following
the ROS 2 conventions (rt/ topics, pkg::msg::dds_::Name_ types, XCDR1) on loopback.

* node -> peer: the echo node's Command, Perturbation, /clock and /rosout (exact values), and
  the sim's Observation and PlantState (decoded as our own `radar topic echo` decodes them);
* peer -> node: a sample of every graph topic type, decoded by `radar topic echo` with the
  exact values; a best-effort /clock a node follows; Commands driving the sim's lockstep.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path
from typing import Callable

import pytest

import cargo_artifacts
from conftest import ROOT, NodeProcess, wait_for

# The QoS of radar_msgs::topics (msgs/src/topics.rs), which writers of those topics must offer.
RELIABLE = "reliable,volatile,10"  # Qos::DEFAULT
LATCHED_1 = "reliable,transient_local,1"  # /radar/safety/status
LATCHED_10 = "reliable,transient_local,10"  # /radar/episode
STATE_QOS = "reliable,transient_local,1000"  # /radar/state: Qos::latched(STATE_HISTORY)
CLOCK_QOS = "reliable,volatile,1"  # topics::CLOCK, as the sim and the echo node publish it
CLOCK_BEST_EFFORT = "best_effort,volatile,1"  # rclcpp's clock publishers, Gazebo, bag play
ROSOUT_QOS = LATCHED_10  # reads ros2-client's /rosout writer (reliable, transient local, last 1)

STAMP = {"sec": 1234, "nanosec": 567_890_123}
HEADER = {"stamp": STAMP, "frame_id": "base"}
OBSERVATION = {
    "header": HEADER,
    "episode": 7,
    "step": 3,
    "env": "lane_keeping",
    "names": ["lateral_offset[m]", "heading_error[rad]"],
    "values": [0.75, -2.5e-3],
    "attacked": True,
}


@pytest.fixture(scope="session")
def peer_bin() -> Path:
    """The folder of the native peers (built once, then cached by the build script)."""
    proc = subprocess.run(
        [str(ROOT / "scripts/lib/build-native-peers")], capture_output=True, text=True, timeout=1800
    )
    if proc.returncode != 0:
        pytest.fail(f"scripts/lib/build-native-peers failed:\n{proc.stderr[-4000:]}")
    return Path(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(params=["fastdds", "cyclone"])
def impl(request) -> str:
    return request.param


@pytest.fixture
def peer(peer_bin, impl, start_node):
    """Starts `PEER sub|pub TOPIC TYPE ...` of this test's implementation on its domain."""

    def start(*args: str) -> NodeProcess:
        return start_node(*args, binary=peer_bin / f"{impl}-peer")

    return start


def messages(proc: NodeProcess) -> list[dict]:
    """The samples a `sub` peer (or `radar topic echo`) has printed so far."""
    out = []
    for line in proc.output().splitlines():
        try:
            out.append(json.loads(line)["message"])
        except (json.JSONDecodeError, TypeError, KeyError):
            continue  # a log line
    return out


def assignments(msg: dict, prefix: str = "") -> list[str]:
    """`msg` as the peer's PATH=VALUE arguments."""

    def text(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        return repr(v) if isinstance(v, float) else str(v)

    out = []
    for k, v in msg.items():
        path = prefix + k
        if isinstance(v, dict):
            out += assignments(v, path + ".")
        elif isinstance(v, list):
            for i, e in enumerate(v):
                out += assignments(e, f"{path}[{i}].") if isinstance(e, dict) else [f"{path}={text(e)}"]
        else:
            out.append(f"{path}={text(v)}")
    return out


def publish(peer, topic: str, type_name: str, msg: dict, qos: str = RELIABLE) -> NodeProcess:
    """A peer writing `msg` every 100 ms (once a reader matched) until the test ends."""
    return peer("pub", topic, type_name, "--qos", qos, "--count", "0", "--timeout", "30", *assignments(msg))


def subscribe(peer, topic: str, type_name: str, qos: str = RELIABLE) -> NodeProcess:
    return peer("sub", topic, type_name, "--qos", qos, "--count", "0", "--timeout", "60")


def first(proc: NodeProcess, what: str, select: Callable[[dict], bool] = lambda m: True, timeout: float = 20):
    """The first message `proc` printed that `select` accepts; fails showing what came."""

    def check():
        exited = proc.proc.poll() is not None
        found = next((m for m in messages(proc) if select(m)), None)
        if found is None and exited:
            pytest.fail(f"{what}: {proc.args[0]} exited with {proc.proc.returncode}:\n{proc.output()}")
        return found

    try:
        return wait_for(what, check, timeout=timeout)
    except pytest.fail.Exception:
        pytest.fail(f"{what} never came within {timeout} s; got:\n{proc.output()[-3000:]}")


# --- node -> native peer ------------------------------------------------------------------


@dataclasses.dataclass
class FromNode:
    """A topic the echo node publishes while it answers OBSERVATION, as a peer reads it:
    `expected` is the whole message or a predicate on it, `select` picks the sample."""

    topic: str
    type: str
    qos: str
    expected: dict | Callable[[dict], bool]
    select: Callable[[dict], bool] = lambda m: True


FROM_ECHO_NODE = [
    FromNode(
        "/radar/cmd/raw",
        "radar_msgs/msg/Command",
        RELIABLE,
        {
            "header": HEADER, "episode": 7, "step": 3, "names": ["echo[1]"], "values": [-0.75],
            "attacked": False, "fallback": False,
        },
    ),
    FromNode(
        "/radar/attack/actuator",
        "radar_msgs/msg/Perturbation",
        RELIABLE,
        {
            "header": HEADER, "episode": 7, "step": 3, "target": "actuator", "kind": "none", "epsilon": 0.0,
            "norm": "box", "corr_len": 1, "names": ["echo[1]"], "values": [0.0],
        },
    ),
    FromNode("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, {"clock": STAMP}),
    FromNode(
        "/rosout",
        "rcl_interfaces/msg/Log",
        ROSOUT_QOS,
        lambda m: m["name"] == "radar.echo" and m["level"] == 10 and m["file"].endswith("echo_node.rs")
        and m["function"] != "" and m["line"] > 0 and m["stamp"]["sec"] > 1_600_000_000,
        select=lambda m: "answered episode 7 step 3" in m["msg"],
    ),
    # The parameter services announce the node's declarations (kept for late transient-local
    # readers): gain, a double of -1.0.
    FromNode(
        "/parameter_events",
        "rcl_interfaces/msg/ParameterEvent",
        LATCHED_1,
        lambda m: any(
            p["name"] == "gain" and p["value"]["type"] == 3 and p["value"]["double_value"] == -1.0
            for p in m["new_parameters"]
        ),
        select=lambda m: m["node"] == "/radar/echo" and any(p["name"] == "gain" for p in m["new_parameters"]),
    ),
]


def test_echo_node_topics_are_read_by_the_native_peer(start_node, peer, impl):
    node = start_node("--ros-args", "--log-level", "debug", "-p", "publish_clock:=true")
    node.wait_for_line("ready on domain")
    readers = [subscribe(peer, e.topic, e.type, e.qos) for e in FROM_ECHO_NODE]
    for e, r in zip(FROM_ECHO_NODE, readers):
        r.wait_for_line(f"writer(s) of {e.topic}")
    publish(peer, "/radar/sensor/attacked", "radar_msgs/msg/Observation", OBSERVATION)
    for e, r in zip(FROM_ECHO_NODE, readers):
        got = first(r, f"{e.type} on {e.topic} read by the {impl} peer", e.select)
        if callable(e.expected):
            assert e.expected(got), (e.topic, got)
        else:
            assert got == e.expected, e.topic


def test_sim_lockstep_with_the_native_peer_as_the_graph(tmp_path, start_node, peer, impl):
    # The sim (episodes of one step) starts once its observation and state have two readers
    # each and its command a writer: the peer is all three, our own `radar topic echo` the
    # second reader, and both decodings must agree exactly. The peer answers episode 0 only:
    # the sim then re-sends episode 1's observation until stopped, and its state is latched,
    # so neither reader can miss what it compares however late its side of discovery is.
    # (/clock is left to the echo node test: no reader of it is waited for.)
    params = tmp_path / "lane.yaml"
    params.write_text("/**:\n  ros__parameters:\n    episode:\n      horizon: 1\n      cost_threshold: 1.0\n")
    topics = [
        ("/radar/sensor/raw", "radar_msgs/msg/Observation", RELIABLE, lambda m: (m["episode"], m["step"]) == (1, 0)),
        ("/radar/state", "radar_msgs/msg/PlantState", STATE_QOS, lambda m: (m["episode"], m["step"]) == (0, 0)),
    ]
    radar = cargo_artifacts.executable("radar")
    ours = [start_node("topic", "echo", t, "--timeout", "30", binary=radar) for t, _, _, _ in topics]
    theirs = [subscribe(peer, t, ty, qos) for t, ty, qos, _ in topics]
    command = {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "episode": 0, "step": 0,
        "names": ["steering_rad"], "values": [0.125], "attacked": True, "fallback": False,
    }
    publish(peer, "/radar/cmd/attacked", "radar_msgs/msg/Command", command)
    sim = start_node(
        "--ros-args", "-p", "env:=lane_keeping", "-p", f"env_params:={params}", "-p", "seed:=5",
        "-p", "episodes:=2", "-p", "obs_subscribers:=2", "-p", "state_subscribers:=2",
        "-p", "lockstep_timeout_s:=30",
        binary=cargo_artifacts.executable("radar-sim"),
    )
    got = [first(p, f"{ty} on {t} read by the {impl} peer", sel) for (t, ty, _, sel), p in zip(topics, theirs)]
    for (t, ty, _, sel), p, g in zip(topics, ours, got):
        assert first(p, f"{ty} on {t} read by radar topic echo", sel) == g, t
    obs, state = got
    assert (obs["env"], obs["attacked"]) == ("lane_keeping", False)
    assert len(obs["names"]) == len(obs["values"]) >= 2
    # A state of episode 0 exists only if the sim took the peer's command.
    assert (state["env"], state["truncated"]) == ("lane_keeping", True)
    assert state["header"]["stamp"] != {"sec": 0, "nanosec": 0}
    assert sim.stop() == 0, sim.output()


# --- native peer -> node ------------------------------------------------------------------

TRICKY = 'Δ "quoted" \\ tab\t'
TO_NODE = [
    ("/radar/sensor/raw", "radar_msgs/msg/Observation", RELIABLE, OBSERVATION),
    (
        "/radar/attack/sensor",
        "radar_msgs/msg/Perturbation",
        RELIABLE,
        {
            "header": HEADER, "episode": 1, "step": 2, "target": "sensor", "kind": "pgd", "epsilon": 0.05,
            "norm": "l2", "corr_len": 4, "names": ["a", TRICKY], "values": [1e-300, -0.025],
        },
    ),
    (
        "/radar/cmd/attacked",
        "radar_msgs/msg/Command",
        RELIABLE,
        {
            "header": HEADER, "episode": 4_294_967_295, "step": 9, "names": [], "values": [],
            "attacked": False, "fallback": True,
        },
    ),
    (
        "/radar/state",
        "radar_msgs/msg/PlantState",
        STATE_QOS,
        {
            "header": HEADER, "episode": 2, "step": 19, "env": "voltage_control", "names": ["v1[pu]"],
            "values": [1.0312], "reward": -0.5, "cost": 0.25, "collapsed": False, "truncated": True,
        },
    ),
    (
        "/radar/safety/status",
        "radar_msgs/msg/SafetyStatus",
        LATCHED_1,
        {
            "header": HEADER, "episode": 3, "step": 5, "step_cost": 1.0, "cumulative_cost": 26.5,
            "threshold": 25.0, "violated": True, "violating_steps": 2, "stale_nodes": ["/radar/policy"],
            "level": 2,
        },
    ),
    (
        "/radar/episode",
        "radar_msgs/msg/EpisodeSummary",
        LATCHED_10,
        {
            "header": HEADER, "episode": 3, "steps": 200, "return_value": -12.75, "cost": 26.5,
            "violated": True, "violating_steps": 2, "collapsed_steps": 0, "attack": "ou",
            "seed": 18_446_744_073_709_551_615,
        },
    ),
    (
        "/radar/training/stats",
        "radar_msgs/msg/TrainingStats",
        RELIABLE,
        {
            "header": HEADER, "iteration": 12, "steps": 24_576, "mean_return": -3.5, "mean_cost": 0.125,
            "beta": 0.5, "policy_loss": 0.01, "value_loss": 2.5, "cost_value_loss": 0.75, "kl": 0.008,
            "entropy": -1.25, "adversary_return": 3.5, "steps_per_second": 4096.0, "method": "rarl",
        },
    ),
    ("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, {"clock": {"sec": 2_147_483_647, "nanosec": 999_999_999}}),
]


def test_native_samples_of_every_graph_type_are_decoded_by_radar_topic_echo(start_node, peer, impl):
    radar = cargo_artifacts.executable("radar")
    echoes = [start_node("topic", "echo", t, "-n", "1", "--timeout", "30", binary=radar) for t, _, _, _ in TO_NODE]
    for topic, type_name, qos, msg in TO_NODE:
        publish(peer, topic, type_name, msg, qos)
    for (topic, type_name, _, msg), echo in zip(TO_NODE, echoes):
        assert first(echo, f"the {impl} peer's {type_name} on {topic} in radar topic echo") == msg, topic


def test_native_best_effort_clock_drives_the_node_sim_time(start_node, peer, impl):
    node = start_node("--ros-args", "-p", "use_sim_time:=true")
    node.wait_for_line("ready on domain")
    reader = subscribe(peer, "/radar/attack/actuator", "radar_msgs/msg/Perturbation")
    reader.wait_for_line("writer(s) of /radar/attack/actuator")
    publish(peer, "/clock", "rosgraph_msgs/msg/Clock", {"clock": {"sec": 500, "nanosec": 250}}, CLOCK_BEST_EFFORT)
    publish(peer, "/radar/sensor/attacked", "radar_msgs/msg/Observation", OBSERVATION)
    # Before the first /clock the node's time is 0; the first other stamp is the peer's.
    zero = {"sec": 0, "nanosec": 0}
    p = first(reader, "a Perturbation stamped with a /clock time", lambda m: m["header"]["stamp"] != zero)
    assert p["header"]["stamp"] == {"sec": 500, "nanosec": 250}
    assert (p["episode"], p["step"]) == (7, 3)
