"""The fold observed: PX4's reported servo output (SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS)
drives the bridge's fold estimate; a PX4 that does not pass the command is an ERROR; without
reports the estimate falls back to the command model and says so.

The fake PX4 here is independent of the bridge's calibration code: PWM = 1000 + 1000 s/range
for the servo angle s (the default calibration, written out), and for 'Peripheral via
Actuator Set' PX4's own map of [-1, 1] onto the output's PWM min/max (1000..2000 us).
"""
import math
import os
from collections import deque

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model import linkage as lk  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402

DT = 0.02                 # the bridge's fold tick (fold_rate_hz 50)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def link(vehicle):
    return vehicle.linkage.mechanism()


def pwm_of_alpha(link, alpha):
    return 1000.0 + 1000.0 * float(lk.inverse(link, alpha)) / link.input_range_rad


def alpha_of_pwm(link, pwm):
    return float(lk.forward(link, (pwm - 1000.0) / 1000.0 * link.input_range_rad))


class Px4Outputs:
    """A flight controller heard on the link that reports its servo outputs."""

    def __init__(self, core):
        self.core = core
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.t = 0.0

    def feed(self, msg):
        p = mav.MAVLink(None)
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            self.core.on_mavlink(self.t, m)

    def heartbeat(self):
        # armed: PX4 drives its outputs (disarmed and not prearmed it holds the disarmed PWM,
        # and the bridge neither sends the fold nor judges the output: test_first_flight.py)
        self.feed(self.enc.heartbeat_encode(2, 12, 1 | 128, P.encode_custom_mode(4, 3), 4))

    def servo_output_raw(self, pwm, output=9, port=0):
        raw = [0] * 16
        raw[0:4] = [1000] * 4                               # the motors, disarmed
        raw[output - 1] = int(round(pwm))
        self.feed(self.enc.servo_output_raw_encode(int(self.t * 1e6), port, *raw[:8], *raw[8:]))

    def actuator_output_status(self, pwm, output=9, active=16):
        act = [0.0] * 32
        act[0:4] = [1000.0] * 4
        act[output - 1] = float(pwm)
        self.feed(self.enc.actuator_output_status_encode(int(self.t * 1e6), active, act))

    def fly(self, seconds, report=None, report_every=0.05):
        """Advance in fold ticks; ``report(t, sent)`` sends PX4's output every report_every s.
        Returns (t, alpha_est, source, messages the bridge sent) per tick."""
        out = []
        next_report = self.t
        for _ in range(int(round(seconds / DT))):
            self.t = round(self.t + DT, 9)
            if round(self.t / DT) % 25 == 0:
                self.heartbeat()
            if report is not None and self.t + 1e-9 >= next_report:
                report(self.t)
                next_report += report_every
            msgs, alpha, _ = self.core.fold_tick(self.t)
            self.core.tick(self.t)
            out.append((self.t, alpha, self.core.fold_source, msgs))
        return out


def make(vehicle, **cfg):
    cfg.setdefault("setpoint_mode", "actuator_control")   # the node's default is auto
    core = BridgeCore(BridgeConfig(**cfg), vehicle, 0.0)
    px4 = Px4Outputs(core)
    px4.heartbeat()
    core.tick(0.0)
    return core, px4


def quantisation_tolerance(link):
    """alpha error of a PWM rounded to 1 us: 0.5 us times the steepest d alpha / d PWM."""
    s = np.linspace(0.0, link.input_range_rad, 20001)
    slope = np.max(np.abs(np.gradient(np.asarray(lk.forward(link, s)), s)))
    return 0.5 * slope * link.input_range_rad / 1000.0


@pytest.mark.parametrize("message", ["SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS"])
@pytest.mark.parametrize("alpha", [0.0, 0.4, math.pi / 4, 1.2, math.pi / 2])
def test_the_pwm_of_a_known_alpha_gives_that_alpha(vehicle, link, message, alpha):
    core, px4 = make(vehicle)
    pwm = pwm_of_alpha(link, alpha)
    send = (lambda t: px4.servo_output_raw(pwm)) if message == "SERVO_OUTPUT_RAW" else (
        lambda t: px4.actuator_output_status(pwm))
    ticks = px4.fly(vehicle.fold.full_fold_time_s + 0.5, report=send)   # a full servo travel and some
    t, est, source, _ = ticks[-1]
    tol = quantisation_tolerance(link) if message == "SERVO_OUTPUT_RAW" else 1e-6
    assert source == "px4_output"
    assert est == pytest.approx(alpha, abs=tol + 1e-6)
    _, _, values = core.status(t)
    assert values["fold_source"] == "px4_output"
    assert values["fold_output"] == f"{message} output 9"
    assert float(values["fold_alpha_px4_rad"]) == pytest.approx(alpha, abs=tol + 1e-4)


def test_the_estimate_moves_at_the_servo_speed_toward_the_output(vehicle, link):
    """The output is the servo's command, not its position: the arm takes the servo's time."""
    core, px4 = make(vehicle)
    ticks = px4.fly(0.5 * vehicle.fold.full_fold_time_s, report=lambda t: px4.servo_output_raw(2000))
    half = ticks[-1][1]
    # half the servo travel in half the full-fold time (less the first report's delay)
    s_half = float(lk.inverse(link, half)) / link.input_range_rad
    assert 0.4 < s_half < 0.5 + 1e-6
    assert ticks[-1][2] == "px4_output"


def _follower(px4, link, delay_s, actuator_set):
    """PX4 that passes the bridge's fold commands on to the output after ``delay_s``."""
    queue = deque()
    state = {"pwm": pwm_of_alpha(link, 0.0)}

    def on_sent(t, msgs):
        for m in msgs:
            m = mav.MAVLink(None).parse_buffer(m.pack(px4.core.enc))[0]
            if m.get_type() != "COMMAND_LONG":
                continue
            if m.command == mav.MAV_CMD_DO_SET_ACTUATOR and actuator_set:
                queue.append((t + delay_s, 1500.0 + 500.0 * m.param1))     # PX4: [-1, 1] -> min..max
            elif m.command == mav.MAV_CMD_DO_SET_SERVO and not actuator_set:
                queue.append((t + delay_s, m.param2))

    def report(t):
        while queue and queue[0][0] <= t:
            state["pwm"] = queue.popleft()[1]
        px4.servo_output_raw(state["pwm"])
    return on_sent, report


@pytest.mark.parametrize("output", ["actuator_set", "servo_pwm"])
def test_a_px4_that_passes_the_command_on_is_followed_without_a_mismatch(vehicle, link, output):
    core, px4 = make(vehicle, fold_output=output)
    on_sent, report = _follower(px4, link, 0.1, output == "actuator_set")
    core.on_fold_setpoint(px4.t, math.pi / 2)
    ticks = []
    for _ in range(int(round((vehicle.fold.full_fold_time_s + 1.5) / DT))):
        tick = px4.fly(DT, report=report, report_every=DT)[-1]
        on_sent(tick[0], tick[3])
        ticks.append(tick)
        assert core.fold_mismatch is None
        level, _, values = core.status(tick[0])
        assert level != "error", values
        # PX4's output shows our commands within 0.1 s (< two 20 Hz reports + 50 ms): confirmed,
        # so the estimate is the command model, without the reports' delay
        assert values["fold_output_confirms"] == "true"
        assert tick[1] == pytest.approx(float(values["fold_alpha_model_rad"]), abs=1e-4)
    assert ticks[-1][2] == "px4_output"
    assert ticks[-1][1] == pytest.approx(math.pi / 2, abs=quantisation_tolerance(link) + 1e-6)
    # the observed estimate is the command model delayed by PX4's 0.1 s: never ahead of it
    assert max(est for _, est, *_ in ticks) <= math.pi / 2 + quantisation_tolerance(link) + 1e-6


def test_a_stuck_px4_output_while_the_command_moves_is_an_error_with_both_values(vehicle, link):
    core, px4 = make(vehicle, fold_output="actuator_set")
    px4.fly(0.5, report=lambda t: px4.servo_output_raw(1000))       # at rest at alpha = 0
    core.on_fold_setpoint(px4.t, math.pi / 2)
    ticks = []
    for _ in range(int(round(0.4 / DT))):
        ticks += px4.fly(DT, report=lambda t: px4.servo_output_raw(1000), report_every=DT)
        if ticks[-1][0] - ticks[0][0] > 2 / core.cfg.fold_output_rate_hz + 0.05 + DT:
            assert core.fold_confirmed is False                     # our command is overdue at PX4
    assert core.fold_mismatch is None                               # within the window: latency
    # the estimate followed the command only while PX4 could still be on its way to it:
    # at most the fold rate for two report periods + 50 ms (+ one tick)
    allow = 2 / core.cfg.fold_output_rate_hz + 0.05 + 2 * DT
    assert max(a for _, a, *_ in ticks) <= vehicle.fold.max_rate_rad_s * allow
    ticks += px4.fly(vehicle.fold.full_fold_time_s + 0.5, report=lambda t: px4.servo_output_raw(1000))
    t = ticks[-1][0]
    level, text, values = core.status(t)
    assert level == "error" and values["fold_output_mismatch"] == "true"
    assert "1000 us" in text and "alpha 0.000 rad" in text and f"alpha {math.pi / 2:.3f} rad" in text
    assert float(values["fold_alpha_cmd_rad"]) == pytest.approx(math.pi / 2, abs=1e-3)
    assert float(values["fold_alpha_px4_rad"]) == pytest.approx(0.0, abs=1e-6)
    # the estimate believes PX4's output (the arm cannot be where PX4 does not drive it) ...
    assert ticks[-1][1] == pytest.approx(0.0, abs=1e-6)
    # ... while the command model alone would claim the fold happened
    assert float(values["fold_alpha_model_rad"]) == pytest.approx(math.pi / 2, abs=2e-3)
    # PX4 starts passing the command: the mismatch clears
    px4.fly(0.2, report=lambda t: px4.servo_output_raw(2000))
    assert core.fold_mismatch is None and core.status(px4.t)[2]["fold_output_mismatch"] == "false"


def test_the_mismatch_needs_fold_output_mismatch_s(vehicle):
    core, px4 = make(vehicle, fold_output_mismatch_s=0.5)
    px4.fly(0.2, report=lambda t: px4.servo_output_raw(1000))
    core.on_fold_setpoint(px4.t, math.pi / 2)
    t_cmd = px4.t
    seen = None
    for _ in range(int(round(2.0 / DT))):
        tick = px4.fly(DT, report=lambda t: px4.servo_output_raw(1000), report_every=DT)[-1]
        if core.fold_mismatch is not None and seen is None:
            seen = tick[0]
    # the command is more than 0.1 rad from alpha 0 once the rate limiter has moved it that far;
    # every command of the last 0.5 s is that far 0.5 s later (PX4 could still be passing an
    # older one on), and that has to last 0.5 s
    t_gap = t_cmd + 0.1 / vehicle.fold.max_rate_rad_s
    assert seen is not None and t_gap + 1.0 - DT <= seen <= t_gap + 1.0 + 3 * DT


def test_without_reports_the_command_model_and_says_so(vehicle):
    core, px4 = make(vehicle)
    core.on_fold_setpoint(px4.t, math.pi / 2)
    ticks = px4.fly(vehicle.fold.full_fold_time_s + 0.5)
    assert {s for _, _, s, _ in ticks} == {"command_model"}
    assert ticks[-1][1] == pytest.approx(math.pi / 2, abs=2e-3)   # today's behaviour
    level, _, values = core.status(px4.t)
    assert values["fold_source"] == "command_model" and values["fold_output"] == "no report yet"
    assert values["fold_output_mismatch"] == "false"
    # reports start: PX4's output; they stop: back to the model after fold_output_timeout_s
    ticks = px4.fly(0.3, report=lambda t: px4.servo_output_raw(2000))
    assert ticks[-1][2] == "px4_output"
    t_last = px4.t
    ticks = px4.fly(1.0)
    switched = next(t for t, _, s, _ in ticks if s == "command_model")
    assert t_last + core.cfg.fold_output_timeout_s - 0.05 - DT <= switched <= t_last + 0.5 + DT
    assert any("alpha from the command model" in line for line in core.log)


def test_unusable_reports_are_not_taken(vehicle):
    core, px4 = make(vehicle)
    ticks = px4.fly(0.3, report=lambda t: px4.servo_output_raw(0))        # output 9 unused
    assert ticks[-1][2] == "command_model"
    assert "is 0 (unused" in core.status(px4.t)[2]["fold_output"]
    ticks = px4.fly(0.3, report=lambda t: px4.servo_output_raw(1500, port=1))   # another port
    assert ticks[-1][2] == "command_model"
    ticks = px4.fly(0.3, report=lambda t: px4.actuator_output_status(1500, output=9, active=8))
    assert ticks[-1][2] == "command_model"
    assert "8 active outputs" in core.status(px4.t)[2]["fold_output"]
    assert core.counts["fold_output_unusable"] >= 12 and core.counts["fold_output_reports"] == 0
    # on port 1 when configured so
    core, px4 = make(vehicle, fold_output_port=1)
    ticks = px4.fly(0.3, report=lambda t: px4.servo_output_raw(1500, port=1))
    assert ticks[-1][2] == "px4_output"


def test_the_estimate_used_for_the_setpoints_is_the_observed_one(vehicle, link):
    """ODOMETRY to EKF2 is expressed for the FC with the observed alpha, not the command's."""
    from scipy.spatial.transform import Rotation
    core, px4 = make(vehicle, odometry_rate_hz=50.0)
    core.on_fold_setpoint(px4.t, math.pi / 2)
    px4.fly(vehicle.fold.full_fold_time_s + 0.5, report=lambda t: px4.servo_output_raw(1000))  # PX4: alpha 0
    core.on_odometry(px4.t, px4.t, [0, 0, -1], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
    (m,) = [mav.MAVLink(None).parse_buffer(x.pack(core.enc))[0] for x in core.odometry_tick(px4.t)]
    yaw = Rotation.from_quat([m.q[1], m.q[2], m.q[3], m.q[0]]).as_euler("ZYX")[0]
    assert yaw == pytest.approx(0.0, abs=1e-6)                      # alpha/2 of the observed alpha 0


@pytest.mark.parametrize("kw, match", [(dict(fold_output_port=2), "fold_output_port"),
                                       (dict(fold_output_timeout_s=0.05), "fold_output_timeout_s"),
                                       (dict(fold_output_mismatch_rad=0.0), "mismatch")])
def test_bad_fold_output_config(vehicle, kw, match):
    with pytest.raises(ValueError, match=match):
        BridgeConfig(**kw)
