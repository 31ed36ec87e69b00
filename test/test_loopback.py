"""Network hygiene: the suite's DDS traffic stays on the loopback interface.

Not only the environment variable: a packet capture. A raw AF_PACKET socket
(needs CAP_NET_RAW; the test skips with the reason otherwise) sees every frame
on every interface, incoming and outgoing, while a planner node (separate
process, the environment conftest gives every test process) is discovered,
serves ``~/plan`` and publishes its latched topics to a client in this process.
RTPS packets (UDP payload starting with ``RTPS``) of this session's domain
(ports 7400 + 250 * domain + offset, the DDS well-known port mapping) are
counted per interface:

* on ``lo``: more than zero, so the capture does see this traffic;
* on any other interface: zero.

The check can fail: run with ROS_AUTOMATIC_DISCOVERY_RANGE unset (SUBNET, the
ROS default), the same capture sees discovery on the other interface (shown
once by hand, see docs/reliability.md; never done in the suite).
"""

import os
import socket
import struct
import threading
import time

import pytest
from ros_helpers import LatchedCollector, RosSession, call_service, console_process, domain_id
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

pytestmark = pytest.mark.ros

ETH_P_ALL = 0x0003
DDS_PORT_BASE, DDS_DOMAIN_GAIN = 7400, 250  # RTPS well-known port mapping (PB, DG)
LINK_HEADER = {1: 14, 772: 14}  # ARPHRD_ETHER, ARPHRD_LOOPBACK: 14-byte Ethernet header
CAPTURE_AFTER_S = 1.0  # keep capturing this long after the exchange (late discovery)


def rtps_domain(frame: bytes, link_type: int):
    """The DDS domain of an RTPS-over-UDP frame (from its destination port), else None."""
    ip = frame[LINK_HEADER.get(link_type, 0) :]
    if len(ip) < 20:
        return None
    version = ip[0] >> 4
    if version == 4:
        header, protocol, fragment = (
            (ip[0] & 0x0F) * 4,
            ip[9],
            struct.unpack("!H", ip[6:8])[0] & 0x1FFF,
        )
        if fragment:  # a later fragment has no UDP header
            return None
    elif version == 6:
        header, protocol = 40, ip[6]
    else:
        return None
    udp = ip[header:]
    if protocol != 17 or len(udp) < 12 or udp[8:12] != b"RTPS":
        return None
    port = struct.unpack("!H", udp[2:4])[0]
    return (port - DDS_PORT_BASE) // DDS_DOMAIN_GAIN if port >= DDS_PORT_BASE else None


class Capture:
    """Count RTPS frames of one domain per interface name, in a daemon thread, until stopped."""

    def __init__(self, domain: int):
        self.domain = domain
        self.counts = {}
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(ETH_P_ALL))
        self._sock.settimeout(0.2)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                frame, address = self._sock.recvfrom(65535)
            except socket.timeout:
                continue
            if rtps_domain(frame, address[3]) == self.domain:
                self.counts[address[0]] = self.counts.get(address[0], 0) + 1

    def stop(self) -> dict:
        self._stop.set()
        self._thread.join(5.0)
        self._sock.close()
        return dict(self.counts)


def open_capture(domain: int) -> Capture:
    try:
        return Capture(domain)
    except PermissionError as exc:
        pytest.skip(f"packet capture needs CAP_NET_RAW (AF_PACKET socket): {exc}")


def test_dds_traffic_stays_on_loopback():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    domain = domain_id()
    capture = open_capture(domain)
    try:
        with console_process(
            "planner_node",
            "tether_planner.nodes.planner_node",
            "/tether_planner/plan",
            Trigger,
            args=["--ros-args", "-p", "t_final:=600.0", "-p", "profile_rate:=0.05"],
        ):
            with RosSession() as ros:
                client = ros.node("loopback_client")
                profile = LatchedCollector(
                    client, JointTrajectory, "/tether_planner/winch_profile"
                )
                assert call_service(client, Trigger, "/tether_planner/plan", timeout=60.0).success
                profile.wait(timeout=30.0)
                time.sleep(
                    CAPTURE_AFTER_S
                )  # periodic discovery announcements keep flowing meanwhile
    finally:
        counts = capture.stop()
    print(f"RTPS frames of domain {domain} per interface: {counts}")
    assert counts.get("lo", 0) > 0, (
        f"the capture saw no RTPS on lo, so it proves nothing: {counts}"
    )
    elsewhere = {name: n for name, n in counts.items() if name != "lo"}
    assert not elsewhere, (
        f"RTPS frames of domain {domain} left the loopback interface: {elsewhere}"
    )
