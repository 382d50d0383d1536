"""The UART link model: budget, serialization latency, drops, PX4's stream-rate scaling, counts."""
import math
import os

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_sim.px4_sitl import Px4Sitl, SitlConfig  # noqa: E402
from morpho_sim.uart_link import (Px4StreamScheduler, Serializer, UartLink, parse_link_spec, px4_datarate,  # noqa: E402
                                  px4_rate_mult, wire_bytes_per_s)
from morpho_model.vehicle import load_vehicle  # noqa: E402

SIZES = {i: c.unpacker.size + 12 for i, c in mav.mavlink_map.items()}
HB, IMU, ATT = mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_HIGHRES_IMU, mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


# --- the link spec ------------------------------------------------------------------------------
def test_spec_parses_udp_and_serial():
    assert parse_link_spec("udp").kind == "udp"
    s = parse_link_spec("serial:921600")
    assert (s.kind, s.baud, s.mav_rate, s.text) == ("serial", 921600, 0, "serial:921600")
    s = parse_link_spec(" serial:57600:3000 ")
    assert (s.baud, s.mav_rate, s.text) == (57600, 3000, "serial:57600:3000")


@pytest.mark.parametrize("text, words", [
    ("serial", "expected"), ("tcp:5760", "expected"), ("serial:fast", "not an integer"),
    ("serial:921601", "not one PX4 opens"), ("serial:921600:-1", "outside"), ("serial:921600:x", "not an integer"),
    ("serial:921600:1:2", "expected"), ("", "expected")])
def test_a_bad_spec_names_what_is_wrong(text, words):
    with pytest.raises(ValueError, match=words):
        parse_link_spec(text)


# --- budget and latency ---------------------------------------------------------------------------
def test_budget_is_a_tenth_of_the_baud_rate_and_px4_takes_half_by_default():
    assert wire_bytes_per_s(921600) == 92160.0              # 8N1: 10 bits per byte
    assert wire_bytes_per_s(57600) == 5760.0
    assert px4_datarate(921600) == 46080                    # MAV_x_RATE 0: baud / 20
    assert px4_datarate(921600, 80000) == 80000
    assert px4_datarate(57600) == 2880


def test_a_frame_takes_its_bytes_over_the_rate_and_frames_queue_behind_each_other():
    s = Serializer(92160.0, 4096)
    d1 = s.offer(1.0, 75)
    assert d1 == pytest.approx(1.0 + 75 / 92160)
    d2 = s.offer(1.0, 60)                                    # behind the first one
    assert d2 == pytest.approx(1.0 + 135 / 92160)
    assert s.fill(1.0) == 135
    assert s.deliver(1.0 + 74 / 92160) == []                 # the last byte is not out yet
    assert [t for t, _ in s.deliver(d1)] == [pytest.approx(d1)]
    d3 = s.offer(2.0, 10)                                    # an idle wire: no queue
    assert d3 == pytest.approx(2.0 + 10 / 92160)
    assert len(s.deliver(10.0)) == 2 and s.pending == 0
    sm = s.summary()
    assert sm["bytes"] == 145 and sm["frames"] == 3
    assert sm["latency_max_s"] == pytest.approx(135 / 92160)


def test_a_frame_that_does_not_fit_the_buffer_is_dropped_whole_and_counted():
    s = Serializer(1000.0, 100)
    assert s.offer(0.0, 60, msg_id=IMU) is not None
    assert s.offer(0.0, 60, msg_id=IMU) is None              # 40 bytes free
    assert s.offer(0.0, 40, msg_id=ATT) is not None          # exactly fits
    assert s.offer(0.03, 30, msg_id=ATT) is not None         # 30 bytes went out in 30 ms
    sm = s.summary(lambda i: mav.mavlink_map[i].msgname)
    assert (sm["dropped"], sm["dropped_bytes"]) == (1, 60)
    assert sm["by_message"]["HIGHRES_IMU"] == pytest.approx(
        {"frames": 1, "bytes": 60, "dropped": 1, "bytes_per_frame": 60.0, "bytes_per_s": 2000.0})
    assert sm["max_fill_bytes"] == 100


def test_a_sustained_overload_delivers_at_the_wire_rate_and_drops_the_rest():
    s = Serializer(5760.0, 1500)
    n_in = 0
    for k in range(1000):                                    # 75-byte frames at 250 Hz for 4 s: 18,750 B/s
        n_in += s.offer(k * 0.004, 75) is not None
    delivered = s.deliver(4.0)
    assert s.dropped > 0 and n_in + s.dropped == 1000
    assert len(delivered) * 75 <= 5760 * 4.0 + 75            # never faster than the wire


# --- PX4's rate multiplier ---------------------------------------------------------------------------
def _rate_mult_by_hand(streams, datarate):
    """update_rate_mult() as written in PX4's mavlink_main.cpp, derived here separately:
    const_rate / rate = sum of size * 1e6 / interval_us; mult = (datarate - const_rate) / rate,
    min(1, .) without flow control, constrained to [0.05, 1]."""
    const_rate = sum(size * 1e6 / (iv * 1e6) for size, iv, c in streams if c and 0 < iv < math.inf)
    rate = sum(size * 1e6 / (iv * 1e6) for size, iv, c in streams if not c and 0 < iv < math.inf)
    m = (datarate - const_rate) / rate if rate > 0 else 1.0
    return max(0.05, min(1.0, min(1.0, m)))


@pytest.mark.parametrize("baud", [57600, 115200, 230400, 460800, 921600])
def test_rate_mult_matches_px4s_formula_for_the_simulated_streams(baud):
    streams = [(SIZES[HB], 1.0, True), (SIZES[ATT], 1 / 250, False), (SIZES[IMU], 1 / 250, False),
               (SIZES[mav.MAVLINK_MSG_ID_BATTERY_STATUS], 1.0, False), (SIZES[36], 1.0, False), (SIZES[375], math.inf, False)]
    dr = px4_datarate(baud)
    assert px4_rate_mult(streams, dr) == pytest.approx(_rate_mult_by_hand(streams, dr))


def test_rate_mult_values_worked_out():
    # HIGHRES_IMU 75 B and ATTITUDE_QUATERNION 60 B at 250 Hz: 33,750 B/s of variable streams
    streams = [(75, 0.004, False), (60, 0.004, False), (21, 1.0, True)]
    assert px4_rate_mult(streams, 46080) == 1.0                             # fits 921600 baud
    assert px4_rate_mult(streams, 11520) == pytest.approx((11520 - 21) / 33750)   # 230400 baud
    assert px4_rate_mult(streams, 2880) == pytest.approx((2880 - 21) / 33750)
    assert px4_rate_mult(streams, 1000) == 0.05                             # floor: always something
    assert px4_rate_mult(streams, 67500, flow_control=True) == 1.0          # constrained to 1 in any case
    assert px4_rate_mult([(21, 1.0, True)], 10) == 1.0                       # nothing to scale


def test_the_scheduler_sends_a_scaled_stream_at_the_scaled_rate_and_heartbeat_unscaled():
    sched = Px4StreamScheduler(datarate=11520, sizes={IMU: 75, ATT: 60, HB: 21}, const_ids=(HB,))
    sched.configure({IMU: 0.004, ATT: 0.004, HB: 1.0})
    mult = (11520 - 21) / 33750
    assert sched.rate_mult == pytest.approx(mult)
    assert sched.interval_us(IMU) == int(4000 / mult)       # PX4: int interval /= rate_mult
    assert sched.interval_us(HB) == 1_000_000
    sent = {IMU: 0, HB: 0}
    for k in range(2500):                                     # 10 s of 250 Hz offers
        t = k * 0.004
        sent[IMU] += sched.admit(IMU, t)
        if k % 250 == 0:
            sent[HB] += sched.admit(HB, t)
    assert sent[HB] == 10
    # a 4 ms offer grid can only hit multiples of 4 ms: the rate lies between the grid's neighbours
    period = sched.interval_us(IMU) * 1e-6
    assert 10 / (math.ceil(period / 0.004) * 0.004) - 1 <= sent[IMU] <= 10 / (math.floor(period / 0.004) * 0.004) + 1
    s = sched.summary(lambda i: mav.mavlink_map[i].msgname)
    assert s["scaled_streams"] == ["ATTITUDE_QUATERNION", "HIGHRES_IMU"]
    assert s["streams"]["HIGHRES_IMU"]["offered"] == 2500 and s["streams"]["HIGHRES_IMU"]["sent"] == sent[IMU]


def test_unscaled_streams_pass_every_offer():
    sched = Px4StreamScheduler(datarate=46080, sizes={IMU: 75, ATT: 60}, const_ids=())
    sched.configure({IMU: 0.004, ATT: 0.004})
    assert sched.rate_mult == 1.0
    assert all(sched.admit(IMU, k * 0.004) for k in range(1000))


def test_a_changed_interval_rescales():
    sched = Px4StreamScheduler(datarate=11520, sizes={IMU: 75, ATT: 60})
    sched.configure({IMU: 0.004, ATT: 0.004})
    before = sched.rate_mult
    sched.configure({IMU: 0.004, ATT: math.inf})             # SET_MESSAGE_INTERVAL -1: attitude off
    assert before < 1.0 and sched.rate_mult == pytest.approx(min(1.0, 11520 / 18750))
    assert sched.rate_mult_min == pytest.approx(before)


# --- the whole link with the simulated PX4's traffic ------------------------------------------------
def _fly_sitl_over(spec_text, seconds=4.0):
    sitl = Px4Sitl(load_vehicle(), SitlConfig())
    uart = UartLink(parse_link_spec(spec_text), SIZES, (HB,))
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(int(seconds / sitl.dt)):
        sitl.step(1)
        uart.scheduler.configure(sitl._intervals)
        for msg in sitl.drain():
            mid = msg.get_msgId()
            if uart.scheduler.is_stream(mid) and not uart.scheduler.admit(mid, sitl.t):
                continue
            uart.offer_down(sitl.t, mid, len(msg.pack(enc)), msg)
        uart.down.deliver(sitl.t)
    return uart.summary(lambda i: mav.mavlink_map[i].msgname)


def test_the_simulated_px4s_streams_fit_921600_baud_unscaled_and_the_counts_add_up():
    s = _fly_sitl_over("serial:921600")
    down = s["down"]
    assert s["px4_streams"]["rate_mult"] == 1.0 and s["px4_streams"]["scaled_streams"] == []
    assert down["dropped"] == 0
    assert sum(r["bytes"] for r in down["by_message"].values()) == down["bytes"]
    imu = down["by_message"]["HIGHRES_IMU"]
    # HIGHRES_IMU's frame: 10 header + at most 63 payload + 2 checksum bytes (MAVLink 2 truncates zeros)
    assert 12 < imu["bytes_per_frame"] <= 75
    assert imu["frames"] == pytest.approx(250 * 4.0, abs=2)
    assert down["bytes_per_s"] == pytest.approx(down["bytes"] / (4.0 - 0.004), rel=0.01)
    assert down["pct_of_wire"] == pytest.approx(100 * down["bytes_per_s"] / 92160)


def test_the_simulated_px4s_streams_are_scaled_on_a_slow_link():
    s = _fly_sitl_over("serial:115200")
    ps = s["px4_streams"]
    assert ps["rate_mult"] < 1.0
    assert ps["rate_mult"] == pytest.approx(_rate_mult_by_hand(
        [(ps["streams"][n]["px4_size_bytes"], 1 / ps["streams"][n]["configured_hz"], n == "HEARTBEAT")
         for n in ps["streams"]], 5760))
    assert "HIGHRES_IMU" in ps["scaled_streams"] and "HEARTBEAT" not in ps["scaled_streams"]
    imu = ps["streams"]["HIGHRES_IMU"]
    assert imu["sent"] < imu["offered"]
    # what PX4 lets through stays within its data rate (plus what is not a stream)
    assert s["down"]["bytes_per_s"] <= 5760 * 1.05
