"""DDS Security with Cyclone DDS 0.10 (Debian's libddsc0debian, whose builtin plugins
rmw_cyclonedds loads) on a keystore made by `radar security`: the native Cyclone peer
(tests/native_peers/cyclone_peer.c) configured as rmw_cyclonedds configures it.

* Cyclone accepts the keystore: it validates the enclave's identity against the identity CA,
  the governance and permissions documents' S/MIME signatures against the permissions CA, and
  parses both documents; then it creates the reader its permissions allow.
* Cyclone enforces them: a reader the enclave's permissions do not allow is refused, and a
  permissions document changed after signing is rejected.
* The two authenticate and exchange data both ways: a secure `radar topic echo` reads Cyclone's
  writer, and a secure echo node answers a Cyclone writer's observations with commands a
  Cyclone reader takes. RustDDS 0.15.1 needed the project's fixes for this
  (patches/rustdds-0.15.1: Cyclone sends its algorithm names NUL-terminated and leaves
  optional handshake fields out; a NONE payload token made it reject the endpoint tokens; and
  an initiator's crypto tokens sent right after the final handshake message were lost).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

import cargo_artifacts
from conftest import ROOT, NodeProcess, wait_for

COMMAND = "radar_msgs/msg/Command"


@pytest.fixture(scope="session")
def cyclone_peer() -> Path:
    proc = subprocess.run(
        [str(ROOT / "scripts/lib/build-native-peers")], capture_output=True, text=True, timeout=1800
    )
    if proc.returncode != 0:
        pytest.fail(f"scripts/lib/build-native-peers failed:\n{proc.stderr[-4000:]}")
    return Path(proc.stdout.strip().splitlines()[-1]) / "cyclone-peer"


@pytest.fixture(scope="session")
def radar() -> Path:
    try:
        return cargo_artifacts.executable("radar")
    except RuntimeError as e:
        pytest.fail(str(e))


@pytest.fixture
def keystore(radar, tmp_path) -> Path:
    """A keystore with /radar/cyclone (may read and write /radar/cmd/attacked), /radar/observer
    (may read it) and the enclaves of the echo node's round trip."""
    ks = tmp_path / "keystore"

    def run(*args: str):
        proc = subprocess.run([str(radar), "security", *args], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr

    run("create-keystore", str(ks))
    run(
        "create-enclave",
        str(ks),
        "/radar/cyclone",
        "--publish",
        "/radar/cmd/attacked",
        "--subscribe",
        "/radar/cmd/attacked",
    )
    run("create-enclave", str(ks), "/radar/observer", "--subscribe", "/radar/cmd/attacked")
    # The echo node's round trip: a Cyclone writer of observations, the secure echo node
    # (observations in, commands and perturbations out), a Cyclone reader of the commands.
    run("create-enclave", str(ks), "/radar/cyclone_obs", "--publish", "/radar/sensor/attacked")
    run("create-enclave", str(ks), "/radar/cyclone_cmd", "--subscribe", "/radar/cmd/raw")
    run(
        "create-enclave",
        str(ks),
        "/radar/echo",
        "--subscribe",
        "/radar/sensor/attacked",
        "--publish",
        "/radar/cmd/raw",
        "--publish",
        "/radar/attack/actuator",
    )
    return ks


def secure_env(keystore: Path, enclave: str) -> dict:
    return {
        "ROS_SECURITY_ENABLE": "true",
        "ROS_SECURITY_STRATEGY": "Enforce",
        "ROS_SECURITY_KEYSTORE": str(keystore),
        "ROS_SECURITY_ENCLAVE_OVERRIDE": enclave,
    }


def run_peer(cyclone_peer: Path, domain: int, env: dict, *args: str) -> tuple[int, str]:
    node = NodeProcess(cyclone_peer, domain, list(args), env)
    try:
        node.proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        pass
    return node.stop(), node.output()


def test_cyclone_accepts_and_enforces_the_keystore(cyclone_peer, keystore, domain):
    env = secure_env(keystore, "/radar/cyclone")
    # Accepted: the participant and the permitted reader exist (then nothing arrives: exit 3).
    code, out = run_peer(
        cyclone_peer, domain, env, "sub", "/radar/cmd/attacked", COMMAND, "--timeout", "1"
    )
    assert "peer: DDS Security on, enclave /radar/cyclone" in out, out
    assert "peer: reading /radar/cmd/attacked" in out, out
    assert code == 3, out
    # Enforced: a topic the permissions do not name.
    code, out = run_peer(
        cyclone_peer, domain, env, "sub", "/radar/state", "radar_msgs/msg/PlantState", "--timeout", "1"
    )
    assert code == 1, out
    assert "peer: reading" not in out, out
    # A permissions document changed after signing is rejected.
    p7s = keystore / "enclaves/radar/cyclone/permissions.p7s"
    p7s.write_text(p7s.read_text().replace("rt/radar/cmd/attacked", "rt/radar/cmd/attackeX"))
    code, out = run_peer(
        cyclone_peer, domain, env, "sub", "/radar/cmd/attacked", COMMAND, "--timeout", "1"
    )
    assert code == 1, out
    assert "permissions" in out.lower(), out


def test_cyclone_publishes_into_a_secure_rustdds_reader(cyclone_peer, keystore, radar, domain):
    echo = NodeProcess(
        radar,
        domain,
        [
            "topic",
            "echo",
            "/radar/cmd/attacked",
            "-n",
            "1",
            "--timeout",
            "10",
            "--ros-args",
            "--enclave",
            "/radar/observer",
        ],
        {k: v for k, v in secure_env(keystore, "").items() if k != "ROS_SECURITY_ENCLAVE_OVERRIDE"},
    )
    pub = NodeProcess(
        cyclone_peer,
        domain,
        ["pub", "/radar/cmd/attacked", COMMAND, "--count", "0", "--timeout", "10", "step=7"],
        secure_env(keystore, "/radar/cyclone"),
    )
    try:
        wait_for("the secure echo to exit", lambda: echo.proc.poll() is not None, timeout=20)
        lines = [json.loads(l) for l in echo.output().splitlines() if l.startswith("{")]
        assert echo.proc.returncode == 0, echo.output()
        assert lines and lines[0]["message"]["step"] == 7, echo.output()
    finally:
        echo.stop()
        pub.stop()


def test_a_secure_rustdds_node_answers_cyclone_both_ways(
    cyclone_peer, keystore, echo_binary, domain
):
    """Cyclone -> RustDDS -> Cyclone, every hop authenticated and access-controlled: the echo
    node (enclave /radar/echo) answers each observation a Cyclone writer sends with a command
    (the negated first value, the same step) that a second Cyclone participant reads."""
    from test_native_peers import OBSERVATION, assignments, messages

    env = {k: v for k, v in secure_env(keystore, "").items() if k != "ROS_SECURITY_ENCLAVE_OVERRIDE"}
    sub = NodeProcess(
        cyclone_peer,
        domain,
        ["sub", "/radar/cmd/raw", COMMAND, "--count", "1", "--timeout", "30"],
        secure_env(keystore, "/radar/cyclone_cmd"),
    )
    node = NodeProcess(echo_binary, domain, ["--ros-args", "--enclave", "/radar/echo"], env)
    pub = NodeProcess(
        cyclone_peer,
        domain,
        [
            "pub",
            "/radar/sensor/attacked",
            "radar_msgs/msg/Observation",
            "--count",
            "0",
            "--timeout",
            "30",
            *assignments(OBSERVATION),
        ],
        secure_env(keystore, "/radar/cyclone_obs"),
    )
    try:
        wait_for("the Cyclone reader to exit", lambda: sub.proc.poll() is not None, timeout=40)
        got = messages(sub)
        assert sub.proc.returncode == 0 and got, f"{sub.output()}\n--- echo node:\n{node.output()[-3000:]}"
        assert got[0]["step"] == OBSERVATION["step"], got[0]
        assert got[0]["values"] == [-OBSERVATION["values"][0]], got[0]
    finally:
        sub.stop()
        pub.stop()
        node.stop()
