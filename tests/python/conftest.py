"""Fixtures for the DDS interop tests: our echo node as a subprocess, a Cyclone DDS peer.

Everything stays on loopback: the node runs with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`,
and the Cyclone participant is configured for `lo` only, without multicast, with 127.0.0.1
as its one peer. Each test gets its own DDS domain. Every wait is bounded and says what
never came; every child process is stopped on teardown.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cargo_artifacts  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
WAIT_S = 20.0

# Domains 40..219 (the Rust tests use ids outside it; ROS_DOMAIN_ID stops at 232). A
# per-process starting point keeps two concurrent runs on this machine apart; the ids wrap
# inside the range, so any number of tests stays in it.
_DOMAIN_LO, _DOMAIN_SPAN = 40, 180
_domains = (
    _DOMAIN_LO + (os.getpid() % 4 * 45 + i) % _DOMAIN_SPAN for i in itertools.count()
)


def cyclone_config(domain: int) -> str:
    """Cyclone DDS XML for a loopback-only participant on `domain`."""
    return f"""<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="{domain}">
    <General>
      <Interfaces><NetworkInterface name="lo"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>"""


def wait_for(what: str, check, timeout: float = WAIT_S, interval: float = 0.05, tick=None):
    """Calls `tick()` and `check()` until `check()` returns something truthy; fails naming
    `what` after `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if tick is not None:
            tick()
        value = check()
        if value:
            return value
        time.sleep(interval)
    pytest.fail(f"{what} never came within {timeout:.0f} s")


@pytest.fixture(scope="session")
def echo_binary() -> Path:
    """The echo_node example (built with the workspace, see cargo_artifacts)."""
    try:
        return cargo_artifacts.executable("echo_node")
    except RuntimeError as e:
        pytest.fail(str(e))


class NodeProcess:
    """A node binary running as a child process, its stderr collected line by line."""

    def __init__(self, binary: Path, domain: int, args: list[str], extra_env: dict | None = None):
        env = dict(os.environ)
        env.update(
            ROS_DOMAIN_ID=str(domain),
            ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        )
        env.pop("ROS_LOCALHOST_ONLY", None)
        env.update(extra_env or {})
        self.args = [str(binary), *args]
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(
            self.args,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._threads = [
            threading.Thread(target=self._pump, args=(s,), daemon=True)
            for s in (self.proc.stdout, self.proc.stderr)
        ]
        for th in self._threads:
            th.start()

    def _pump(self, stream):
        for line in stream:
            with self._lock:
                self.lines.append(line.rstrip("\n"))

    def output(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def wait_for_line(self, needle: str, timeout: float = WAIT_S) -> str:
        def check():
            with self._lock:
                for line in self.lines:
                    if needle in line:
                        return line
            if self.proc.poll() is not None:
                pytest.fail(
                    f"{self.args[0]} exited with {self.proc.returncode} before logging "
                    f"{needle!r}:\n{self.output()}"
                )
            return None

        return wait_for(f"log line {needle!r} from {Path(self.args[0]).name}", check, timeout)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, then SIGKILL if it does not exit within `timeout`; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        for th in self._threads:
            th.join(timeout=2)
        return self.proc.returncode


@pytest.fixture
def domain() -> int:
    """A DDS domain of this test's own."""
    return next(_domains)


@pytest.fixture
def start_node(echo_binary, domain):
    """Starts the echo node (with extra arguments) on the test's domain; stops it afterwards."""
    started: list[NodeProcess] = []

    def start(*args: str, extra_env: dict | None = None, binary: Path | None = None) -> NodeProcess:
        node = NodeProcess(binary or echo_binary, domain, list(args), extra_env)
        started.append(node)
        return node

    yield start
    for node in started:
        node.stop()


class Peer:
    """A Cyclone DDS participant on loopback, with helpers for our topics' QoS."""

    def __init__(self, domain: int):
        from cyclonedds.domain import Domain, DomainParticipant

        self.domain_id = domain
        self.domain = Domain(domain, cyclone_config(domain))
        self.participant = DomainParticipant(domain)
        self._keep = []

    @staticmethod
    def qos(transient_local: bool = False, depth: int = 10):
        from cyclonedds.core import Policy, Qos
        from cyclonedds.util import duration

        return Qos(
            Policy.Reliability.Reliable(duration(seconds=1)),
            Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
            Policy.History.KeepLast(depth),
            # Plain XCDR1, as ROS 2 and our nodes use it.
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )

    def writer(self, topic: str, data_type, participant=None, **qos):
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        dp = participant or self.participant
        tp = Topic(dp, topic, data_type)
        w = DataWriter(dp, tp, self.qos(**qos))
        self._keep.append((tp, w))
        return w

    def reader(self, topic: str, data_type, **qos):
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        tp = Topic(self.participant, topic, data_type)
        r = DataReader(self.participant, tp, self.qos(**qos))
        self._keep.append((tp, r))
        return r

    def second_participant(self):
        from cyclonedds.domain import DomainParticipant

        dp = DomainParticipant(self.domain_id)
        self._keep.append(dp)
        return dp


@pytest.fixture
def peer(domain) -> Peer:
    return Peer(domain)


def take_raw(reader, n: int = 64) -> list[bytes]:
    """The serialized samples waiting in `reader` (header included), taken."""
    from cyclonedds._clayer import ddspy_take
    from cyclonedds.core import InstanceState, SampleState, ViewState

    ret = ddspy_take(reader._ref, SampleState.Any | ViewState.Any | InstanceState.Any, n)
    if isinstance(ret, int):
        raise RuntimeError(f"ddspy_take failed with {ret}")
    return [bytes(data) for data, info in ret if info.valid_data]
