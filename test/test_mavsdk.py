"""A real PX4 client against the simulated PX4: MAVSDK (4.x, its C++ core in-process) reads what
the `sim` node says, over loopback UDP and over the UART model (link serial:921600).

Every wait is on an event MAVSDK reports (a system discovered, a callback fired), bounded by a
hard timeout; nothing sleeps for a fixed time.
"""
import math
import os
import sys
import threading
from pathlib import Path

import pytest

from morpho_sim.mavlink_link import free_udp_port
from morpho_sim.px4_sitl import flight_sw_version

# mavsdk is pinned in requirements.lock: a missing one fails the import, it never skips
from mavsdk import Autopilot, ComponentType, Configuration, ConnectionResult, Mavsdk  # noqa: E402
from mavsdk.plugins.info import Info  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = pytest.mark.ros
BIN = Path(sys.executable).parent
WAIT_S = 30.0            # hard bound on each wait; a loaded machine takes seconds to start the node


def _first(subscribe, predicate=lambda x: True, timeout=WAIT_S):
    """The first value a MAVSDK subscription delivers that satisfies ``predicate`` (None on timeout)."""
    got, event = [], threading.Event()

    def on_value(value, _user_data):
        if not event.is_set() and predicate(value):
            got.append(value)
            event.set()

    handle = subscribe(on_value)
    event.wait(timeout)
    return handle, (got[0] if got else None)


def _own_inet_sockets() -> list[tuple[str, str]]:
    """(protocol, local address) of every IPv4/IPv6 TCP or UDP socket this process holds."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for proto in ("udp", "tcp", "udp6", "tcp6"):
        with open(f"/proc/self/net/{proto}") as fh:
            for line in fh.readlines()[1:]:
                f = line.split()
                if f[9] in inodes:
                    host = f[1].split(":")[0]
                    if len(host) == 8:                       # IPv4, little-endian hex
                        addr = ".".join(str(int(host[i:i + 2], 16)) for i in (6, 4, 2, 0))
                    else:
                        addr = "::1" if host == "0" * 24 + "01000000" else host
                    out.append((proto, addr))
    return out


@pytest.fixture
def client():
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    yield m
    m.destroy()


def _start_sim(processes, link: str, px4_version: str):
    p_px4, p_companion = free_udp_port(), free_udp_port()
    proc = processes.start([str(BIN / "sim"), "--ros-args", "-p", f"listen_port:={p_px4}",
                            "-p", f"remote_port:={p_companion}", "-p", f"link:={link}",
                            "-p", f"px4_version:='{px4_version}'", "-p", "com_of_loss_t_s:=1.5",
                            "-p", "initial_pos_ned:=[1.0, 2.0, 0.0]", "-p", "initial_yaw_rad:=0.5",
                            "-p", "mocap_dropout_prob:=0.0"], "sim")
    return proc, p_companion


@pytest.mark.parametrize("link", ["udp", "serial:921600"])
def test_mavsdk_reads_version_parameters_attitude_and_state(processes, client, link):
    px4_version = "1.15"
    proc, port = _start_sim(processes, link, px4_version)
    # udpin: MAVSDK listens where the simulated PX4 sends (as PX4 SITL's 14540) and answers the sender
    assert client.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
    system = client.first_autopilot(timeout_s=WAIT_S)
    assert system is not None, processes.log_text(proc)
    assert system.autopilot_type() == Autopilot.PX4
    # MAVSDK 4.x runs in this process (no mavsdk_server): every socket it opened is on loopback
    socks = _own_inet_sockets()
    assert socks and all(addr in ("127.0.0.1", "::1") for _, addr in socks), socks

    v = Info(system).get_version()
    sw = flight_sw_version(px4_version)
    assert (v.flight_sw_major, v.flight_sw_minor, v.flight_sw_patch) == ((sw >> 24) & 0xFF, (sw >> 16) & 0xFF,
                                                                         (sw >> 8) & 0xFF)

    param = Param(system)
    assert param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.5)       # the sim's com_of_loss_t_s
    assert param.get_param_float("MPC_LAND_SPEED") == pytest.approx(0.7)

    tel = Telemetry(system)
    _, q = _first(tel.subscribe_attitude_quaternion, lambda q: math.isfinite(q.w))
    assert q is not None, processes.log_text(proc)
    # on the ground, level, heading initial_yaw_rad (+ alpha/2 = 0 for the flight controller's frame)
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
    assert yaw == pytest.approx(0.5, abs=0.02)
    assert abs(q.x) < 0.01 and abs(q.y) < 0.01

    _, armed = _first(tel.subscribe_armed)
    assert armed is False
    _, mode = _first(tel.subscribe_flight_mode, lambda m: m != FlightMode.UNKNOWN)
    assert mode == FlightMode.HOLD                 # the simulated PX4 starts in AUTO.LOITER
    assert proc.poll() is None, processes.log_text(proc)
