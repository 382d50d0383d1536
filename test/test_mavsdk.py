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


# --- the strict simulated PX4 (SitlConfig.strict): Onboard-mode telemetry as PX4 v1.15 streams it ------

class _StrictPx4OverUdp:
    """The strict stand-in on loopback UDP at real time in a thread, with a mocap bridge feeding it
    vision ODOMETRY (estimator_type VISION, LOCAL_NED, 50 Hz) from the simulated vehicle's truth.
    Only the simulator core (no ROS node), so what MAVSDK reads is compared with the state itself."""

    def __init__(self, px4_port: int, client_port: int):
        import time

        import numpy as np
        from pymavlink.dialects.v20 import common as mav

        from morpho_model.frames import R_to_quat_xyzw
        from morpho_model.vehicle import load_vehicle
        from morpho_sim.mavlink_link import UdpMavlinkLink
        from morpho_sim.px4_sitl import Px4Sitl, SitlConfig

        self._time, self._np, self._mav, self._q = time, np, mav, R_to_quat_xyzw
        self.sitl = Px4Sitl(load_vehicle(), SitlConfig(strict=True, px4_version="1.15", sensor_noise=False,
                                                       initial_pos_ned=(1.0, 2.0, 0.0), initial_yaw_rad=0.5),
                            seed=1)
        self.link = UdpMavlinkLink(listen=("127.0.0.1", px4_port), remote=("127.0.0.1", client_port))
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=197)      # the bridge's vision input
        self.vision = False                       # the test turns the mocap on
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _odometry(self):
        pl = self.sitl.plant
        x, y, z, w = self._q(pl.R_fc)
        cov = [math.nan] + [0.0] * 20
        m = self.enc.odometry_encode(0, self._mav.MAV_FRAME_LOCAL_NED, self._mav.MAV_FRAME_BODY_FRD,
                                     *pl.state.pos_ned, [w, x, y, z], *(pl.R_fc.T @ pl.state.vel_ned),
                                     0.0, 0.0, 0.0, cov, cov, 0, self._mav.MAV_ESTIMATOR_TYPE_VISION, 100)
        return self.enc.decode(bytearray(m.pack(self.enc)))

    def _run(self):
        try:
            s, t0, k = self.sitl, self._time.monotonic(), 0
            every = int(round(0.02 / s.dt))
            while not self.stop.is_set():
                lag = t0 + s.t - self._time.monotonic()
                if lag > 0:
                    self.stop.wait(lag)
                    continue
                with self.lock:
                    for m in self.link.receive():
                        if m.get_type() != "BAD_DATA":
                            s.handle(m)
                    if self.vision and k % every == 0:
                        s.handle(self._odometry())
                    s.step(1)
                    self.link.send_many(s.drain())
                k += 1
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc

    def close(self):
        self.stop.set()
        self.thread.join(5.0)
        self.link.close()


def test_mavsdk_reads_attitude_position_and_health_of_the_strict_px4(client):
    """MAVSDK's attitude (ATTITUDE / ATTITUDE_QUATERNION), position (LOCAL_POSITION_NED) and health
    (SYS_STATUS) match the strict stand-in's state: no position and not armable before vision,
    the estimator's (= the mocap's) position and armable once EKF2 fuses it."""
    p_px4, p_client = free_udp_port(), free_udp_port()
    px4 = _StrictPx4OverUdp(p_px4, p_client)
    try:
        assert client.add_any_connection(f"udpin://127.0.0.1:{p_client}") == ConnectionResult.SUCCESS
        system = client.first_autopilot(timeout_s=WAIT_S)
        assert system is not None and px4.error is None, px4.error
        tel = Telemetry(system)

        _, euler = _first(tel.subscribe_attitude_euler, lambda e: math.isfinite(e.yaw_deg))
        assert euler is not None
        assert euler.yaw_deg == pytest.approx(math.degrees(0.5), abs=1.0)       # initial_yaw_rad
        assert abs(euler.roll_deg) < 1.0 and abs(euler.pitch_deg) < 1.0

        # before vision: EKF2 has no horizontal position, PX4 sends no LOCAL_POSITION_NED, arming
        # in Hold would fail (SYS_STATUS health without PREARM_CHECK)
        _, health = _first(tel.subscribe_health, lambda h: h.is_gyrometer_calibration_ok)
        assert health is not None and health.is_accelerometer_calibration_ok
        with px4.lock:
            assert not px4.sitl._strict_can_arm(px4.sitl.user_mode)[0] and not px4.sitl.ekf.local_position_valid
        assert health.is_armable is False and health.is_local_position_ok is False

        # vision, and a global origin so that Hold (the mode arming is checked for) can run
        px4_origin = px4.enc.set_gps_global_origin_encode(1, 473977420, 85455940, 488000, 0)
        with px4.lock:
            px4.sitl.handle(px4.enc.decode(bytearray(px4_origin.pack(px4.enc))))
            px4.vision = True
        _, pv = _first(tel.subscribe_position_velocity_ned, lambda p: math.isfinite(p.position.north_m))
        assert pv is not None and px4.error is None, px4.error
        with px4.lock:
            est, truth = px4.sitl.ekf.pos_ned.copy(), px4.sitl.plant.state.pos_ned.copy()
        got = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        assert got == pytest.approx(tuple(est), abs=0.02)                       # what EKF2 estimates
        assert got == pytest.approx(tuple(truth), abs=0.05)                     # = where the vehicle is
        assert got[:2] == pytest.approx((1.0, 2.0), abs=0.05)

        _, health = _first(tel.subscribe_health, lambda h: h.is_armable and h.is_local_position_ok)
        assert health is not None, "MAVSDK never saw the strict PX4 armable with a local position"
        with px4.lock:
            assert px4.sitl._strict_can_arm(px4.sitl.user_mode)[0]
        assert px4.error is None, px4.error
    finally:
        px4.close()
