"""rates_scheduled and the version check against a scripted PX4 (bytes, fake clock).

The peer here is written for the test: it answers AUTOPILOT_VERSION and the parameter
protocol as PX4 does (mavlink_parameters.cpp: PARAM_VALUE echoes a PARAM_SET), and can drop
messages to exercise the retries.
"""
import math
import os
import struct

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.px4_airframe import ca_rotor_params, px4_mix, rate_gain_factors  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402
from morpho_mavlink_bridge.px4_info import decode_sw_version, resolve_mode  # noqa: E402

DT = 0.01


def sw_version(major, minor, patch):
    return (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_OFFICIAL


class ScriptedPx4:
    def __init__(self, core, version=(1, 15, 4), answer_version=True, ca=True):
        self.core, self.version, self.answer_version = core, version, answer_version
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.dec = mav.MAVLink(None)
        self.dec.robust_parsing = True
        self.t = 0.0
        self.armed = False
        self.params = {"MC_ROLLRATE_K": 1.0, "MC_PITCHRATE_K": 1.0}
        if ca:
            self.params.update({k: v for k, v in ca_rotor_params(0.0, load_vehicle()).items()})
        self.packed = None            # flight_sw_version as sent (None: version, official)
        self.drop_sets = 0            # PARAM_SETs to ignore (lost on the link)
        self.silent = False           # answer no parameter message at all
        self.sets = []                # (t, name, value) applied
        self.all_sets = []            # (t, name, wire value, type) of every PARAM_SET received
        self.link = True

    def _to_core(self, msg):
        if not self.link:
            return
        p = mav.MAVLink(None)
        p.robust_parsing = True
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            self.core.on_mavlink(self.t, m)

    def _value(self, name):
        v = self.params[name]
        if name == "CA_ROTOR_COUNT":     # INT32, packed bytewise into the float as PX4 does
            return struct.unpack("<f", struct.pack("<i", int(v)))[0], mav.MAV_PARAM_TYPE_INT32
        return v, mav.MAV_PARAM_TYPE_REAL32

    def _handle(self, m):
        kind = m.get_type()
        if kind == "COMMAND_LONG":
            if m.command == P.MAV_CMD_REQUEST_MESSAGE:
                if not self.answer_version:
                    self._to_core(self.enc.command_ack_encode(m.command, P.MAV_RESULT_UNSUPPORTED, 0, 0, 1, 191))
                    return
                self._to_core(self.enc.command_ack_encode(m.command, 0, 0, 0, 1, 191))
                packed = self.packed if self.packed is not None else sw_version(*self.version)
                self._to_core(self.enc.autopilot_version_encode(0, packed, 0, 0, 0,
                                                                [0] * 8, [0] * 8, [0] * 8, 0, 0, 0))
                return
            if m.command == P.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = m.param1 == 1.0
            self._to_core(self.enc.command_ack_encode(m.command, 0, 0, 0, 1, 191))
        elif kind in ("PARAM_REQUEST_READ", "PARAM_SET"):
            if kind == "PARAM_SET":
                self.all_sets.append((self.t, m.param_id, m.param_value, m.param_type))
            if self.silent or m.param_id not in self.params:
                return
            if kind == "PARAM_SET":
                if self.drop_sets > 0:
                    self.drop_sets -= 1
                    return
                v = m.param_value
                if m.param_type == mav.MAV_PARAM_TYPE_INT32:
                    v = struct.unpack("<i", struct.pack("<f", v))[0]
                self.params[m.param_id] = v
                self.sets.append((self.t, m.param_id, v))
            value, ptype = self._value(m.param_id)
            self._to_core(self.enc.param_value_encode(m.param_id.encode(), value, ptype, len(self.params), 0))

    def deliver(self, msgs):
        for msg in msgs:
            for m in self.dec.parse_buffer(msg.pack(self.core.enc)) or []:
                if self.link:
                    self._handle(m)

    def run(self, seconds, alpha=None):
        for k in range(int(round(seconds / DT))):
            self.t = round(self.t + DT, 9)
            if k % 50 == 0:
                base = 1 | (128 if self.armed else 0)
                self._to_core(self.enc.heartbeat_encode(2, 12, base, P.encode_custom_mode(6 if self.armed else 4,
                                                                                       0 if self.armed else 3), 3))
            if alpha is not None:
                self.core.fold.reset(alpha(self.t) if callable(alpha) else alpha)
            # a fresh attitude setpoint stream (what the position controller would send)
            self.core.att_fc = (self.t, np.eye(3), np.zeros(3))
            self.deliver(self.core.on_attitude_setpoint(self.t, self.t, np.eye(3), np.array([0.0, 0.0, -9.81])) or [])
            self.deliver(self.core.tick(self.t))


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def make(vehicle, mode="rates_scheduled", **peer):
    core = BridgeCore(BridgeConfig(setpoint_mode=mode), vehicle, 0.0)
    return core, ScriptedPx4(core, **peer)


def answers(core, kind, px4, seconds=0.5):
    out = []
    core.request(kind, px4.t, on_done=out.append)
    px4.run(seconds)
    assert out, f"{kind}: no answer"
    return out[0]


# --- which PX4, which mode -------------------------------------------------------------------

def test_version_is_decoded_as_px4_packs_it():
    assert decode_sw_version(sw_version(1, 15, 4)) == ((1, 15, 4), mav.FIRMWARE_VERSION_TYPE_OFFICIAL)


@pytest.mark.parametrize("version, expected", [((1, 13, 3), "actuator_control"), ((1, 14, 3), "rates_scheduled"),
                                               ((1, 15, 4), "rates_scheduled")])
def test_auto_picks_a_mode_the_connected_px4_has(vehicle, version, expected):
    core, px4 = make(vehicle, "auto", version=version)
    px4.run(0.3)
    assert core.mode == expected and core.fatal is None
    st = core.status(px4.t)[2]
    assert st["px4_version"] == ".".join(map(str, version)) and st["flying_mode"] == expected


def test_a_mode_the_px4_lacks_is_refused_with_the_version_and_the_modes_that_work(vehicle):
    core, px4 = make(vehicle, "actuator_control", version=(1, 15, 4))
    px4.run(0.5)
    assert core.fatal == ("setpoint_mode actuator_control does not work on PX4 1.15.4: "
                          "SET_ACTUATOR_CONTROL_TARGET was removed in PX4 v1.14; "
                          "modes that work: attitude_rates, attitude, rates_scheduled")
    assert not core.setpoint_fresh(px4.t)                       # nothing is streamed
    assert core.status(px4.t)[0] == "error"
    _, err = resolve_mode("rates_scheduled", core.px4.__class__((1, 13, 3), 255, 0))
    assert "modes that work: actuator_control, attitude_rates, attitude" in err


def test_no_version_answer_auto_cannot_choose_an_explicit_mode_flies(vehicle):
    core, px4 = make(vehicle, "auto", answer_version=False)
    px4.run(0.5)
    assert core.fatal and "AUTOPILOT_VERSION" in core.fatal
    core, px4 = make(vehicle, "attitude_rates", answer_version=False)
    px4.run(0.5)
    assert core.fatal is None and core.mode == "attitude_rates" and core.setpoint_fresh(px4.t)


# --- the schedule ----------------------------------------------------------------------------------

def test_arming_waits_for_the_parameters_then_folding_reschedules_the_gains(vehicle):
    core, px4 = make(vehicle)
    px4.drop_sets = 0
    px4.run(0.02)
    r = answers(core, "arm", px4, 0.01)                        # originals not read yet
    assert not r.success and "parameters" in r.message
    px4.run(1.5)
    assert core.sync.originals_known and core.sync.in_sync()
    assert answers(core, "arm", px4).success and px4.armed
    # fold while armed: the gains follow, the geometry (stock PX4: applied only disarmed) stays
    n_before = len(px4.sets)
    px4.run(1.0, alpha=1.0)
    k_roll, k_pitch = rate_gain_factors(1.0, vehicle, 0.0)
    assert px4.params["MC_ROLLRATE_K"] == pytest.approx(k_roll, rel=1e-6)
    assert px4.params["MC_PITCHRATE_K"] == pytest.approx(k_pitch, rel=1e-6)
    assert {name for _, name, _ in px4.sets[n_before:]} == {"MC_ROLLRATE_K", "MC_PITCHRATE_K"}
    assert core.status(px4.t)[2]["param_sync"] == "in sync"
    # disarm: PX4 gets its own values back
    assert answers(core, "disarm", px4).success
    px4.run(1.0, alpha=1.0)
    assert px4.params["MC_ROLLRATE_K"] == 1.0 and px4.params["MC_PITCHRATE_K"] == 1.0
    assert core.backup() is None


def test_disarmed_the_geometry_follows_the_fold(vehicle):
    core, px4 = make(vehicle)
    px4.run(1.5, alpha=0.8)
    want = ca_rotor_params(0.8, vehicle)
    assert px4.params["CA_ROTOR0_PX"] == pytest.approx(want["CA_ROTOR0_PX"], abs=1e-6)
    assert px4.params["CA_ROTOR1_AY"] == pytest.approx(want["CA_ROTOR1_AY"], abs=1e-6)
    # with the geometry at the fold, PX4's own allocation compensates: the gains stay
    assert px4.params["MC_ROLLRATE_K"] == pytest.approx(1.0, rel=1e-6)


def test_lost_param_sets_are_resent_until_confirmed(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.6)                                               # originals read
    px4.drop_sets = 3
    px4.run(2.0, alpha=0.5)
    assert core.sync.in_sync() and core.sync.resends >= 3
    assert core.status(px4.t)[2]["param_resends"] >= 3


def test_a_px4_that_never_confirms_blocks_arming_and_reports_it(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.6)
    px4.silent = True
    px4.run(3.0, alpha=0.5)
    r = answers(core, "arm", px4, 0.05)
    assert not r.success and "could not be read or set" in r.message and "CA_ROTOR0_PX" in r.message
    level, text, _ = core.status(px4.t)
    assert level == "error" and "not confirmed" in text


def test_no_allocator_parameters_no_rates_scheduled(vehicle):
    core, px4 = make(vehicle, ca=False)
    px4.run(3.0)
    assert core.fatal == ("setpoint_mode rates_scheduled does not work on PX4 1.15.4: it has no CA_ROTOR_COUNT "
                          "parameter (no control allocator; PX4 v1.14+ has one); modes that work: "
                          "attitude_rates, attitude")
    r = answers(core, "arm", px4, 0.05)
    assert not r.success and r.message == "not arming: " + core.fatal


def test_updates_are_rate_bounded_and_hysteretic(vehicle):
    core, px4 = make(vehicle)
    px4.run(1.5)
    assert answers(core, "arm", px4).success
    n0 = len(px4.sets)
    px4.run(2.0, alpha=lambda t: 0.01 * math.sin(7.0 * t))     # jitter below the hysteresis
    assert len(px4.sets) == n0
    n0 = len(px4.sets)
    px4.run(2.0, alpha=lambda t: 0.5 * (t % 2.0))              # a steady fold: <= 10 schedules/s
    schedules = len(px4.sets[n0:]) / 2                          # two gains per schedule
    assert 2 <= schedules <= 2.0 * 10 + 1


def test_link_loss_while_disarmed_then_return_restores(vehicle):
    core, px4 = make(vehicle)
    px4.run(1.5, alpha=0.8)                                     # geometry scheduled (streaming)
    assert px4.params["CA_ROTOR0_PX"] != ca_rotor_params(0.0, vehicle)["CA_ROTOR0_PX"]
    assert core.backup() is not None                            # the node keeps it on disk
    px4.link = False
    px4.run(4.0, alpha=0.8)
    assert not core.link.up
    px4.link = True
    core.attitude_sp = None                                     # no stream any more: not active
    for _ in range(300):
        px4.t = round(px4.t + DT, 9)
        if int(px4.t * 100) % 50 == 0:
            px4._to_core(px4.enc.heartbeat_encode(2, 12, 1, P.encode_custom_mode(4, 3), 3))
        px4.deliver(core.tick(px4.t))
    assert px4.params["CA_ROTOR0_PX"] == pytest.approx(ca_rotor_params(0.0, vehicle)["CA_ROTOR0_PX"], abs=1e-6)
    assert core.backup() is None


def test_shutdown_restores(vehicle):
    core, px4 = make(vehicle)
    px4.run(1.5, alpha=0.6)                                     # disarmed: the geometry follows
    px0 = ca_rotor_params(0.0, vehicle)["CA_ROTOR0_PX"]
    assert px4.params["CA_ROTOR0_PX"] != pytest.approx(px0, abs=1e-6)
    for _ in range(50):
        if core.restored():
            break
        px4.t += DT
        px4.deliver(core.restore_now(px4.t))
    assert core.restored() and px4.params["CA_ROTOR0_PX"] == pytest.approx(px0, abs=1e-6)


# --- the model of PX4's allocation ------------------------------------------------------------------

def test_px4_mix_of_an_ideal_x_quad_is_px4s_quad_x_table():
    """Known answer: a symmetric X with vertical rotors, PX4's normalisation -> +-0.707 roll/pitch,
    +-1 yaw, 1 thrust (the legacy quad_x mixer's table)."""
    p = {"CA_ROTOR_COUNT": 4}
    for i, (x, y, km) in enumerate([(1, 1, 0.05), (-1, -1, 0.05), (1, -1, -0.05), (-1, 1, -0.05)]):
        p.update({f"CA_ROTOR{i}_PX": 0.2 * x, f"CA_ROTOR{i}_PY": 0.2 * y, f"CA_ROTOR{i}_PZ": 0.0,
                  f"CA_ROTOR{i}_AX": 0.0, f"CA_ROTOR{i}_AY": 0.0, f"CA_ROTOR{i}_AZ": -1.0,
                  f"CA_ROTOR{i}_CT": 6.5, f"CA_ROTOR{i}_KM": km})
    mix = px4_mix(p)
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(np.abs(mix[:, :2]), s, atol=1e-6)
    np.testing.assert_allclose(np.abs(mix[:, 2]), 1.0, atol=1e-6)
    np.testing.assert_allclose(mix[:, 3], -1.0, atol=1e-6)
    assert np.sign(mix[0, 0]) == -1 and np.sign(mix[0, 1]) == 1      # front-right: roll -, pitch +


def test_gain_factors_are_one_unfolded_or_matched_and_follow_eq25_on_the_unfolded_geometry(vehicle):
    assert rate_gain_factors(0.0, vehicle) == pytest.approx((1.0, 1.0))
    for a in (0.5, 1.0, math.pi / 2):                   # PX4 holds the true geometry: nothing to add
        assert rate_gain_factors(a, vehicle, a) == pytest.approx((1.0, 1.0))
    # the alpha = 0 geometry on a folded vehicle: eq. (25)'s ratio, inertia over authority per FC axis,
    # recomputed here from the effectiveness and the inertia tensor directly
    from morpho_model.geometry import effectiveness_matrix, inertia_tensor_frd
    from morpho_model.px4_airframe import fc_from_body

    span = vehicle.rotors.thrust_max_n - vehicle.rotors.thrust_min_n
    mix0 = px4_mix(ca_rotor_params(0.0, vehicle))

    def ratio(alpha):
        R = fc_from_body(alpha)
        A = (R @ effectiveness_matrix(alpha, vehicle)[1:4]) @ mix0[:, :2] * span
        J = R @ inertia_tensor_frd(alpha, vehicle) @ R.T
        return np.array([J[0, 0] / A[0, 0], J[1, 1] / A[1, 1]])

    for a in (0.5, 1.0, 1.3):
        assert rate_gain_factors(a, vehicle, 0.0) == pytest.approx(tuple(ratio(a) / ratio(0.0)), rel=1e-9)
    # the roll authority of the unfolded allocation falls as the arms close: the factor grows
    ks = [rate_gain_factors(a, vehicle, 0.0)[0] for a in (0.6, 1.0, 1.3, math.pi / 2)]
    assert all(b > a for a, b in zip(ks, ks[1:]))


@pytest.mark.parametrize("version, inflight", [((1, 15, 4), False), ((1, 16, 0), True)])
def test_geometry_follows_the_fold_in_flight_only_where_px4_applies_it_armed(vehicle, version, inflight):
    core, px4 = make(vehicle, version=version)
    px4.run(1.5)
    assert answers(core, "arm", px4).success
    px4.run(1.5, alpha=0.9)
    moved = px4.params["CA_ROTOR0_PX"] != pytest.approx(ca_rotor_params(0.0, vehicle)["CA_ROTOR0_PX"], abs=1e-6)
    assert moved == inflight
    g = 0.9 if inflight else 0.0
    assert px4.params["MC_ROLLRATE_K"] == pytest.approx(rate_gain_factors(0.9, vehicle, g)[0], rel=1e-6)
    assert core.status(px4.t)[2]["geometry_schedule"] == ("inflight" if inflight else "prearm")


# --- implausible parameter values (issue 26, item 1) ------------------------------------------------

def finite_sets(px4):
    return all(math.isfinite(v) for _, _, v, _ in px4.all_sets)


def param_value(px4, name, value):
    """A PARAM_VALUE from PX4 that nobody asked for."""
    px4._to_core(px4.enc.param_value_encode(name.encode(), value, mav.MAV_PARAM_TYPE_REAL32, len(px4.params), 0))


def test_a_nan_in_px4_is_never_written_back_and_blocks_scheduling_with_its_name(vehicle):
    core, px4 = make(vehicle)
    px4.params["MC_ROLLRATE_K"] = float("nan")
    px4.run(3.0, alpha=0.5)                     # streaming, disarmed: the schedule would run
    assert px4.all_sets == [] or finite_sets(px4)
    assert not [n for _, n, _, _ in px4.all_sets if n == "MC_ROLLRATE_K"]
    assert any("MC_ROLLRATE_K" in e and "nan" in e for e in core.errors), core.errors
    backup = core.backup()
    assert backup is None or all(math.isfinite(v) for v in backup.values())
    r = answers(core, "arm", px4, 0.05)
    assert not r.success and "MC_ROLLRATE_K" in r.message and "nan" in r.message
    level, text, _ = core.status(px4.t)
    assert level == "error" and "MC_ROLLRATE_K" in text
    # at exit nothing to restore: no NaN goes back either
    assert core.restore_now(px4.t) == [] and core.restored()


def test_an_unsolicited_nan_flood_changes_nothing(vehicle):
    core, px4 = make(vehicle)
    px4.silent = True                          # PX4 slow to answer the first reads
    for k in range(300):
        if k == 25:
            px4.silent = False
        param_value(px4, "CA_ROTOR0_PX", float("nan"))
        param_value(px4, "CA_ROTOR3_KM", float("inf"))
        px4.run(0.01, alpha=0.5)
    assert px4.all_sets and finite_sets(px4)
    orig = core.sync.originals()
    assert orig["CA_ROTOR0_PX"] == pytest.approx(ca_rotor_params(0.0, vehicle)["CA_ROTOR0_PX"], rel=1e-6)
    assert orig["CA_ROTOR3_KM"] == pytest.approx(ca_rotor_params(0.0, vehicle)["CA_ROTOR3_KM"], rel=1e-6)
    backup = core.backup()
    assert backup is not None and all(math.isfinite(v) for v in backup.values())
    # counted, logged, rate limited: 600 bad values in 3 s, one line per parameter
    assert core.counts["rejected_params"] == 600
    lines = [e for e in core.errors if "CA_ROTOR0_PX" in e]
    assert 1 <= len(lines) <= 2 and "not finite" in lines[0]
    assert core.sync.in_sync()                  # PX4 confirmed the schedule despite the flood


def test_a_param_set_outside_px4s_range_is_not_sent(vehicle):
    k_roll, _ = rate_gain_factors(1.0, vehicle, 0.0)
    k0 = 4.0
    assert k0 * k_roll > 5.0                   # PX4's MC_ROLLRATE_K max (mc_rate_control_params.c)
    core, px4 = make(vehicle)
    px4.params["MC_ROLLRATE_K"] = k0
    px4.run(1.5)
    assert answers(core, "arm", px4).success
    px4.run(1.0, alpha=1.0)                    # v1.15, armed: alpha = 0 geometry, k_roll scheduled
    assert [n for _, n, _, _ in px4.all_sets if n == "MC_PITCHRATE_K"]      # the schedule ran
    assert all(v <= 5.0 for _, n, v, _ in px4.all_sets if n == "MC_ROLLRATE_K")
    assert any("MC_ROLLRATE_K" in e and "outside PX4's range" in e for e in core.errors), core.errors
    assert core.status(px4.t)[0] == "error"


def test_an_implausible_backup_value_is_not_adopted():
    from morpho_mavlink_bridge.param_sync import ParamSync

    sync = ParamSync(["MC_ROLLRATE_K", "CA_ROTOR0_PX"])
    sync.adopt_originals({"MC_ROLLRATE_K": float("nan"), "CA_ROTOR0_PX": 1e30})
    assert sync.originals() == {} and len(sync.rejections) == 2


# --- which PX4: once per link-up, and only a PX4 the project knows (issue 26, item 6) ----------------

def autopilot_version(px4, packed):
    px4._to_core(px4.enc.autopilot_version_encode(0, packed, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0))


def test_an_unsolicited_autopilot_version_later_does_not_switch_the_mode(vehicle):
    core, px4 = make(vehicle, "auto", version=(1, 15, 4))
    px4.run(1.0)
    assert core.mode == "rates_scheduled"
    autopilot_version(px4, sw_version(1, 13, 3))          # long after link-up, nobody asked
    px4.run(0.5)
    assert core.mode == "rates_scheduled" and core.fatal is None and core.px4.version == (1, 15, 4)
    assert core.counts["ignored_versions"] == 1
    assert any("1.13.3" in e and "not asked for" in e for e in core.errors), core.errors
    # the same PX4 again: no error, still counted
    autopilot_version(px4, sw_version(1, 15, 4))
    assert core.counts["ignored_versions"] == 2 and core.mode == "rates_scheduled"


def test_a_later_link_up_answering_another_version_keeps_the_mode(vehicle):
    core, px4 = make(vehicle, "auto", version=(1, 15, 4))
    px4.run(1.0)
    px4.link = False
    px4.run(4.0)                                          # link lost
    assert not core.link.up
    px4.link, px4.version = True, (1, 13, 3)
    px4.run(1.0)                                          # link-up again: asked again, answered 1.13.3
    assert core.link.up and core.mode == "rates_scheduled" and core.px4.version == (1, 15, 4)
    assert any("now reports 1.13.3" in e for e in core.errors), core.errors


@pytest.mark.parametrize("mode", ["auto", "attitude_rates"])
@pytest.mark.parametrize("version", [(0, 0, 0), (255, 255, 255), (1, 99, 0), (2, 0, 0), (4, 5, 1)])
def test_an_implausible_version_is_refused_with_a_clear_message(vehicle, mode, version):
    core, px4 = make(vehicle, mode, version=version)
    px4.run(0.5)
    text = ".".join(map(str, version))
    assert core.fatal and text in core.fatal and "not a PX4 release the bridge knows" in core.fatal
    assert not core.setpoint_fresh(px4.t)
    r = answers(core, "arm", px4, 0.05)
    assert not r.success and text in r.message


def test_a_version_byte_that_is_no_release_type_is_refused(vehicle):
    core, px4 = make(vehicle, "auto")
    px4.packed = (1 << 24) | (15 << 16) | (4 << 8) | 0x37
    px4.run(0.5)
    assert core.fatal and "release type 55" in core.fatal
