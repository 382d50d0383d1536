"""docs/px4_bridge.md and fold_schedule.py say what the code and PX4 do (issue 25, "Docs that are wrong")."""
import math
from pathlib import Path

from morpho_model.px4_airframe import ca_rotor_params
from morpho_model.vehicle import load_vehicle
from morpho_mavlink_bridge import fold_schedule
from morpho_mavlink_bridge.fold_schedule import FoldSchedule, ScheduleConfig

REPO = Path(__file__).resolve().parents[3]
DOC = (REPO / "docs" / "px4_bridge.md").read_text()
BENCH = DOC[DOC.index("## Bench setup (real PX4)"):]
WORDS = {2: "two", 4: "four", 6: "six", 8: "eight"}


def params_file() -> dict[str, float]:
    out = {}
    for line in (REPO / "config" / "px4" / "morphocopter_4_2.params").read_text().splitlines():
        f = line.split("\t")
        if len(f) == 5 and not line.startswith("#"):
            out[f[2]] = float(f[3])
    return out


def test_the_rotor_axes_are_vertical_in_the_file_the_model_and_the_doc():
    vehicle = load_vehicle()
    geo, loaded = ca_rotor_params(0.0, vehicle), params_file()
    for i in range(4):
        for ax, want in (("AX", 0.0), ("AY", 0.0), ("AZ", -1.0)):
            assert geo[f"CA_ROTOR{i}_{ax}"] == want and loaded[f"CA_ROTOR{i}_{ax}"] == want
        ct = vehicle.rotors.thrust_max_n * math.cos(vehicle.geometry.motor_tilt_rad)
        assert loaded[f"CA_ROTOR{i}_CT"] == round(ct, 6) or math.isclose(loaded[f"CA_ROTOR{i}_CT"], ct, rel_tol=1e-6)
    motors = BENCH[BENCH.index("**Motors.**"):BENCH.index("**PX4 v1.14-v1.16")]
    assert "tilt (25 deg) in `CA_ROTORn_AX" not in motors
    assert "do **not** enter the 25 deg tilt" in motors and "equivalent vertical rotors" in motors


def test_fold_schedule_says_one_thing_about_when_px4_applies_geometry():
    doc = fold_schedule.__doc__
    assert "v1.14-1.16 applies a geometry change only" not in doc
    assert "v1.14 and v1.15 apply a geometry change only" in doc and "v1.16 dropped" in doc
    s = FoldSchedule(load_vehicle(), ScheduleConfig("auto"))
    s.set_version((1, 15, 4))
    assert s.mode == "prearm"
    s.set_version((1, 16, 0))
    assert s.mode == "inflight"


def test_param_sets_per_schedule_in_the_doc_are_the_codes():
    vehicle = load_vehicle()
    a0, a1 = vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad
    geo = [ca_rotor_params(a0 + f * (a1 - a0), vehicle) for f in (0.0, 0.3, 0.6, 1.0)]
    moving = {k for k in geo[0] if any(not math.isclose(g[k], geo[0][k], abs_tol=1e-9) for g in geo[1:])}
    n_inflight = 2 + len(moving)
    assert moving == {"CA_ROTOR0_PX", "CA_ROTOR0_PY", "CA_ROTOR1_PX", "CA_ROTOR1_PY"}
    assert f"two PARAM_SETs per schedule (the gains; the geometry waits for disarm), on v1.16+ {WORDS[n_inflight]}" in BENCH
    assert "two PARAM_SETs per schedule in flight, at most" not in BENCH      # the pre-v1.16 count as the rule


def test_bench_setup_names_what_px4_needs():
    assert "the paper's own\npath" not in DOC and "the paper's own path" not in DOC
    assert "uXRCE-DDS" in DOC[DOC.index("`auto` picks by PX4's AUTOPILOT_VERSION"):][:800]
    assert "v1.15.2" in DOC
    assert "COM_FAIL_ACT_T" in BENCH[:BENCH.index("**Motors.**")]                  # in the link set-up
    ekf = BENCH[BENCH.index("**EKF2 vision fusion.**"):]
    assert "EKF2_HGT_REF" in ekf and "reboot" in ekf[:ekf.index("EKF2_EV_DELAY")]
