"""The five-node RADAR graph in lockstep, watched by a Cyclone DDS peer.

Runs sim, sensor_attack, policy, actuator_attack and safety_monitor as child processes on
loopback (their own DDS domain) for two short lane-keeping episodes under a `random` actuator
attack, and reads `/radar/attack/actuator` (DDS `rt/radar/attack/actuator`) with Cyclone,
decoding each Perturbation: what `ros2 topic echo /radar/attack/actuator` would show.
The policy is a tiny linear one written here (policy.json + policy.safetensors).
"""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import pytest

import cargo_artifacts
import radar_idl as msg
from conftest import ROOT, NodeProcess, take_raw, wait_for

HORIZON = 20
EPISODES = 2
EPSILON = 0.1
NODES = [
    ("safety_monitor", "radar-safety-monitor-node", "radar-safety-monitor"),
    ("policy", "radar-policy-node", "radar-policy"),
    ("actuator_attack", "radar-actuator-attack-node", "radar-actuator-attack"),
    ("sensor_attack", "radar-sensor-attack-node", "radar-sensor-attack"),
    ("sim", "radar-sim-node", "radar-sim"),
]


@pytest.fixture(scope="session")
def node_binaries() -> dict[str, Path]:
    """The five node binaries (built with the workspace, see cargo_artifacts): name → executable."""
    try:
        return {b: cargo_artifacts.executable(b) for _, _, b in NODES}
    except RuntimeError as e:
        pytest.fail(str(e))


def write_policy(d: Path) -> Path:
    """A linear tanh policy for lane keeping (3 observations, 1 action in [-0.5, 0.5])."""
    d.mkdir(parents=True, exist_ok=True)
    tensors = {"pi.mean.bias": ([1], [0.0]), "pi.mean.weight": ([1, 3], [-0.3, -0.5, 0.0])}
    header, data, off = {"__metadata__": {"format": "pt"}}, b"", 0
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
        "format": "radar-policy-v1",
        "env": "lane_keeping",
        "method": "linear_test",
        "obs_dim": 3,
        "act_dim": 1,
        "obs_norm": {"mean": [0.0, 0.0, 0.0], "std": [1.0, 1.0, 1.0], "clip": 10.0},
        "action_low": [-0.5],
        "action_high": [0.5],
        "layers": [{"weight": "pi.mean.weight", "bias": "pi.mean.bias", "activation": "tanh"}],
        "smoothing": None,
        "seed": 0,
        "steps": 0,
        "config": {},
        "commit": "",
        "metrics": {},
    }
    (d / "policy.json").write_text(json.dumps(meta))
    return d / "policy.json"


def test_graph_actuator_perturbations_echo(node_binaries, domain, peer, tmp_path):
    policy = write_policy(tmp_path / "policy")
    lane = tmp_path / "lane.yaml"
    lane.write_text(f"/**:\n  ros__parameters:\n    episode:\n      horizon: {HORIZON}\n")
    reader = peer.reader("rt/radar/attack/actuator", msg.Perturbation, depth=1000)
    env = ["-p", "env:=lane_keeping", "-p", f"env_params:={lane}"]
    attack = [*env, "-p", "kind:=random", "-p", f"epsilon:={EPSILON}", "-p", "seed:=3"]
    args = {
        "safety_monitor": [*env, "-p", "attack:=random", "-p", "seed:=3"],
        "policy": ["-p", f"policy:={policy}", "-p", "env:=lane_keeping"],
        "actuator_attack": attack,
        "sensor_attack": attack,
        "sim": [*env, "-p", "seed:=3", "-p", f"episodes:={EPISODES}"],
    }
    started: list[NodeProcess] = []
    try:
        for name, _, binary in NODES:
            if name == "sim":
                # The Cyclone reader must match the actuator attack's writer before step 0.
                wait_for(
                    "the actuator attack's Perturbation writer",
                    lambda: len(reader.get_matched_publications()) >= 1,
                )
            started.append(NodeProcess(node_binaries[binary], domain, ["--ros-args", *args[name]]))
        sim = started[-1]
        got: dict[tuple[int, int], object] = {}

        def check():
            for raw in take_raw(reader):
                p = msg.Perturbation.deserialize(raw)
                got[(p.episode, p.step)] = p
            for n in started[:-1]:
                if n.proc.poll() is not None:
                    pytest.fail(f"{n.args[0]} exited with {n.proc.returncode}:\n{n.output()}")
            return len(got) >= EPISODES * HORIZON

        wait_for(f"{EPISODES * HORIZON} Perturbations on /radar/attack/actuator", check, timeout=60)
        assert sorted(got) == [(e, k) for e in range(EPISODES) for k in range(HORIZON)]
        for p in got.values():
            assert p.target == "actuator"
            assert p.kind == "random"
            assert p.epsilon == EPSILON
            assert p.norm == "box"
            assert p.corr_len == 1
            assert p.names == ["steering_rad"]
            assert len(p.values) == 1 and abs(p.values[0]) <= EPSILON + 1e-12
        assert len({p.values[0] for p in got.values()}) > 1, "a fresh perturbation every step"
        deadline = time.monotonic() + 20
        while sim.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sim.proc.returncode == 0, sim.output()
    finally:
        for n in reversed(started):
            n.stop()
    for n in started[:-1]:
        assert n.proc.returncode == 0, f"{n.args[0]}:\n{n.output()}"
