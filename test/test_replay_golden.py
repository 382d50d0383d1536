"""Rosbag replay regressions: every node's pure core reproduces what it published in the
golden bags (test/data/, made by tools/make_golden_bags.py), and a behaviour change makes
the replay fail with a report naming the topic, time and field."""
import json
from pathlib import Path

import pytest

from morpho_bringup.replay import ATT_SP, FOLD_SP, ODOM, TRAJ_SP, WRENCH, replay_bag

DATA = Path(__file__).resolve().parent / "data"
GOLDEN = ("hover_a0", "shape8_a90", "fold_adaptive", "fold_fixed", "fold_allocation", "gap_course")
NODES = ("position_controller", "attitude_controller", "state_estimator", "trajectory_generator")


def bag(name: str) -> Path:
    return DATA / name / "bag"


@pytest.fixture(scope="module")
def reports():
    """One replay per (golden bag, node), shared by the tests below."""
    return {(g, n): replay_bag(bag(g), n) for g in GOLDEN for n in NODES}


@pytest.mark.parametrize("golden", GOLDEN)
@pytest.mark.parametrize("node", NODES)
def test_golden_bag_replays_within_tolerance(reports, golden, node):
    r = reports[(golden, node)]
    assert r.ok, r.summary()
    compared = sum(o["compared"] for o in r.outputs.values())
    recorded = sum(o["recorded"] for o in r.outputs.values())
    assert compared >= 0.8 * recorded > 0          # warm-up and start-up skips stay small


def test_each_attitude_law_is_replayed_with_its_own_mode(reports):
    for golden, mode in (("fold_adaptive", "adaptive"), ("fold_fixed", "fixed"), ("fold_allocation", "allocation")):
        assert f"attitude law: {mode}" in reports[(golden, "attitude_controller")].notes


@pytest.mark.parametrize("golden, wrong", [("fold_fixed", "adaptive"), ("fold_adaptive", "fixed"),
                                           ("fold_adaptive", "allocation"), ("fold_allocation", "adaptive")])
def test_the_wrong_attitude_law_diverges(golden, wrong):
    r = replay_bag(bag(golden), "attitude_controller", overrides={"controller": wrong})
    assert not r.ok, r.summary()
    text = r.first_divergence()
    assert text.startswith(WRENCH) and ("torque_frd" in text or "thrust_n" in text), text


@pytest.mark.parametrize("node, golden, overrides, topic, fields", [
    ("position_controller", "shape8_a90", {"gains.xy.kv": 3.3}, ATT_SP, ("f_des_over_m_ned", "R_des")),
    ("position_controller", "hover_a0", {"gains.z.kp": 6.6}, ATT_SP, ("f_des_over_m_ned", "R_des")),
    ("attitude_controller", "shape8_a90", {"gains.roll_pitch.kd": 0.33}, WRENCH, ("torque_frd",)),
    # thrust_n too: the wrong gain makes the input alignment pick another setpoint sample
    ("attitude_controller", "gap_course", {"gains.roll_pitch.kp": 2.42}, WRENCH, ("torque_frd", "thrust_n")),
    ("state_estimator", "shape8_a90", {"accel_noise_mps2": 4.4}, ODOM, ("pos_ned", "vel_ned")),
    ("trajectory_generator", "hover_a0", {"takeoff_min_time_s": 3.3}, TRAJ_SP, ("pos_ned", "vel_ned", "acc_ned")),
    ("trajectory_generator", "shape8_a90", {"alpha_rad": 1.4137}, FOLD_SP, ("alpha_rad",)),
])
def test_a_ten_percent_behaviour_change_fails_and_says_where(node, golden, overrides, topic, fields):
    r = replay_bag(bag(golden), node, overrides=overrides)
    assert not r.ok, r.summary()
    text = r.first_divergence()
    assert text.startswith(topic) and any(f in text for f in fields), text


def test_the_same_change_through_the_cli_exits_1_and_reports_json(capsys):
    from morpho_bringup.bag_cli import main

    assert main(["replay", str(bag("fold_adaptive")), "--node", "position_controller"]) == 0
    assert "OK" in capsys.readouterr().out
    assert main(["replay", str(bag("shape8_a90")), "--node", "position_controller",
                 "-p", "gains.xy.kv=3.3", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is False and out["first_divergence"]["topic"] == ATT_SP
    assert set(out["first_divergence"]) >= {"topic", "t", "field", "expected", "got"}
    assert main(["replay", str(bag("hover_a0")), "--node", "position_controller",
                 "-p", "gains.z.kp=6.6"]) == 1
    text = capsys.readouterr().out
    assert "DIVERGED" in text and "first divergence: /morpho/attitude/setpoint t=" in text


def test_cli_bad_input_exits_2(capsys, tmp_path):
    from morpho_bringup.bag_cli import main

    assert main(["replay", str(tmp_path / "nope"), "--node", "state_estimator"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["replay", str(bag("hover_a0")), "--node", "position_controller", "-p", "gains.xy.kq=1"]) == 2
    assert "gains.xy.kq" in capsys.readouterr().err
    assert main(["replay", str(bag("hover_a0")), "--node", "position_controller", "-p", "gains.xy.kp=fast"]) == 2
    assert main(["replay", str(bag("hover_a0")), "--node", "attitude_controller",
                 "--tolerance", "nonsense"]) == 2


def test_warm_start_is_what_makes_a_mid_flight_excerpt_replayable():
    """The gap-course excerpt starts in flight: without inferring the integrators' state the
    position loop's first outputs are off by the integral term."""
    cold = replay_bag(bag("gap_course"), "position_controller", warm_start=False)
    warm = replay_bag(bag("gap_course"), "position_controller")
    assert warm.ok
    worst = lambda r: max(s.max_error for (t, f), s in r.fields.items() if f.startswith("f_des"))
    assert worst(cold) > 2 * worst(warm)


def test_replay_parameters_come_from_the_nodes_specs(tmp_path):
    """No mirrored defaults: the replay resolves the node's own specs; a name the node does
    not declare is refused, from a parameter file as from an override."""
    from morpho_bringup.replay import node_parameters
    from morpho_control.params import ESTIMATOR_SPECS, VEHICLE_FILE, position_specs
    from morpho_model.config import ConfigError
    from morpho_model.vehicle import load_vehicle
    from morpho_msgs_py.param_spec import ParameterError

    v = load_vehicle()
    specs = (VEHICLE_FILE,) + position_specs(v)
    empty = tmp_path / "empty.yaml"
    empty.write_text("/**:\n  ros__parameters: {}\n")
    assert node_parameters("position_controller", empty, vehicle=v) == {s.name: s.default for s in specs}
    assert node_parameters("state_estimator", empty) == {s.name: s.default for s in ESTIMATOR_SPECS}
    assert node_parameters("position_controller", vehicle=v)["rate_hz"] == 120.0     # config/params
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    rate_hz: 100.0\n    gains: {xy: {kq: 1.0}}\n")
    with pytest.raises(ConfigError, match="bad.yaml.*gains.xy.kq"):
        node_parameters("position_controller", bad, vehicle=v)
    with pytest.raises(ParameterError, match="rate_hz"):
        node_parameters("position_controller", empty, {"rate_hz": 5.0}, vehicle=v)
