"""morpho_sim.absurd and the absurd_input fault: when injections are due, which variant, and that
the simulated PX4's extra MAVLink messages are well-formed frames carrying the absurd values."""
import math

import pytest

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_sim.absurd import ABSURD_INPUTS, PX4_INPUTS, ROS_INPUTS, VARIANTS, Injector
from morpho_sim.faults import FaultInjector, FaultSchedule, parse_fault_spec
from morpho_sim.mavlink_link import mavlink2
from morpho_sim.px4_sitl import Px4Sitl, SitlConfig


def test_injector_rate_cycle_and_restart():
    # (that each variant is refused by its receivers is test/test_fuzz_flight.py's, through the graph)
    assert set(VARIANTS) == set(ABSURD_INPUTS) and set(PX4_INPUTS).isdisjoint(ROS_INPUTS)
    inj = Injector(ROS_INPUTS)
    got = []
    for k in range(375):                               # 1.5 s at 250 Hz, 20 Hz of mocap injections
        got += inj.due(k * 0.004, (("mocap", 20.0), ("px4_imu", 20.0)))
    assert [n for n, _ in got] == ["mocap"] * 30       # px4_imu is not this sender's
    labels = [v.label for _, v in got]
    assert labels[:len(VARIANTS["mocap"])] == [v.label for v in VARIANTS["mocap"]]
    assert labels[len(VARIANTS["mocap"])] == VARIANTS["mocap"][0].label      # cycles
    assert inj.due(2.0, ()) == []                      # the fault ended
    assert [n for n, _ in inj.due(5.0, (("mocap", 20.0),))] == ["mocap"]      # a new window starts at once


def test_absurd_input_spec_is_validated():
    f = parse_fault_spec("absurd_input@2:1.5,input=odometry,rate_hz=10")
    assert f.param("input") == "odometry" and f.param("rate_hz") == 10.0
    st = FaultSchedule((f,)).state(2.5)
    assert st.absurd == (("odometry", 10.0),) and not st.nominal
    assert FaultSchedule((f,)).state(4.0).absurd == ()
    for bad in ("absurd_input@2:1,input=nothing", "absurd_input@2,input=imu", "absurd_input@2:1,input=imu,rate_hz=0"):
        with pytest.raises(ConfigError):
            parse_fault_spec(bad)


def test_the_simulated_px4s_absurd_messages_are_frames_a_parser_reads_back():
    specs = [parse_fault_spec(f"absurd_input@0:1,input={n}") for n in PX4_INPUTS]
    sitl = Px4Sitl(load_vehicle(), SitlConfig(fault_clock="sim"), faults=FaultInjector(FaultSchedule(tuple(specs))))
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    seen = {}
    for _ in range(250):
        sitl.step(1)
        for msg in sitl.drain():
            if not hasattr(msg, "absurd_label"):
                continue
            back = parser.parse_char(msg.pack(sitl.enc))
            assert back is not None and back.get_type() == msg.get_type(), msg.absurd_label
            seen[msg.absurd_label] = back
    assert len({label.split(":")[0] for label in seen}) == len(PX4_INPUTS)
    assert seen["px4_imu: gyro FLT_MAX"].xgyro == pytest.approx(3.4028234663852886e38)
    assert math.isnan(seen["px4_param: MC_ROLLRATE_K NaN"].param_value)
    assert seen["px4_battery: 127 %"].battery_remaining == 127
    assert list(seen["px4_battery: 655 V"].voltages) == [65534] * 10
