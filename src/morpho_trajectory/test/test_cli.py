"""`morpho traj` and `morpho plan`: summaries, JSON, CSV, plots, and exit code 2 on bad input."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from morpho_model.paths import config_path
from morpho_trajectory.cli import CSV_COLUMNS, plan_main, traj_main
from morpho_trajectory.mission import load_mission
from morpho_trajectory.trajectory import solve_mission

MISSIONS = config_path("missions")


def test_traj_summary(capsys):
    assert traj_main([str(MISSIONS / "fold_unfold.yaml")]) == 0
    out = capsys.readouterr().out
    for text in ("duration   26.00 s", "max speed", "thrust", "fold       4 change(s)", "feasible   yes",
                 "degree-7"):
        assert text in out


def test_traj_json_and_alpha_override(capsys):
    assert traj_main([str(MISSIONS / "figure8.yaml"), "--json", "--alpha", "1.5708"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["feasible"] and d["order"] == "snap" and d["duration_s"] == 20.0
    assert all(w["alpha_rad"] == pytest.approx(1.5708, abs=1e-4) for w in d["waypoints"])
    assert d["fold_events"] == [] and d["max_speed_mps"] < 0.6


def test_traj_reports_allocated_times(tmp_path, capsys):
    m = tmp_path / "m.yaml"
    m.write_text("waypoints:\n  - {pos: [0, 0, -1]}\n  - {pos: [2, 0, -1], alpha: 1.0}\n  - {pos: [2, 2, -1]}\n")
    assert traj_main([str(m)]) == 0
    out = capsys.readouterr().out
    assert "allocated for 2 of 3 waypoints" in out and "(allocated)" in out


def test_traj_csv(tmp_path, capsys):
    out_csv = tmp_path / "s.csv"
    assert traj_main([str(MISSIONS / "diamond.yaml"), "--sample", "0.1", "--csv", str(out_csv)]) == 0
    rows = list(csv.reader(out_csv.open()))
    assert tuple(rows[0]) == CSV_COLUMNS == ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "alpha")
    data = np.array(rows[1:], dtype=float)
    assert len(data) == 221 and data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(22.0)
    traj = solve_mission(load_mission(MISSIONS / "diamond.yaml"), __import__("morpho_model.vehicle").vehicle.load_vehicle())
    s = traj.sample(7.0)
    row = data[70]
    assert np.allclose(row[1:4], s.pos_ned, atol=1e-6) and np.allclose(row[4:7], s.vel_ned, atol=1e-6)


def test_traj_plots(tmp_path, capsys):
    assert traj_main([str(MISSIONS / "fold_unfold.yaml"), "--plots", str(tmp_path)]) == 0
    for name in ("fold_unfold_xy.png", "fold_unfold_time.png"):
        f = tmp_path / name
        assert f.is_file() and 5_000 < f.stat().st_size < 200_000


@pytest.mark.parametrize("argv, message", [
    (["/nonexistent/m.yaml"], "does not exist"),
    ([str(MISSIONS / "figure8.yaml"), "--sample", "0.1"], "go together"),
    ([str(MISSIONS / "figure8.yaml"), "--sample", "-1", "--csv", "x.csv"], "--sample must be > 0"),
    ([str(MISSIONS / "fold_unfold.yaml"), "--alpha", "1.0"], "sets its own alpha"),
    ([str(MISSIONS / "figure8.yaml"), "--alpha", "3.0"], "field '--alpha'"),
    ([str(MISSIONS / "figure8.yaml"), "--bogus"], "unrecognized arguments"),
    ([], "required"),
])
def test_traj_bad_input_exits_2(argv, message, capsys):
    assert traj_main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_traj_infeasible_exits_2_naming_the_segment(tmp_path, capsys):
    m = tmp_path / "fast.yaml"
    m.write_text("waypoints:\n  - {t: 0, pos: [0, 0, -1]}\n  - {t: 1, pos: [3, 0, -1]}\n")
    assert traj_main([str(m)]) == 2
    captured = capsys.readouterr()
    assert "feasible   NO" in captured.out
    assert "segment 0" in captured.err and "speed" in captured.err and "t = " in captured.err


def test_help_exits_0(capsys):
    assert traj_main(["--help"]) == 0 and "--sample" in capsys.readouterr().out
    assert plan_main(["--help"]) == 0 and "--margin" in capsys.readouterr().out


def test_plan_writes_a_verified_mission(tmp_path, capsys):
    out = tmp_path / "gap.yaml"
    assert plan_main([str(config_path("worlds/gap_course.yaml")), "-o", str(out), "--plots", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "330 mm between" in text and "468 mm between" in text and "clearance  at least" in text
    assert out.read_text().startswith("# Planned by `morpho plan")
    m = load_mission(out)
    assert all(w.t is not None and w.alpha_rad is not None and w.yaw_rad is not None for w in m.waypoints)
    png = tmp_path / "gap_course_plan.png"
    assert png.is_file() and png.stat().st_size < 200_000


@pytest.mark.parametrize("argv, message", [
    (["/nonexistent/w.yaml", "-o", "x.yaml"], "does not exist"),
    ([str(config_path("worlds/gap_course.yaml")), "-o", "x.yaml", "--margin", "-0.1"], "'--margin' = -0.1: must be in [0, 0.5] m"),
    ([str(config_path("worlds/gap_course.yaml"))], "-o"),
])
def test_plan_bad_input_exits_2(argv, message, capsys):
    assert plan_main(argv) == 2
    assert message in capsys.readouterr().err


def test_plan_no_path_exits_2(tmp_path, capsys):
    w = tmp_path / "w.yaml"
    w.write_text("start: [0, 0, -1.2]\ngoal: [3, 0, -1.2]\nbounds: {min: [-1, -1.5, -3], max: [4, 1.5, 0]}\n"
                 "obstacles:\n  - {name: a, min: [1.4, -1.5, -3], max: [1.6, -0.06, 0]}\n"
                 "  - {name: b, min: [1.4, 0.06, -3], max: [1.6, 1.5, 0]}\n")
    assert plan_main([str(w), "-o", str(tmp_path / "m.yaml")]) == 2
    err = capsys.readouterr().err
    from morpho_trajectory.planner import DEFAULT_MARGIN_M

    need = 138.4 + 2000.0 * DEFAULT_MARGIN_M          # folded width + the default margin each side
    assert "120 mm wide" in err and "'a' and 'b'" in err and f"needs {need:.0f} mm" in err
    assert not (tmp_path / "m.yaml").exists()


def test_morpho_entry_point_dispatches():
    exe = Path(sys.executable).with_name("morpho")
    assert exe.exists(), "the morpho console script is missing: the packages are not installed"
    r = subprocess.run([str(exe), "traj", str(MISSIONS / "hover.yaml"), "--json"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["duration_s"] == 30.0
    r = subprocess.run([str(exe), "traj", "/nonexistent.yaml"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "does not exist" in r.stderr
