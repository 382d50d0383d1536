"""Bad input, every file format and every CLI flag (issue 8): one clear error, exit 2, nothing started.

Each case writes a broken copy of a shipped file (or a fixture from test/data/bad/), runs
the CLI as the function ``main(argv)`` and checks: exit code 2, no traceback, and one
message that names the file, the field and the offending value. Node parameter files
are checked on a real node process (``--ros-args --params-file BAD.yaml``).

The runner and node-parameter cases started as known bugs found by this file; they are
fixed and pinned here.
"""
from __future__ import annotations

import contextlib
import copy
import io
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from morpho_model.paths import config_dir

CFG = config_dir()
DATA = Path(__file__).resolve().parent / "data" / "bad"
VEHICLE = CFG / "vehicles" / "morphocopter_4_2.yaml"
HOVER = CFG / "missions" / "hover.yaml"
WORLD = CFG / "worlds" / "gap_course.yaml"
DELETE = object()


def run_cli(func, argv) -> tuple[int, str, str]:
    """Call a CLI function; SystemExit (argparse) counts as its exit code."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = func([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def mutated(src: Path, path: tuple, value, tmp_path: Path, name: str = "bad.yaml") -> Path:
    """A copy of the YAML file ``src`` with the item at ``path`` replaced (or DELETEd)."""
    data = copy.deepcopy(yaml.safe_load(src.read_text()))
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    out = tmp_path / name
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def assert_one_clear_error(rc, err, *fragments):
    assert rc == 2, err
    assert "Traceback" not in err, err
    lines, in_usage = [], False
    for line in err.splitlines():              # drop argparse's usage block (it may wrap)
        in_usage = line.startswith("usage:") or (in_usage and line.startswith(" "))
        if line.strip() and not in_usage:
            lines.append(line)
    assert len(lines) == 1, f"expected one error line, got:\n{err}"
    for frag in fragments:
        assert frag in lines[0], f"{frag!r} not in {lines[0]!r}"


# --------------------------------------------------------------------------- file-level damage

#: fixture -> the fragment of the message that says what is wrong with the file as a whole
WHOLE_FILE = [
    ("empty.yaml", "'<root>'", "file is empty"),
    ("comments_only.yaml", "'<root>'", "file is empty"),
    ("malformed.yaml", "'<yaml>'", "malformed YAML at line"),
    ("tabs.yaml", "'<yaml>'", "malformed YAML"),
    ("list_top.yaml", "'<root>'", "top level must be a mapping"),
    ("scalar_top.yaml", "'<root>'", "top level must be a mapping"),
    ("binary.yaml", "'<file>'", "is not UTF-8 text"),
]


def _design(path):
    from morpho_model.design_cli import main
    return main, ["--config", path]


def _traj_mission(path):
    from morpho_trajectory.cli import traj_main
    return traj_main, [path]


def _traj_vehicle(path):
    from morpho_trajectory.cli import traj_main
    return traj_main, [HOVER, "--vehicle", path]


def _plan_world(path):
    from morpho_trajectory.cli import plan_main
    return plan_main, [path, "-o", Path(path).with_name("out_mission.yaml")]


FORMATS = {"vehicle": _design, "mission": _traj_mission, "vehicle-via-traj": _traj_vehicle, "world": _plan_world}


@pytest.mark.parametrize("fmt", sorted(FORMATS))
@pytest.mark.parametrize("fixture,field,reason", WHOLE_FILE)
def test_damaged_file_is_one_clear_error(fmt, fixture, field, reason, tmp_path):
    path = tmp_path / fixture
    path.write_bytes((DATA / fixture).read_bytes())
    func, argv = FORMATS[fmt](path)
    rc, _, err = run_cli(func, argv)
    assert_one_clear_error(rc, err, str(path), field, reason)
    assert not (tmp_path / "out_mission.yaml").exists()


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_missing_file_and_directory(fmt, tmp_path):
    for path, reason in ((tmp_path / "nope.yaml", "file does not exist"), (tmp_path, "cannot be read")):
        func, argv = FORMATS[fmt](path)
        rc, _, err = run_cli(func, argv)
        assert_one_clear_error(rc, err, str(path), reason)


# --------------------------------------------------------------------------- vehicle fields

NAN, INF = float("nan"), float("inf")
VEHICLE_CASES = [
    # (path in the file, bad value, field named in the message, value as printed)
    (("mass_kg",), DELETE, "mass_kg", "None"),
    (("mass_kg",), "heavy", "mass_kg", "'heavy'"),
    (("mass_kg",), NAN, "mass_kg", "nan"),
    (("mass_kg",), INF, "mass_kg", "inf"),
    (("mass_kg",), -1.8, "mass_kg", "-1.8"),
    (("mass_kg",), True, "mass_kg", "True"),
    (("mass_kg",), [1.8], "mass_kg", "[1.8]"),
    (("name",), 42, "name", "42"),
    (("gravity_mps2",), 1.62, "gravity_mps2", "1.62"),
    (("geometry",), DELETE, "geometry", "None"),
    (("geometry",), [1, 2], "geometry", "[1, 2]"),
    (("geometry", "arm_length_m"), -INF, "geometry.arm_length_m", "-inf"),
    (("geometry", "motor_tilt_deg"), 90.0, "geometry.motor_tilt_deg", "90.0"),
    (("geometry", "prop_diameter_m"), 0.5, "geometry.prop_diameter_m", "0.5"),
    (("geometry", "rotor_z_upper_m"), 0.1, "geometry.rotor_z_upper_m", "0.1"),
    (("geometry", "arm_lenght_m"), 0.2, "geometry.arm_lenght_m", "0.2"),        # misspelt key
    (("inertia", "I_ux_kgm2"), 0.0, "inertia.I_ux_kgm2", "0.0"),
    (("inertia", "I_ux_kgm2"), "1.8e-3", "inertia.I_ux_kgm2", "'1.8e-3'"),
    (("rotors", "thrust_min_n"), 20.0, "rotors.thrust_min_n", "20.0"),
    (("rotors", "thrust_max_n"), 2.0, "rotors.thrust_max_n", "2.0"),              # cannot hover
    (("rotors", "spin"), [1, 1, 1, 1], "rotors.spin", "[1, 1, 1, 1]"),
    (("rotors", "spin"), [-1, -1, 1], "rotors.spin", "[-1, -1, 1]"),
    (("rotors", "spin"), "cw", "rotors.spin", "'cw'"),
    (("rotors", "spin"), [True, True, -1, -1], "rotors.spin", "[True, True, -1, -1]"),
    (("fold", "alpha_max_rad"), 0.0, "fold.alpha_max_rad", "0.0"),
    (("fold", "alpha_max_rad"), 3.0, "fold.alpha_max_rad", "3.0"),
    (("fold", "full_fold_time_s"), NAN, "fold.full_fold_time_s", "nan"),
    (("linkage", "d_m"), 0.2, "linkage", "0.2"),
    (("linkage", "published", "b_m"), -0.1, "linkage.published.b_m", "-0.1"),
    (("linkage", "published", "e_m"), 0.1, "linkage.published.e_m", "0.1"),
    (("limits", "max_thrust_fraction"), 1.5, "limits.max_thrust_fraction", "1.5"),
    (("gains", "position_xy", "kp"), 0.0, "gains.position_xy.kp", "0.0"),
    (("gains", "position_xy", "ki"), 50.0, "gains.position_xy", "50.0"),          # Routh-Hurwitz
    (("gains", "attitude_yaw", "kv"), 0.2, "gains.attitude_yaw.kv", "0.2"),      # kd, not kv
    (("gains", "attitude_yaw"), None, "gains.attitude_yaw", "None"),
    (("paper_gains", "xy"), [1.4, 1.4], "paper_gains.xy", "[1.4, 1.4]"),
    (("extra_section",), {"a": 1}, "extra_section", "{'a': 1}"),
]


@pytest.mark.parametrize("path,value,field,shown", VEHICLE_CASES,
                         ids=[".".join(c[0]) + "=" + repr(c[1])[:20] for c in VEHICLE_CASES])
def test_bad_vehicle_field(path, value, field, shown, tmp_path):
    from morpho_model.design_cli import main

    bad = mutated(VEHICLE, path, value, tmp_path)
    rc, out, err = run_cli(main, ["--config", bad])
    assert_one_clear_error(rc, err, str(bad), f"field '{field}", shown)
    assert out == ""                                                  # no partial report


def test_bad_vehicle_reaches_every_cli_before_anything_starts(tmp_path):
    """The same bad vehicle through traj, plan and run: exit 2, no output file, no run dir."""
    from morpho_bringup.runner import main as run_main
    from morpho_trajectory.cli import plan_main, traj_main

    bad = mutated(VEHICLE, ("rotors", "thrust_max_n"), NAN, tmp_path)
    out_mission, run_dir = tmp_path / "planned.yaml", tmp_path / "run"
    for func, argv in ((traj_main, [HOVER, "--vehicle", bad, "--csv", tmp_path / "s.csv", "--sample", "0.1"]),
                       (plan_main, [WORLD, "-o", out_mission, "--vehicle", bad]),
                       (run_main, ["--mission", HOVER, "--vehicle", bad, "--out", run_dir]),
                       (run_main, ["--world", WORLD, "--vehicle", bad, "--out", run_dir])):
        rc, _, err = run_cli(func, argv)
        assert_one_clear_error(rc, err, str(bad), "rotors.thrust_max_n", "nan")
    assert not out_mission.exists() and not run_dir.exists() and not (tmp_path / "s.csv").exists()


# --------------------------------------------------------------------------- mission fields

MISSION_CASES = [
    (("waypoints",), DELETE, "waypoints", "None"),
    (("waypoints",), "none", "waypoints", "'none'"),
    (("waypoints",), [{"pos": [0, 0, -1]}], "waypoints", "1"),
    (("waypoints", 0, "pos"), DELETE, "waypoints[0].pos", "None"),
    (("waypoints", 1, "pos"), [0, 0], "waypoints[1].pos", "[0, 0]"),
    (("waypoints", 1, "pos"), [0, NAN, -1], "waypoints[1].pos[1]", "nan"),
    (("waypoints", 1, "pos"), [0, 0, 1e9], "waypoints[1].pos[2]", "1000000000.0"),
    (("waypoints", 1, "pos"), "0 0 -1", "waypoints[1].pos", "'0 0 -1'"),
    (("waypoints", 1, "t"), -5.0, "waypoints[1].t", "-5.0"),
    (("waypoints", 1, "t"), 0.0, "waypoints[1].t", "0.0"),                       # not increasing
    (("waypoints", 0, "t"), 3.0, "waypoints[0].t", "3.0"),
    (("waypoints", 1, "t"), INF, "waypoints[1].t", "inf"),
    (("waypoints", 1, "yaw"), "north", "waypoints[1].yaw", "'north'"),
    (("waypoints", 1, "alpha"), 2.0, "waypoints[1].alpha", "2.0"),
    (("waypoints", 1, "alpha"), -0.1, "waypoints[1].alpha", "-0.1"),
    (("waypoints", 1, "stop"), "yes please", "waypoints[1].stop", "'yes please'"),
    (("waypoints", 1, "speed"), 1.0, "waypoints[1].speed", "1.0"),               # unknown key
    (("waypoints", 1), [0, 0, -1], "waypoints[1]", "[0, 0, -1]"),
    (("order",), "crackle", "order", "'crackle'"),
    (("alpha",), NAN, "alpha", "nan"),
    (("speed",), 0.0, "speed", "0.0"),
    (("start_vel",), [0, 0, 100], "start_vel[2]", "100"),
    (("description",), ["a"], "description", "['a']"),
    (("waypoint",), [], "waypoint", "[]"),                                       # misspelt key
]


@pytest.mark.parametrize("path,value,field,shown", MISSION_CASES,
                         ids=[".".join(map(str, c[0])) + "=" + repr(c[1])[:20] for c in MISSION_CASES])
def test_bad_mission_field(path, value, field, shown, tmp_path):
    from morpho_trajectory.cli import traj_main

    bad = mutated(HOVER, path, value, tmp_path)
    rc, out, err = run_cli(traj_main, [bad, "--csv", tmp_path / "s.csv", "--sample", "0.1"])
    assert_one_clear_error(rc, err, str(bad), f"field '{field}", shown)
    assert out == "" and not (tmp_path / "s.csv").exists()


# --------------------------------------------------------------------------- world fields

WORLD_CASES = [
    (("start",), DELETE, "start", "None"),
    (("start",), [0, 0], "start", "[0, 0]"),
    (("goal",), [6.5, INF, -1.2], "goal[1]", "inf"),
    (("goal",), [100.0, 1.0, -1.2], "goal", "[100.0, 1.0, -1.2]"),              # outside bounds
    (("goal",), [1.6, 0.0, -1.2], "goal", "[1.6, 0.0, -1.2]"),                  # inside a wall
    (("start_yaw",), "east", "start_yaw", "'east'"),
    (("obstacles",), {"a": 1}, "obstacles", "{'a': 1}"),
    (("obstacles", 0, "max"), [1.4, 1.035, 0.0], "obstacles[0].max[0]", "1.4"),  # max < min
    (("obstacles", 0, "min"), [1.5, NAN, -3.0], "obstacles[0].min[1]", "nan"),
    (("obstacles", 1, "name"), "entrance_west", "obstacles[1].name", "'entrance_west'"),
    (("obstacles", 0, "colour"), "red", "obstacles[0].colour", "'red'"),
    (("obstacles", 0), "wall", "obstacles[0]", "'wall'"),
    (("bounds", "max"), [7.5, 2.5], "bounds.max", "[7.5, 2.5]"),
    (("bounds", "min"), DELETE, "bounds.min", "None"),
    (("bonds",), {}, "bonds", "{}"),                                             # misspelt key
]


@pytest.mark.parametrize("path,value,field,shown", WORLD_CASES,
                         ids=[".".join(map(str, c[0])) + "=" + repr(c[1])[:20] for c in WORLD_CASES])
def test_bad_world_field(path, value, field, shown, tmp_path):
    from morpho_trajectory.cli import plan_main

    bad = mutated(WORLD, path, value, tmp_path)
    out_mission = tmp_path / "planned.yaml"
    rc, out, err = run_cli(plan_main, [bad, "-o", out_mission])
    assert_one_clear_error(rc, err, str(bad), f"field '{field}", shown)
    assert out == "" and not out_mission.exists()


# --------------------------------------------------------------------------- CLI flags

def _flag_cases():
    from morpho_bringup.bag_cli import main as bag
    from morpho_bringup.netns import main as netns
    from morpho_bringup.runner import main as run
    from morpho_model.design_cli import main as design
    from morpho_trajectory.cli import plan_main as plan
    from morpho_trajectory.cli import traj_main as traj

    h, w = str(HOVER), str(WORLD)
    return [
        # (func, argv with {tmp} for the test directory, fragments of the one error line)
        (design, ["--bogus"], ["unrecognized arguments: --bogus"]),
        (design, ["--plots", "/proc/no/such/dir"], ["--plots", "/proc/no/such/dir"]),
        (traj, [], ["required: mission"]),
        (traj, [h, "--alpha", "wide"], ["--alpha", "'wide'"]),
        (traj, [h, "--alpha", "nan"], ["<command line>", "field '--alpha'", "nan"]),   # the flag, not the file
        (traj, [h, "--alpha", "-1"], ["<command line>", "field '--alpha'", "-1.0"]),
        (traj, [h, "--alpha", "inf"], ["<command line>", "field '--alpha'", "inf"]),
        (traj, [h, "--sample", "0.1"], ["--sample DT and --csv OUT go together"]),
        (traj, [h, "--csv", "{tmp}/x.csv"], ["--sample DT and --csv OUT go together"]),
        (traj, [h, "--sample", "0", "--csv", "{tmp}/x.csv"], ["--sample must be > 0", "0.0"]),
        (traj, [h, "--sample", "nan", "--csv", "{tmp}/x.csv"], ["--sample must be > 0", "nan"]),
        (traj, [h, "--sample", "1e-9", "--csv", "{tmp}/x.csv"], ["--sample 1e-09", "rows"]),
        (traj, [h, "--sample", "0.1", "--csv", "{tmp}"], ["--csv", "is a directory", "{tmp}"]),
        (traj, [h, "--vehicle"], ["--vehicle: expected one argument"]),
        (traj, [h, "--frobnicate"], ["unrecognized arguments: --frobnicate"]),
        (plan, [w], ["required", "-o/--output"]),
        (plan, [w, "-o", "{tmp}/m.yaml", "--margin", "-0.1"], ["--margin", "-0.1"]),
        (plan, [w, "-o", "{tmp}/m.yaml", "--margin", "nan"], ["--margin", "nan"]),
        (plan, [w, "-o", "{tmp}/m.yaml", "--margin", "1"], ["--margin", "1.0"]),
        (plan, [w, "-o", "{tmp}/m.yaml", "--margin", "ten"], ["--margin", "'ten'"]),
        (run, ["--speed", "nan", "--out", "{tmp}/run"], ["--speed", "nan"]),
        (run, ["--speed", "0", "--out", "{tmp}/run"], ["--speed", "0.0"]),
        (run, ["--speed", "fast", "--out", "{tmp}/run"], ["--speed", "'fast'"]),
        (run, ["--margin", "inf", "--out", "{tmp}/run"], ["--margin", "inf"]),
        (run, ["--max-error", "-1", "--out", "{tmp}/run"], ["--max-error", "-1.0"]),
        (run, ["--seed", "1.5", "--out", "{tmp}/run"], ["--seed", "'1.5'"]),
        (run, ["--controller", "pid", "--out", "{tmp}/run"], ["--controller", "'pid'"]),
        (run, ["--setpoint-mode", "torque", "--out", "{tmp}/run"], ["--setpoint-mode", "'torque'"]),
        (run, ["--mission", h, "--mission", "{tmp}/nope.yaml", "--out", "{tmp}/run"], ["{tmp}/nope.yaml", "does not exist"]),
        (run, ["--mission", "{tmp}/nope.yaml", "--out", "{tmp}/run"], ["{tmp}/nope.yaml", "does not exist"]),
        (run, ["--world", "{tmp}/nope.yaml", "--out", "{tmp}/run"], ["{tmp}/nope.yaml", "does not exist"]),
        (run, ["--bench", "--out", "{tmp}/run"], ["--bench needs --mission or --world"]),
        (run, ["--mission", h, "--fault", "bogus@1", "--out", "{tmp}/run"], ["--fault", "bogus"]),
        (run, ["--mission", h, "--kill", "nobody@1", "--out", "{tmp}/run"], ["--kill", "nobody"]),
        (run, ["--mission", h, "--fault-file", "{tmp}/nope.yaml", "--out", "{tmp}/run"], ["{tmp}/nope.yaml"]),
        (run, ["--mission", h, "--bench", "--fault", "mocap_dropout@5:1.5", "--out", "{tmp}/run"],
         ["--fault", "needs the simulator"]),
        (run, ["--mission", h, "--onboard-netns", "no_such_ns_x", "--out", "{tmp}/run"],
         ["--onboard-netns", "no_such_ns_x", "no such network namespace"]),
        (run, ["--mission", h, "--onboard-netns", "../etc", "--out", "{tmp}/run"], ["--onboard-netns", "../etc"]),
        (run, ["--mission", h, "--bench", "--onboard-netns", "x", "--out", "{tmp}/run"],
         ["--onboard-netns", "not with --bench"]),
        (run, ["--mission", h, "--bench", "--px4-version", "1.15", "--out", "{tmp}/run"],
         ["--px4-version", "with --bench the real one says its version"]),
        (run, ["--px4-version", "2.0", "--out", "{tmp}/run"], ["--px4-version", "'2.0'"]),
        (netns, ["cut", "--ground", "no_such_g", "--onboard", "no_such_o"], ["no_such_g"]),
        (netns, ["up", "--ground", "a b", "--onboard", "o"], ["'a b'"]),
        (netns, ["up", "--ground", "g_x", "--onboard", "o_x", "--onboard-addr", "10.9.9.9"],
         ["10.251.0.1", "10.9.9.9", "share"]),
        (netns, ["explode"], ["invalid choice: 'explode'"]),
        (bag, [], ["required: cmd"]),
        (bag, ["info"], ["required: bag"]),
        (bag, ["info", "{tmp}/nope"], ["{tmp}/nope", "does not exist"]),
        (bag, ["info", "{tmp}"], ["{tmp}", "not a readable rosbag2"]),
        (bag, ["metrics", "{tmp}/empty.yaml"], ["{tmp}/empty.yaml", "not a readable rosbag2"]),
        (bag, ["plot", "{tmp}"], ["required: --out"]),
        (bag, ["shred", "{tmp}"], ["invalid choice: 'shred'"]),
    ]


FLAG_CASES = _flag_cases()


@pytest.mark.parametrize("case", range(len(FLAG_CASES)),
                         ids=[f"{c[0].__module__.rsplit('.', 1)[-1]}:{' '.join(c[1])[:50]}" for c in FLAG_CASES])
def test_bad_flag(case, tmp_path):
    func, argv, fragments = FLAG_CASES[case]
    (tmp_path / "empty.yaml").write_text("")
    fill = lambda s: s.replace("{tmp}", str(tmp_path))  # noqa: E731
    rc, _, err = run_cli(func, [fill(a) for a in argv])
    assert_one_clear_error(rc, err, *map(fill, fragments))
    assert not (tmp_path / "run").exists() and not (tmp_path / "m.yaml").exists()
    assert not (tmp_path / "x.csv").exists()


def test_run_out_is_a_file(tmp_path):
    from morpho_bringup.runner import main

    f = tmp_path / "file"
    f.write_text("x")
    rc, _, err = run_cli(main, ["--mission", HOVER, "--out", f])
    assert_one_clear_error(rc, err, "--out", str(f))


@pytest.mark.parametrize("value", ["-5", "nan", "inf"])
def test_run_timeout_is_validated_before_anything_starts(value):
    from morpho_bringup.runner import _validate, build_parser
    from morpho_model.config import ConfigError

    args = build_parser().parse_args(["--mission", str(HOVER), "--timeout", value])
    with pytest.raises(ConfigError, match="--timeout"):
        _validate(args)        # with the bug it returns and main() goes on to start the graph


def test_morpho_entry_point_end_to_end(tmp_path):
    """Through the installed `morpho` script: the real process exits 2 with one line on stderr."""
    morpho = Path(sys.executable).parent / "morpho"
    bad = mutated(HOVER, ("waypoints", 1, "pos"), [0, NAN, -1], tmp_path)
    for argv, frags in ((["traj", str(bad)], [str(bad), "waypoints[1].pos[1]", "nan"]),
                        (["run", "--mission", str(bad), "--out", str(tmp_path / "run")],
                         [str(bad), "waypoints[1].pos[1]", "nan"]),
                        (["design", "--config", str(DATA / "malformed.yaml")], ["malformed YAML"]),
                        (["nosuchcommand"], ["unknown command"])):
        proc = subprocess.run([str(morpho), *argv], capture_output=True, text=True, timeout=60)
        first = proc.stderr.strip().splitlines()[0] if proc.stderr.strip() else ""
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        for frag in frags:
            assert frag in first, proc.stderr
    assert not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- node parameter files

NODE_PARAM_CASES = [
    # (node module, params-file text after 'ros__parameters:', parameter named, value shown)
    ("morpho_control.state_estimator_node", "gate_sigma: .nan", "gate_sigma", "nan"),
    ("morpho_control.state_estimator_node", "gate_sigma: six", "gate_sigma", "six"),
    ("morpho_control.state_estimator_node", "mocap_convention: zup", "mocap_convention", "zup"),
    ("morpho_control.position_controller_node", "vehicle_file: /no/such/vehicle.yaml", "vehicle_file",
     "/no/such/vehicle.yaml"),
]


@pytest.mark.ros
@pytest.mark.parametrize("module,body,param,shown", NODE_PARAM_CASES, ids=[c[1][:30] for c in NODE_PARAM_CASES])
def test_bad_params_file_stops_the_node_naming_the_parameter(processes, tmp_path, module, body, param, shown):
    bad = tmp_path / "bad_params.yaml"
    bad.write_text(f"/**:\n  ros__parameters:\n    {body}\n")
    node = processes.start([sys.executable, "-m", module, "--ros-args", "--params-file", str(bad)], "node")
    assert node.wait(timeout=30) == 2, processes.log_text(node)
    log = processes.log_text(node)
    fatal = [line for line in log.splitlines() if line.startswith("[FATAL]")]
    assert len(fatal) == 1 and param in fatal[0] and shown in fatal[0], log
    assert "Traceback" not in log


@pytest.mark.ros
@pytest.mark.parametrize("text,what", [
    ("/**:\n  ros__parameters:\n    gate_sigmaa: 6.0\n", "gate_sigmaa"),
    ("/**:\n  ros__parameters:\n    gate_sigma: [6.0,\n", "bad_params.yaml"),
], ids=["unknown-parameter", "malformed-yaml"])
def test_params_file_unknown_key_and_malformed_yaml(processes, tmp_path, text, what):
    bad = tmp_path / "bad_params.yaml"
    bad.write_text(text)
    node = processes.start([sys.executable, "-m", "morpho_control.state_estimator_node", "--ros-args",
                            "--params-file", str(bad)], "node")
    try:
        rc = node.wait(timeout=15)
    except subprocess.TimeoutExpired:      # still running: the bad file was accepted
        rc = None
    log = processes.log_text(node)
    assert rc == 2 and what in log and "Traceback" not in log, log


def test_shipped_files_are_valid():
    """The negative cases above start from these; each must load cleanly."""
    from morpho_model.vehicle import load_vehicle
    from morpho_trajectory.mission import load_mission
    from morpho_trajectory.world import load_world

    v = load_vehicle(VEHICLE)
    assert math.isfinite(v.weight_n)
    for m in sorted((CFG / "missions").glob("*.yaml")):
        assert len(load_mission(m).waypoints) >= 2
    for w in sorted((CFG / "worlds").glob("*.yaml")):
        assert load_world(w).obstacles
