"""The ROS 2 side of Cyclone DDS for the node's adapters: names, QoS, the domain, one
participant whose readers run on one thread.

ROS 2 over DDS (as ``rmw_cyclonedds_cpp``): the ROS topic ``/a/b`` is the DDS topic
``rt/a/b``; QoS as ROS 2's profiles (:data:`QOS`): the default (reliable, keep last 10,
volatile), sensor data (best effort, keep last 5), tf2's (reliable, keep last 100) and its
static ones (transient local: a late reader still gets the frames). A best-effort reader
matches writers of either reliability. The domain is ``ROS_DOMAIN_ID`` (default 0);
Cyclone DDS reads its configuration from ``CYCLONEDDS_URI`` (:func:`loopback_config` keeps
it on one machine). Remapping is ``FROM:=TO`` on ROS names (:class:`Names`), a relative
name resolved in the root namespace.
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from ..errors import ConfigError

__all__ = ["QOS", "WAIT_S", "Bus", "Names", "dds", "domain_id", "loopback_config"]

WAIT_S = 0.1  # the reader thread looks at its stop flag this often [s]
# ROS 2's QoS profiles (rmw_qos_profile_default, _sensor_data; tf2_ros' static ones)
QOS: dict[str, tuple[str, int, str]] = {
    "default": ("reliable", 10, "volatile"),
    "sensor": ("best_effort", 5, "volatile"),
    "static_writer": ("reliable", 1, "transient_local"),
    "static_reader": ("reliable", 100, "transient_local"),
    "tf": ("reliable", 100, "volatile"),
}
MAX_DOMAIN_ID = 232  # the largest id whose RTPS ports fit (ROS 2's own limit)


def dds() -> SimpleNamespace:
    """Cyclone DDS and the IDL messages, or a message naming the extra to install.

    Raises
    ------
    ConfigError
        When ``cyclonedds`` cannot be imported.
    """
    try:  # by name: loaded only when ROS 2 is asked for, as rospy is for ROS 1
        mods = {k: importlib.import_module(f"cyclonedds.{k}") for k in
                ("domain", "topic", "pub", "sub", "core", "qos", "util")}  # fmt: skip
        msg = importlib.import_module("mpcteleop.node.ros2_msgs")
    except ImportError as exc:
        raise ConfigError(
            f"--transport ros2: cannot import cyclonedds ({exc}); install the ros2 extra: "
            "pip install 'mpcteleop[ros2]' (Cyclone DDS, cyclonedds>=11.0)"
        ) from None
    return SimpleNamespace(msg=msg, **mods)


def domain_id(environ: dict[str, str] | None = None) -> int:
    """The DDS domain: ``ROS_DOMAIN_ID`` (0 when unset or empty), as ROS 2 reads it.

    Raises
    ------
    ConfigError
        Naming the variable and its value when it is not an integer in [0, 232].
    """
    text = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise ConfigError(
            f"ROS_DOMAIN_ID: {text!r} is not a domain id (an integer 0..{MAX_DOMAIN_ID})"
        )
    return value


def loopback_config() -> str:
    """A Cyclone DDS configuration (for ``CYCLONEDDS_URI``) that stays on the loopback
    interface: unicast discovery of the participants of this machine only."""
    return (
        "<CycloneDDS><Domain Id='any'><General><Interfaces>"
        "<NetworkInterface name='lo'/></Interfaces><AllowMulticast>false</AllowMulticast>"
        "</General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
        "<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"
        "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
    )


class Names:
    """ROS names to DDS topics, with ``FROM:=TO`` remapping (module notes)."""

    def __init__(self, remaps: list[str]) -> None:
        self.rules: dict[str, str] = {}
        for rule in remaps:
            src, _, dst = rule.partition(":=")
            self.rules[self.absolute(src)] = self.absolute(dst)

    @staticmethod
    def absolute(name: str) -> str:
        """``name`` in the root namespace (``~`` and the node's namespace are not used)."""
        return name if name.startswith("/") else "/" + name

    def topic(self, name: str) -> str:
        """The DDS topic of the ROS name ``name`` after remapping (``rt/...``)."""
        ros = self.absolute(name)
        return "rt" + self.rules.get(ros, ros)


class Bus:
    """One participant: its topics, writers and readers (the readers on one thread)."""

    def __init__(self, d: SimpleNamespace, remaps: list[str]) -> None:
        self.d, self.names = d, Names(remaps)
        self.participant = d.domain.DomainParticipant(domain_id())
        self._topics: dict[str, Any] = {}
        self._readers: list[tuple[Any, type, Callable[[Any], None]]] = []
        self.waitset = d.core.WaitSet(self.participant)
        self.thread: threading.Thread | None = None

    def _qos(self, profile: str) -> Any:
        P = self.d.qos.Policy
        kind, depth, durability = QOS[profile]
        reliability = (
            P.Reliability.Reliable(max_blocking_time=self.d.util.duration(milliseconds=100))
            if kind == "reliable"
            else P.Reliability.BestEffort
        )
        lasting = P.Durability.TransientLocal if durability == "transient_local" else None
        return self.d.qos.Qos(
            reliability, P.History.KeepLast(depth), lasting or P.Durability.Volatile
        )

    def _topic(self, name: str, kind: type) -> Any:
        dds_name = self.names.topic(name)
        if dds_name not in self._topics:
            self._topics[dds_name] = self.d.topic.Topic(self.participant, dds_name, kind)
        return self._topics[dds_name]

    def writer(self, name: str, kind: type, profile: str = "default") -> Any:
        """A writer of ``kind`` on the ROS topic ``name``."""
        return self.d.pub.DataWriter(self.participant, self._topic(name, kind), self._qos(profile))

    def reader(
        self, name: str, kind: type, handle: Callable[[Any], None], profile: str = "default"
    ) -> None:
        """Hand every sample of ``kind`` on ``name`` to ``handle`` (on the reader thread)."""
        r = self.d.sub.DataReader(self.participant, self._topic(name, kind), self._qos(profile))
        c = self.d.core
        mask = c.SampleState.NotRead | c.ViewState.Any | c.InstanceState.Any
        self.waitset.attach(c.ReadCondition(r, mask))
        self._readers.append((r, kind, handle))

    def start(self, stop: threading.Event, warn: Callable[[str], None]) -> None:
        """Start the reader thread; it ends with ``stop``."""
        timeout_ns = self.d.util.duration(seconds=WAIT_S)
        last_warn = [-math.inf]

        def run() -> None:
            while not stop.is_set():
                self.waitset.wait(timeout_ns)
                for r, kind, handle in self._readers:
                    try:
                        for sample in r.take(N=64):
                            if isinstance(sample, kind):  # not a disposal notice
                                handle(sample)
                    except Exception as exc:  # a sample that cannot be read is dropped
                        now = time.monotonic()
                        if now - last_warn[0] > 1.0:  # rate-limited: no flood
                            last_warn[0] = now
                            warn(f"dropped a message on {r.topic.name}: {exc}")

        self.thread = threading.Thread(target=run, name="dds-readers", daemon=True)
        self.thread.start()
