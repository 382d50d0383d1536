"""The px4_bridge process gives PX4 its parameters back: on SIGTERM, and after a SIGKILL from
the backup file at its next start (rates_scheduled against a scripted PX4 v1.15 on UDP)."""
import os
import signal
import struct
import sys
import time

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.px4_airframe import ca_rotor_params  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402

from .test_px4_bridge_node import Peer, Ros, free_port, start_bridge  # noqa: E402


@pytest.fixture
def ros():
    r = Ros()
    yield r
    r.close()

pytestmark = pytest.mark.ros


class ParamPeer(Peer):
    """The scripted PX4 of test_px4_bridge_node, with AUTOPILOT_VERSION and parameters."""

    def __init__(self, bridge_port):
        v = load_vehicle()
        self.params = {"MC_ROLLRATE_K": 1.0, "MC_PITCHRATE_K": 1.0, **ca_rotor_params(0.0, v)}
        self.originals = dict(self.params)
        super().__init__(bridge_port)

    def _value(self, name):
        if name == "CA_ROTOR_COUNT":
            return struct.unpack("<f", struct.pack("<i", int(self.params[name])))[0], mav.MAV_PARAM_TYPE_INT32
        return float(np.float32(self.params[name])), mav.MAV_PARAM_TYPE_REAL32

    def _answer(self, m):
        if m.command == P.MAV_CMD_REQUEST_MESSAGE:
            self.send(self.enc.autopilot_version_encode(0, (1 << 24) | (15 << 16) | (4 << 8) | 255, 0, 0, 0,
                                                        [0] * 8, [0] * 8, [0] * 8, 0, 0, 0))
        super()._answer(m)

    def run(self):
        # the base loop answers COMMAND_LONG; parameters are answered here, from the records
        seen = 0
        orig_run = super().run
        import threading

        def params_loop():
            nonlocal seen
            while self.running:
                with self.lock:
                    new = self.rx[seen:]
                    seen = len(self.rx)
                for _, m in new:
                    kind = m.get_type()
                    if kind not in ("PARAM_SET", "PARAM_REQUEST_READ") or m.param_id not in self.params:
                        continue
                    if kind == "PARAM_SET":
                        v = m.param_value
                        if m.param_type == mav.MAV_PARAM_TYPE_INT32:
                            v = struct.unpack("<i", struct.pack("<f", v))[0]
                        self.params[m.param_id] = float(v)
                    value, ptype = self._value(m.param_id)
                    self.send(self.enc.param_value_encode(m.param_id.encode(), value, ptype, len(self.params), 0))
                time.sleep(0.002)

        threading.Thread(target=params_loop, daemon=True).start()
        orig_run()

    def scheduled(self):
        return self.params["CA_ROTOR0_PX"] != pytest.approx(self.originals["CA_ROTOR0_PX"], abs=1e-6)

    def restored(self):
        return all(self.params[k] == pytest.approx(v, abs=1e-6) for k, v in self.originals.items())


def stream_until(ros, pub, cond, timeout):
    from morpho_msgs_py import convert

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not cond():
        pub.publish(convert.attitude_setpoint_to_msg(convert.AttitudeSetpoint(ros.now(), np.eye(3),
                                                                            np.array([0.0, 0.0, -9.81]))))
        ros.spin(0.02)
    return cond()


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_px4_gets_its_parameters_back_when_the_bridge_stops(processes, ros, tmp_path, how):
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from morpho_msgs_py.qos import qos_for

    backup = tmp_path / "px4_params.yaml"
    port = free_port()
    params = ("setpoint_mode:=rates_scheduled", "fold_initial_alpha_rad:=0.8", f"param_backup_file:={backup}")
    proc = start_bridge(processes, port, *params)
    peer = ParamPeer(port)
    try:
        pub = ros.node.create_publisher(MultiDOFJointTrajectory, "/morpho/attitude/setpoint",
                                        qos_for("/morpho/attitude/setpoint"))
        # the setpoint stream makes the bridge schedule the geometry for alpha = 0.8 (disarmed)
        assert stream_until(ros, pub, lambda: peer.scheduled() and backup.exists(), 40.0), processes.log_text(proc)
        assert "CA_ROTOR0_PX" in backup.read_text()
        os.killpg(proc.pid, getattr(signal, how))
        proc.wait(timeout=20)
        if how == "SIGTERM":
            deadline = time.monotonic() + 5.0
            while not peer.restored() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert peer.restored(), processes.log_text(proc)
            assert not backup.exists()
            assert "PX4's original parameters restored" in processes.log_text(proc)
            return
        # killed: PX4 keeps the scheduled values, the originals are on disk; the next bridge restores
        assert peer.scheduled() and backup.exists()
        proc2 = start_bridge(processes, port, *params)
        deadline = time.monotonic() + 40.0
        while not (peer.restored() and not backup.exists()) and time.monotonic() < deadline:
            ros.spin(0.05)
        assert peer.restored() and not backup.exists(), processes.log_text(proc2)
        assert "from an earlier run that did not restore them" in processes.log_text(proc2)
    finally:
        peer.stop()
