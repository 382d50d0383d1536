"""The fault model (morpho_sim.faults): parsing and validation, schedule semantics, and each
injection point (mocap, plant, UDP link, simulated PX4) on its own. Fast, no ROS."""
import math
from pathlib import Path

import numpy as np
import pytest

from morpho_control.estimator import STATUS_FROZEN, MocapEstimator
from morpho_model.config import ConfigError
from morpho_model.paths import config_path
from morpho_model.vehicle import load_vehicle
from morpho_sim.faults import (FAULT_KINDS, NOMINAL, Fault, FaultInjector, FaultSchedule,
                               load_fault_file, parse_fault_spec, parse_kill_spec, save_fault_file,
                               schedule_from_cli)
from morpho_sim.mavlink_link import UdpMavlinkLink, free_udp_port
from morpho_sim.plant import Plant
from morpho_sim.sensors import Mocap

V = load_vehicle()


def schedule(*specs) -> FaultSchedule:
    return FaultSchedule([parse_fault_spec(s) for s in specs])


# --- parsing -------------------------------------------------------------------------------

@pytest.mark.parametrize("spec,kind,start,duration,params", [
    ("mocap_dropout@5:1.5", "mocap_dropout", 5.0, 1.5, {}),
    ("mocap_dropout@5", "mocap_dropout", 5.0, math.inf, {}),
    (" mocap_freeze@2:inf ", "mocap_freeze", 2.0, math.inf, {}),
    ("mocap_latency@1:3,latency_s=0.15", "mocap_latency", 1.0, 3.0, {"latency_s": 0.15}),
    ("motor_loss@6,motor=0,loss=0.3", "motor_loss", 6.0, math.inf, {"motor": 0, "loss": 0.3}),
    ("fold_stuck@3", "fold_stuck", 3.0, math.inf, {}),
    ("fold_slow@0:10,rate_scale=0.3", "fold_slow", 0.0, 10.0, {"rate_scale": 0.3}),
    ("wind_gust@4:2,speed_mps=5,heading_deg=90", "wind_gust", 4.0, 2.0,
     {"speed_mps": 5.0, "heading_deg": 90.0, "shape": "one_minus_cos"}),
    ("mavlink_loss@3:10,prob=0.3", "mavlink_loss", 3.0, 10.0, {"prob": 0.3, "direction": "both"}),
    ("mavlink_cut@8:4,direction=up", "mavlink_cut", 8.0, 4.0, {"direction": "up"}),
])
def test_spec_parses_with_defaults_and_round_trips(spec, kind, start, duration, params):
    f = parse_fault_spec(spec)
    assert (f.kind, f.start_s, f.duration_s, dict(f.params)) == (kind, start, duration, params)
    assert parse_fault_spec(f.spec) == f
    assert fault_from_dict_round_trip(f) == f


def fault_from_dict_round_trip(f: Fault) -> Fault:
    from morpho_sim.faults import fault_from_mapping

    return fault_from_mapping(f.to_dict(), "<memory>", "faults[0]")


def test_kill_spec():
    f = parse_kill_spec("position_controller@6.5")
    assert (f.kind, f.start_s, f.param("node")) == ("node_kill", 6.5, "position_controller")
    assert FaultSchedule([f]).node_kills() == [("position_controller", 6.5)]


@pytest.mark.parametrize("spec,reason", [
    ("", "empty"),
    ("mocap_dropout", "KIND@START"),
    ("flux_capacitor@1", "unknown fault kind 'flux_capacitor'"),
    ("mocap_dropout@-1:2", "must be >= 0"),
    ("mocap_dropout@nan", "must be finite"),
    ("mocap_dropout@1:0", "must be > 0"),
    ("mocap_dropout@1:2:3", "START or START:DURATION"),
    ("mocap_dropout@x", "not a number"),
    ("mocap_dropout@1,foo=2", "unknown parameter 'foo'"),
    ("motor_loss@1,loss=0.2", "needs motor"),
    ("motor_loss@1,motor=4,loss=0.2", "motor: must be in [0, 3] (got 4)"),
    ("motor_loss@1,motor=1.5,loss=0.2", "not an integer"),
    ("motor_loss@1,motor=1,loss=1.2", "loss: must be <= 1.0"),
    ("motor_loss@1,motor=1,motor=2,loss=0.2", "given twice"),
    ("motor_loss@1,motor", "KEY=VALUE"),
    ("wind_gust@1,speed_mps=3", "needs a finite duration"),
    ("wind_gust@1:2,speed_mps=inf", "must be finite"),
    ("wind_gust@1:2,speed_mps=3,shape=square", "must be one of"),
    ("mavlink_cut@1:2,direction=sideways", "must be one of"),
    ("fold_slow@1,rate_scale=0", "must be > 0"),
])
def test_bad_spec_is_one_config_error_naming_the_spec(spec, reason):
    with pytest.raises(ConfigError) as exc:
        parse_fault_spec(spec)
    assert exc.value.field == "--fault" and exc.value.value == spec.strip()
    assert reason in str(exc.value)


def test_bad_kill_spec():
    for bad, reason in (("position_controller", "NODE@T"), ("9lives@3", "not a node name"),
                        ("sim@-2", "must be >= 0")):
        with pytest.raises(ConfigError, match=reason):
            parse_kill_spec(bad)


def test_every_kind_is_documented_in_the_help():
    from morpho_sim.faults import fault_help

    text = fault_help()
    assert all(k in text for k in FAULT_KINDS)


# --- files --------------------------------------------------------------------------------

def test_shipped_fault_files_load():
    files = sorted(Path(config_path("faults")).glob("*.yaml"))
    assert len(files) >= 5
    kinds = set()
    for p in files:
        s = load_fault_file(p)
        assert s and s.description, p
        kinds |= {f.kind for f in s}
    assert kinds >= {"mocap_dropout", "motor_loss", "wind_gust", "fold_stuck", "mavlink_cut"}


def test_fault_file_round_trip_and_mixed_items(tmp_path):
    p = tmp_path / "f.yaml"
    p.write_text("description: mixed\nfaults:\n"
                 "  - {kind: mocap_dropout, start_s: 5, duration_s: 1.5}\n"
                 "  - {kind: motor_loss, start_s: 6, motor: 2, loss: 0.25}\n"
                 "  - {kind: mocap_freeze, start_s: 1, duration_s: .inf}\n"
                 "  - \"wind_gust@4:2,speed_mps=5\"\n"
                 "  - {kind: node_kill, start_s: 7, node: state_estimator}\n")
    s = load_fault_file(p)
    assert [f.kind for f in s] == ["mocap_dropout", "motor_loss", "mocap_freeze", "wind_gust", "node_kill"]
    assert s.faults[2].duration_s == math.inf
    out = save_fault_file(s, tmp_path / "g.yaml", header="copy")
    assert load_fault_file(out) == s
    merged = schedule_from_cli(["fold_stuck@3"], [p], ["sim@9"])
    assert len(merged) == 7 and merged.node_kills() == [("state_estimator", 7.0), ("sim", 9.0)]


@pytest.mark.parametrize("text,field,reason", [
    ("", "<root>", "empty"),
    ("faults: [\n", "<yaml>", "malformed YAML"),
    ("description: x\n", "faults", "missing"),
    ("faults: {kind: mocap_dropout}\n", "faults", "must be a list"),
    ("faults:\n  - {kind: mocap_dropout}\n", "faults[0].start_s", "missing"),
    ("faults:\n  - {kind: mocap_dropout, start_s: '5'}\n", "faults[0].start_s", "must be a number"),
    ("faults:\n  - {kind: motor_loss, start_s: 1, motor: 0, loss: .nan}\n", "faults[0].loss", "finite"),
    ("faults:\n  - {kind: motor_loss, start_s: 1, motor: 0, loss: 0.5, torque: 1}\n", "faults[0].torque",
     "unknown parameter"),
    ("faults:\n  - {kind: mocap_dropout, start_s: 1}\nextra: 1\n", "extra", "unknown key"),
    ("faults:\n  - {kind: warp, start_s: 1}\n", "faults[0].kind", "unknown fault kind"),
    ("faults:\n  - 42\n", "faults[0]", "must be a mapping"),
    ("faults:\n  - {kind: node_kill, start_s: 1, node: sim, duration_s: 2}\n", "faults[0].duration_s",
     "instantaneous"),
])
def test_bad_fault_file_names_file_field_and_reason(tmp_path, text, field, reason):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_fault_file(p)
    assert exc.value.file == str(p) and exc.value.field == field
    assert reason in str(exc.value)


def test_scenario_file_faults(tmp_path):
    from morpho_sim.scenarios import load_scenario, load_scenario_file

    base = config_path("scenarios/gap.yaml").read_text()
    p = tmp_path / "sc.yaml"
    p.write_text(base + "faults:\n  - {kind: fold_stuck, start_s: 2.0}\n")
    world, mission, faults = load_scenario(p)
    assert faults.specs == ["fold_stuck@2"]
    assert len(load_scenario_file(p)) == 2
    p.write_text(base + "faults:\n  - {kind: fold_stuck}\n")
    with pytest.raises(ConfigError, match="faults\\[0\\].start_s"):
        load_scenario(p)


def test_sim_refuses_what_it_cannot_inject():
    schedule("mocap_dropout@1:1", "wind_gust@1:1,speed_mps=2").check_supported("sim")
    for spec in ("mavlink_loss@1,prob=0.5", "mavlink_cut@1:2"):
        with pytest.raises(ConfigError, match="morpho run --fault"):
            schedule(spec).check_supported("sim")
    with pytest.raises(ConfigError, match="--kill"):
        FaultSchedule([parse_kill_spec("sim@3")]).check_supported("sim")
    FaultSchedule([parse_kill_spec("sim@3"), parse_fault_spec("mavlink_cut@1:2")]).check_supported("graph")


# --- schedule semantics ----------------------------------------------------------------------

def test_state_combines_overlapping_faults():
    s = schedule("motor_loss@1,motor=0,loss=0.5", "motor_loss@2:1,motor=0,loss=0.5",
                 "mocap_latency@0:5,latency_s=0.1", "mocap_latency@1:1,latency_s=0.3",
                 "mavlink_loss@0:5,prob=0.5,direction=up", "mavlink_loss@0:5,prob=0.5",
                 "fold_slow@0:3,rate_scale=0.5", "fold_slow@1:1,rate_scale=0.5")
    assert s.state(0.5).motor_health == (1.0, 1.0, 1.0, 1.0)
    st = s.state(2.5)
    assert st.motor_health == (0.25, 1.0, 1.0, 1.0)
    assert st.mocap_extra_latency_s == 0.1
    assert s.state(1.5).mocap_extra_latency_s == 0.3
    assert st.link_loss_up == pytest.approx(0.75) and st.link_loss_down == pytest.approx(0.5)
    assert s.state(1.5).fold_rate_scale == 0.25 and st.fold_rate_scale == 0.5
    assert s.state(10.0).motor_health == (0.5, 1.0, 1.0, 1.0)
    assert FaultSchedule().state(1.0) is NOMINAL and NOMINAL.nominal


def test_active_interval_is_half_open():
    s = schedule("mocap_dropout@2:1")
    assert [s.state(t).mocap_dropout for t in (1.999, 2.0, 2.999, 3.0)] == [False, True, True, False]


def test_gust_profiles():
    s = schedule("wind_gust@2:2,speed_mps=6,heading_deg=90")
    assert np.allclose(s.gust_wind_ned(1.9), 0.0) and np.allclose(s.gust_wind_ned(4.0), 0.0)
    assert np.allclose(s.gust_wind_ned(3.0), [0.0, 6.0, 0.0], atol=1e-12)       # peak at mid-gust
    assert np.allclose(s.gust_wind_ned(2.5), [0.0, 3.0, 0.0], atol=1e-12)       # 1-cos: half at 1/4
    step = schedule("wind_gust@2:2,speed_mps=6,shape=step")
    assert np.allclose(step.gust_wind_ned(2.01), [6.0, 0.0, 0.0])


def test_injector_clock_cache_and_transitions():
    inj = FaultInjector(schedule("mocap_dropout@1:1", "motor_loss@1.5,motor=3,loss=1"), epoch_s=None)
    assert not inj.started and inj.state(100.0) is NOMINAL and inj.transitions(100.0) == []
    inj.start(10.0)
    inj.start(20.0)                                   # only the first start counts
    assert inj.epoch_s == 10.0
    assert inj.state(10.5) is NOMINAL
    a = inj.state(11.2)
    assert a.mocap_dropout and inj.state(11.3) is a  # cached between boundaries
    assert inj.state(11.6).motor_health == (1.0, 1.0, 1.0, 0.0)
    assert inj.transitions(11.2) == ["fault mocap_dropout@1:1 started"]
    assert inj.transitions(13.0) == ["fault motor_loss@1.5,loss=1,motor=3 started",
                                     "fault mocap_dropout@1:1 ended"]
    assert inj.transitions(20.0) == []


def test_packet_loss_is_seeded_and_has_its_rate():
    def drops(seed):
        inj = FaultInjector(schedule("mavlink_loss@1:10,prob=0.3,direction=down"), seed=seed)
        return [inj.drop_packet(1.0 + i * 1e-3, "down") for i in range(4000)], inj

    a, inj = drops(1)
    assert a == drops(1)[0] and a != drops(2)[0]
    assert 0.27 < np.mean(a) < 0.33 and inj.dropped["down"] == sum(a)
    assert not any(inj.drop_packet(2.0, "up") for _ in range(100))      # other direction intact
    cut = FaultInjector(schedule("mavlink_cut@0:1"))
    assert all(cut.drop_packet(0.5, d) for d in ("up", "down")) and not cut.drop_packet(1.0, "up")


# --- injection points --------------------------------------------------------------------------

def fly_mocap(faults, t_end=3.0, latency_s=0.01):
    m = Mocap(latency_s=latency_s, noise=True, dropout_prob=0.0, seed=3,
              faults=FaultInjector(faults))
    out = []
    t = 0.0
    while t < t_end:
        if m.due(t):
            m.measure(t, [0.1 * t, 0.0, -1.0], np.eye(3))
        for s in m.poll(t):
            assert t >= s.arrival_s - 1e-9          # never delivered before it arrives
            out.append(s)
        t = round(t + 0.001, 9)
    return m, out


def test_mocap_dropout_freeze_latency():
    m, out = fly_mocap(schedule("mocap_dropout@1:0.5"))
    stamps = np.array([s.stamp_s for s in out])
    assert not np.any((stamps >= 1.0) & (stamps < 1.5)) and np.any(stamps >= 1.5)
    assert m.n_dropped == pytest.approx(60, abs=1)                      # 0.5 s at 120 Hz

    m, out = fly_mocap(schedule("mocap_freeze@1:0.5"))
    frozen = [s for s in out if 1.0 <= s.stamp_s < 1.5]
    assert len(frozen) >= 59 and m.n_frozen == len(frozen)
    assert all(np.array_equal(s.pos_ned, frozen[0].pos_ned) and np.array_equal(s.quat_xyzw, frozen[0].quat_xyzw)
               for s in frozen)
    assert len({s.stamp_s for s in frozen}) == len(frozen)               # stamps advance
    est = MocapEstimator()
    status = []
    for s in out:
        est.on_pose(s.stamp_s, s.pos_ned, s.quat_xyzw)
        status.append(est.estimate(s.arrival_s).status)
    assert STATUS_FROZEN in status and status[-1] == "ok"                 # detected, then recovered

    _, out = fly_mocap(schedule("mocap_latency@1:0.5,latency_s=0.2"))
    lat = np.array([s.arrival_s - s.stamp_s for s in out])
    st = np.array([s.stamp_s for s in out])
    assert np.allclose(lat[(st >= 1.0) & (st < 1.5)], 0.21)
    assert np.allclose(lat[st < 1.0], 0.01)
    stamps = [s.stamp_s for s in out]
    assert stamps == sorted(stamps)              # in order: newer samples wait behind late ones


def hover_plant(faults):
    p = Plant(V, 1000.0, faults=FaultInjector(faults), drag=None)
    p.reset((0.0, 0.0, -1.0))
    return p


def test_motor_loss_scales_thrust_and_reaction_moment():
    p = hover_plant(schedule("motor_loss@0.1,motor=2,loss=0.4"))
    T = p.hover_thrusts()
    p.step(T, dt=0.05)
    assert np.allclose(p.thrusts, T)
    p.step(T, dt=0.5)                                                       # 16 motor time constants
    assert p.thrusts[2] == pytest.approx(0.6 * T[2], rel=1e-3)
    assert np.allclose(np.delete(p.thrusts, 2), np.delete(T, 2))
    out = hover_plant(schedule("motor_loss@0,motor=0,loss=1"))
    out.step(np.full(4, 8.0), dt=0.5)
    assert out.thrusts[0] == pytest.approx(0.0, abs=1e-4)                 # a dead motor, not idle


def test_fold_stuck_and_slow():
    p = hover_plant(schedule("fold_stuck@0:0.5"))
    p.step(p.hover_thrusts(), alpha_cmd_rad=math.pi / 2, dt=0.4)
    a0 = p.fold.alpha_rad
    assert a0 < 1e-9 and p.state.alpha_rate_rad_s == 0.0
    p.step(p.hover_thrusts(), dt=V.fold.full_fold_time_s + 0.3)           # freed: moves on to the command
    assert p.fold.alpha_rad == pytest.approx(math.pi / 2, abs=1e-3)

    def fold_time(faults):
        q = hover_plant(faults)
        q.set_command(q.hover_thrusts(), math.pi / 2)
        n = 0
        while q.fold.alpha_rad < math.pi / 2 - 1e-3:
            q.advance(1)
            n += 1
        return n * q.h

    assert fold_time(schedule("fold_slow@0,rate_scale=0.25")) == pytest.approx(
        4.0 * fold_time(FaultSchedule()), rel=0.01)


def test_wind_gust_pushes_the_plant():
    from morpho_sim.disturbances import Drag

    p = Plant(V, 1000.0, drag=Drag(), faults=FaultInjector(schedule("wind_gust@0:1,speed_mps=5,shape=step")))
    p.reset((0.0, 0.0, -1.0))
    p.step(p.hover_thrusts(), dt=0.3)
    v = p.state.vel_ned
    assert v[0] > 0.1 and abs(v[1]) < 1e-6                                 # blown north


def test_udp_link_impairment():
    pa, pb = free_udp_port(), free_udp_port()
    drop = {"up": True, "down": False}
    a = UdpMavlinkLink(("127.0.0.1", pa), ("127.0.0.1", pb), impair=lambda d: drop[d])
    b = UdpMavlinkLink(("127.0.0.1", pb), ("127.0.0.1", pa))
    try:
        import time

        for _ in range(5):
            a.send(a.mav.heartbeat_encode(2, 12, 0, 0, 0))
            b.send(b.mav.heartbeat_encode(2, 12, 0, 0, 0))
        time.sleep(0.1)
        assert len(b.receive()) == 5 and a.receive() == []
        assert a.dropped == {"up": 5, "down": 0}
        drop.update(up=False, down=True)
        a.send(a.mav.heartbeat_encode(2, 12, 0, 0, 0))
        b.send(b.mav.heartbeat_encode(2, 12, 0, 0, 0))
        time.sleep(0.1)
        assert b.receive() == [] and len(a.receive()) == 1
    finally:
        a.close()
        b.close()


def test_sitl_fault_clock_events_touchdown_and_crash():
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig

    inj = FaultInjector(schedule("motor_loss@0.5,motor=0,loss=1"), epoch_s=None)
    sitl = Px4Sitl(V, SitlConfig(initial_pos_ned=(0.0, 0.0, -2.0), sensor_noise=False), faults=inj)
    sitl.step(50)
    assert not inj.started
    sitl._arm_disarm([1.0, 21196.0] + [0.0] * 5)     # armed in the air (AUTO.LOITER holds)
    t_arm = sitl.t
    assert inj.epoch_s == t_arm
    sitl.step(1000)
    texts = [e for _, e in sitl.events]
    assert any(e.startswith("fault clock started") for e in texts)
    assert any(e.startswith("fault motor_loss@0.5") and e.endswith("started") for e in texts)
    assert any(e.startswith("touchdown at") for e in texts)
    assert any(e.startswith("CRASH: ground impact") for e in texts)         # a motor out: no control
    assert sitl.plant.motor_health[0] == 0.0


def test_sitl_fault_clock_mission_waits_for_the_shell():
    # 'mission': arming does not start the fault clock; the sim node does, at the trajectory's
    # start (which it reads from /morpho/trajectory/status), possibly after the fact
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig

    inj = FaultInjector(schedule("motor_loss@0.5,motor=0,loss=1"), epoch_s=None)
    sitl = Px4Sitl(V, SitlConfig(initial_pos_ned=(0.0, 0.0, -2.0), sensor_noise=False, fault_clock="mission"),
                   faults=inj)
    sitl._arm_disarm([1.0, 21196.0] + [0.0] * 5)
    sitl.step(100)
    assert not inj.started and not any(e.startswith("fault") for _, e in sitl.events)
    t_start = sitl.t - 0.1                           # the status arrived 0.1 s after the start
    sitl.start_fault_clock(t_start, "at the mission start")
    sitl.start_fault_clock(sitl.t, "again")          # only the first call counts
    assert inj.epoch_s == t_start
    sitl.step(250)
    started = [t for t, e in sitl.events if e.startswith("fault motor_loss@0.5") and e.endswith("started")]
    assert started and abs(started[0] - (t_start + 0.5)) <= sitl.dt + 1e-9


@pytest.mark.ros
@pytest.mark.parametrize("param,value,named", [
    ("faults", "mocap_dropout@1:x", "faults"),
    ("faults", "mocap_dropout@1:1;warp@2", "unknown fault kind 'warp'"),
    ("fault_file", "/no/such/faults.yaml", "file does not exist"),
    ("fault_clock", "launch", "fault_clock"),
])
def test_sim_node_refuses_bad_fault_parameters(param, value, named):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "morpho_sim.sim_node", "--ros-args", "-p", f"{param}:={value}",
                        "-p", f"listen_port:={free_udp_port()}", "-p", f"remote_port:={free_udp_port()}"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    fatal = [l for l in (r.stdout + r.stderr).splitlines() if "[FATAL]" in l]
    assert len(fatal) == 1 and f"parameter '{param}'" in fatal[0] and named in fatal[0]
