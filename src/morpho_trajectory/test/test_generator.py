"""The trajectory generator's core without ROS: parameters, plan checks, the waiting -> start ->
running -> complete machine, the take-off and the fold-observation rules."""
import math

import numpy as np
import pytest

from morpho_model.paths import config_path
from morpho_msgs_py.param_spec import ParameterError, defaults
from morpho_trajectory.generator import (WAITING, GeneratorParams, TrajectoryGenerator, generator_specs,
                                         load_plan)

HOVER = str(config_path("missions/hover.yaml"))


def values(**kw):
    v = defaults(generator_specs())
    v.update(kw)
    return v


def generator(vehicle, **kw):
    v = values(**kw)
    return TrajectoryGenerator(vehicle, load_plan(v, vehicle), GeneratorParams.from_values(v), v)


def started(vehicle, **kw):
    g = generator(vehicle, mission_file=HOVER, **kw)
    g.on_odometry(0.0, np.zeros(3))
    assert g.start(0.0).ok
    return g


def fly(g, t, t_end, each=None, odometry=True):
    """Ticks every 20 ms from t to t_end with fresh odometry at the origin; returns (t, events)."""
    events = []
    while t < t_end - 1e-9:
        t += 0.02
        if odometry:
            g.on_odometry(t, np.zeros(3))
        if each is not None:
            each(g, t)
        events += g.tick(t).events
    return t, events


def test_parameters_are_checked_against_each_other():
    assert GeneratorParams.from_values(values()).period_s == pytest.approx(0.02)
    with pytest.raises(ParameterError, match="max_clock_step_s.*one period"):
        GeneratorParams.from_values(values(rate_hz=10.0, max_clock_step_s=0.05))


def test_a_plan_needs_a_file_and_names_the_bad_one(vehicle, tmp_path):
    with pytest.raises(ParameterError, match="mission_file.*set mission_file, world_file"):
        load_plan(values(), vehicle)
    bad = tmp_path / "bad.yaml"
    bad.write_text("waypoints: [{t: 0.0, pos: [0, 0, -1]}, {t: 0.1, pos: [50, 0, -1]}]\n")
    with pytest.raises(ParameterError) as exc:
        load_plan(values(mission_file=str(bad)), vehicle)
    assert exc.value.name == "mission_file" and str(bad) in str(exc.value)


def test_a_mission_through_a_wall_is_refused(vehicle, tmp_path):
    """Straight north through the 330 mm entrance's west wall, unfolded (447 mm): refused,
    naming the world; the planned course through the same world is accepted."""
    world = str(config_path("worlds/gap_course.yaml"))
    assert load_plan(values(world_file=world), vehicle).world is not None
    through = tmp_path / "through.yaml"
    through.write_text("alpha: 0.0\nwaypoints:\n  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0}\n"
                       "  - {t: 8.0, pos: [3.0, 0.0, -1.2]}\n")
    with pytest.raises(ParameterError, match="unsafe in .*gap_course.yaml"):
        load_plan(values(mission_file=str(through), world_file=world), vehicle)


def test_waiting_streams_the_first_fold_then_flies_the_take_off_from_the_odometry(vehicle):
    g = generator(vehicle, mission_file=HOVER)
    assert g.state == WAITING
    tick = g.tick(1.0)
    assert tick.setpoint is None and tick.alpha_rad == pytest.approx(g.alpha0) and tick.alpha_rate_rad_s == 0.0
    assert g.status()[:2] == ("ok", WAITING)
    assert not g.start(1.0).ok                          # no odometry yet
    assert not g.wants_auto_start({"armed": "true", "offboard": "false"})
    assert g.wants_auto_start({"armed": "true", "offboard": "true"})
    ground = np.array([0.3, -0.2, 0.0])
    g.on_odometry(1.0, ground)
    r = g.start(1.0, consumer_listening=False)          # the position controller not matched yet
    assert not r.ok and not r.refused and "position_controller has not subscribed" in r.message
    assert g.state == WAITING
    r = g.start(1.0)
    assert r.ok and not r.refused and g.state == "running"
    assert not g.start(1.1).ok and not g.wants_auto_start({"armed": "true", "offboard": "true"})
    first = g.tick(1.0).setpoint
    assert first.pos_ned == pytest.approx(ground, abs=1e-9)          # the take-off starts where it is
    t, last = 1.0, None
    while t < 1.0 + g.duration_s + 1.0:
        t += 0.02
        g.on_odometry(t, ground)                          # fresh odometry: no freeze
        last = g.tick(t)
    assert g.state == "complete" and g.status()[0] == "ok"
    wp = g.plan.mission.waypoints[-1]
    assert last.setpoint.pos_ned == pytest.approx(np.asarray(wp.pos_ned, float), abs=1e-6)
    assert np.all(last.setpoint.vel_ned == 0.0)


def test_stale_odometry_freezes_and_says_so(vehicle):
    g = started(vehicle)
    t, _ = fly(g, 0.0, 1.0)
    _, events = fly(g, t, t + 0.6, odometry=False)
    assert g.state == "frozen"
    assert any(level == "warn" and "odometry" in text for level, text in events)


def test_only_px4_reported_or_measured_folds_are_observations(vehicle):
    g = started(vehicle, fold_fault_time_s=0.1)
    # the bridge's own command model far from the command: not an observation
    t, _ = fly(g, 0.0, 1.0, each=lambda g, t: g.on_fold_state(t, 1.2, "command_model"))
    assert g.state == "running"
    # PX4's reported output far from the command: a fold fault
    fly(g, t, t + 1.0, each=lambda g, t: g.on_fold_state(t, 1.2, "px4_output"))
    assert g.state in ("fold_fault", "landing")


def test_a_measured_fold_outranks_the_bridges(vehicle):
    g = started(vehicle, fold_fault_time_s=0.1)

    def observe(g, t):
        g.on_fold_measured(t, g.alpha0)                  # mocap: the arm is where it should be
        g.on_fold_state(t, 1.2, "px4_output")            # ... whatever the bridge derives
    fly(g, 0.0, 1.0, each=observe)
    assert g.state == "running"


def test_the_alpha_override_changes_the_first_fold(vehicle):
    g = generator(vehicle, mission_file=HOVER, alpha_rad=math.pi / 2)
    assert g.alpha0 == pytest.approx(min(math.pi / 2, vehicle.fold.alpha_max_rad))
