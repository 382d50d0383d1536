"""`morpho sim campaign`: the mismatch draws, the pass criteria, the executors agreeing bit
for bit (local process pool and a Dask LocalCluster), a broken course counted as failed,
and bad campaign files rejected with one message (exit 2)."""
import json
import math

import numpy as np
import pytest
import yaml

from morpho_model.paths import config_path
from morpho_sim import campaign
from morpho_sim.campaign import (COURSES, FlightSpec, NON_DETERMINISTIC_KEYS, load_campaign_config,
                                 run_flights, summarize, wilson_interval)
from morpho_sim.mismatch import Mismatch, Ranges, draw

N_DRAWS = 2000


def _strip(r):
    return {k: v for k, v in r.items() if k not in NON_DETERMINISTIC_KEYS}


# -- the draws ---------------------------------------------------------------------------------

def test_default_file_holds_the_issues_ranges():
    # the shipped file says what issue 14 item 5 says, number for number
    r = load_campaign_config(config_path(campaign.DEFAULT_CONFIG)).ranges
    assert r == Ranges(mass_frac=0.10, com_offset_m=0.02, inertia_frac=0.20, motor_constant_frac=0.10,
                       motor_time_constant_s=(0.020, 0.060), gust_mps=3.0,
                       mocap_latency_s=(0.005, 0.030))


def test_draws_stay_in_their_ranges_and_reach_the_edges():
    r = Ranges()
    d = [draw(s, r) for s in range(N_DRAWS)]

    def check(values, lo, hi):
        v = np.asarray(values, dtype=float).ravel()
        assert v.min() >= lo and v.max() <= hi, (v.min(), v.max(), lo, hi)
        # uniform draws: the chance that none of n falls in a 2 % strip at an edge is
        # 0.98^n (< 1e-17 for n = 2000), so both edges must be reached
        strip = 0.02 * (hi - lo)
        assert v.min() <= lo + strip and v.max() >= hi - strip, (v.min(), v.max(), lo, hi)

    check([x.mass_scale for x in d], 0.9, 1.1)
    check([x.inertia_scale for x in d], 0.8, 1.2)
    check([x.arm_com_offsets_m for x in d], -0.02, 0.02)
    check([x.motor_constant_scale for x in d], 0.9, 1.1)
    check([x.motor_time_constants_s for x in d], 0.020, 0.060)
    check([x.mocap_latency_s for x in d], 0.005, 0.030)
    check([x.gust_mps for x in d], 0.0, 3.0)
    heading = np.array([math.atan2(x.wind_ned[1], x.wind_ned[0]) for x in d])
    assert np.all(np.histogram(heading, bins=4, range=(-math.pi, math.pi))[0] > N_DRAWS // 8)
    assert all(x.wind_ned[2] == 0.0 for x in d)
    # every factor is a fraction of its range
    f = np.array([[x.factors(r)[k] for k in campaign.FACTORS] for x in d])
    assert f.min() >= 0.0 and f.max() <= 1.0 + 1e-12


def test_a_seed_is_its_draw():
    assert draw(17) == draw(17)
    assert draw(17) != draw(18)
    assert Mismatch.from_dict(json.loads(json.dumps(draw(17).to_dict()))) == draw(17)
    with pytest.raises(ValueError, match="seed"):
        draw(-1)


def test_zeroing_other_ranges_keeps_a_factors_draw():
    # one factor at a time reproduces that factor of a failed seed: every draw consumes the
    # stream the same way whatever its range
    full = draw(8)
    only_com = draw(8, Ranges(mass_frac=0.0, inertia_frac=0.0, motor_constant_frac=0.0,
                              motor_time_constant_s=(0.03, 0.03), gust_mps=0.0,
                              mocap_latency_s=(0.01, 0.01)))
    assert only_com.arm_com_offsets_m == full.arm_com_offsets_m
    assert only_com.mass_scale == 1.0 and only_com.gust_mps == 0.0


def test_zero_ranges_draw_the_nominal_vehicle():
    m = draw(5, Ranges(0.0, 0.0, 0.0, 0.0, (0.04, 0.04), 0.0, (0.01, 0.01)))
    assert m.mass_scale == 1.0 and m.inertia_scale == 1.0 and m.arm_com_offsets_m == (0.0, 0.0)
    assert m.motor_constant_scale == (1.0,) * 4 and m.motor_time_constants_s == (0.04,) * 4
    assert m.gust_mps == 0.0 and m.mocap_latency_s == 0.01


def test_kwargs_build_the_plant_and_the_gust_peaks_at_the_drawn_speed():
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.plant import Plant

    m = draw(3)
    kw = m.to_kwargs()
    p = Plant(load_vehicle(), 500.0, 0, **kw["plant_kwargs"])
    assert p.mass_scale == m.mass_scale and p.inertia_scale == m.inertia_scale
    (gust,) = kw["disturbances"]
    t = np.arange(0.0, 200.0, 0.1)
    w = np.array([gust.wind_ned(ti, np.zeros(3)) for ti in t])
    # mean = half the drawn wind: the time average over 200 s of a process with a ~2 s
    # correlation time has a standard error of sigma sqrt(2 * 2 / 200) = 0.07 m/s here
    # (sigma = 0.49 m/s); 0.3 m/s is > 4 of them
    np.testing.assert_allclose(w[:, :2].mean(axis=0), 0.5 * np.asarray(m.wind_ned[:2]), atol=0.3)
    # sigma = drawn / 6 per axis, so mean + 3 sigma = the drawn speed (the "gust up to")
    assert abs(float(np.std(w[:, 0])) - m.gust_mps / 6.0) < 0.3 * m.gust_mps / 6.0


def test_range_validation():
    with pytest.raises(ValueError, match="mass_frac"):
        Ranges(mass_frac=1.2)
    with pytest.raises(ValueError, match="mocap_latency_s"):
        Ranges(mocap_latency_s=(0.03, 0.01))


# -- pass criteria -----------------------------------------------------------------------------

def test_pass_criteria_known_answers():
    base = {"crashed": False, "crash_reason": None, "frac_within_0_1m": 0.9, "frac_within_0_2m": 0.9}
    gap = COURSES["gap"]
    assert gap.judge({**base, "min_clearance_m": 0.02})[0]
    assert not gap.judge({**base, "min_clearance_m": 0.0})[0]
    assert not gap.judge({**base, "crashed": True, "crash_reason": "collision", "min_clearance_m": 0.01})[0]
    hover = COURSES["hover"]
    assert hover.judge({**base, "frac_within_0_1m": 0.82})[0]       # the paper's folded figure
    assert not hover.judge({**base, "frac_within_0_1m": 0.81})[0]
    pert = COURSES["perturbation"]
    assert pert.judge({**base, "frac_within_0_2m": 0.51})[0]       # "mostly within 0.2 m"
    assert not pert.judge({**base, "frac_within_0_2m": 0.49})[0]


def test_wilson_interval_known_answer():
    # Wilson (1927) 95 % interval of 99/100: 0.9455 .. 0.9982 (tabulated, e.g. Newcombe 1998)
    lo, hi = wilson_interval(99, 100)
    assert lo == pytest.approx(0.9455, abs=5e-4) and hi == pytest.approx(0.9982, abs=5e-4)
    assert wilson_interval(0, 10)[0] == pytest.approx(0.0, abs=1e-12)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0, abs=1e-12)


# -- executors ---------------------------------------------------------------------------------

SHORT = dict(duration_s=1.0)      # 1 s hovers: the executors are under test, not the flight


def test_local_pool_and_dask_cluster_agree_bit_for_bit(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    specs = [FlightSpec("hover", s, **SHORT) for s in (0, 1)]
    here = run_flights(specs, workers=1, progress=False)
    pool = run_flights(specs, workers=2, progress=False)
    assert [_strip(r) for r in here] == [_strip(r) for r in pool]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        rc = campaign.main(["-n", "2", "--course", "hover", "--duration", "1", "--goal", "0",
                            "--scheduler", cluster.scheduler_address, "--out", str(tmp_path),
                            "--no-progress", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["executor"].startswith("dask")
    remote = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    # through JSON on the cluster side: compare the local results through JSON too
    assert [_strip(r) for r in remote] == [_strip(json.loads(json.dumps(r))) for r in here]
    for name in ("results.csv", "summary.json", "campaign.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_realistic_flies_the_mismatch_in_the_lab_conditions():
    ideal = campaign.fly_one(FlightSpec("hover", 2, duration_s=0.5))
    lab = campaign.fly_one(FlightSpec("hover", 2, duration_s=0.5, realistic=True))
    assert lab["realistic"] and not ideal["realistic"]
    assert lab["mismatch"] == ideal["mismatch"]          # the same draw ...
    assert lab["rmse_xy_m"] != ideal["rmse_xy_m"]        # ... flown in other air
    assert "--realistic" in campaign.reproduce_command(lab)


def test_an_unreachable_scheduler_is_a_clear_error(capsys):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:      # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    from dask import config

    with config.set({"distributed.comm.timeouts.connect": "1s"}):
        rc = campaign.main(["-n", "1", "--course", "hover", "--duration", "0.5", "--no-progress",
                            "--scheduler", f"tcp://127.0.0.1:{port}"])
    assert rc == 2
    assert f"127.0.0.1:{port}" in capsys.readouterr().err


# -- a broken course is counted as failed ------------------------------------------------------

def _blocked_world(tmp_path):
    """The gap course with a wall moved into the path: across the whole room at x 0.35-0.5,
    between the start (x = 0) and the 330 mm entrance (x = 1.5)."""
    world = yaml.safe_load(config_path("worlds/gap_course.yaml").read_text())
    world["obstacles"].append({"name": "moved_wall", "min": [0.35, -2.5, -3.0], "max": [0.5, 2.5, 0.0]})
    path = tmp_path / "blocked.yaml"
    path.write_text(yaml.safe_dump(world))
    return path


def test_a_wall_in_the_path_fails_the_flight_and_lists_it_worst(tmp_path, capsys):
    world = _blocked_world(tmp_path)
    # 4 s: the reference reaches the moved wall well before, and a crash stops the flight
    rc = campaign.main(["-n", "2", "--first-seed", "40", "--course", "gap", "--world", str(world),
                        "--duration", "4", "--workers", "1", "--no-progress", "--json",
                        "--out", str(tmp_path / "out")])
    assert rc == 1
    s = json.loads(capsys.readouterr().out)
    assert s["passed"] == 0 and s["flights"] == 2
    assert {w["seed"] for w in s["worst"]} == {40, 41}
    for w in s["worst"]:
        assert not w["passed"] and "collision" in w["reason"]
        assert f"--reproduce {w['seed']} --course gap" in w["reproduce"] and str(world) in w["reproduce"]
    # the listed command flies the same flight again
    rc = campaign.main(["--reproduce", "41", "--course", "gap", "--world", str(world), "--duration", "4"])
    again = json.loads(capsys.readouterr().out)
    assert rc == 1
    first = [json.loads(x) for x in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert _strip(again) == _strip([r for r in first if r["seed"] == 41][0])
    # and the results file alone gives the same summary again (e.g. merged from several machines)
    assert campaign.main(["--summarize", str(tmp_path / "out" / "results.jsonl"), "--json"]) == 1
    s2 = json.loads(capsys.readouterr().out)
    assert [w["seed"] for w in s2["worst"]] == [w["seed"] for w in s["worst"]]
    assert s2["worst"][0]["reproduce"] == s["worst"][0]["reproduce"]
    assert (s2["flights"], s2["passed"]) == (2, 0)


def test_summary_orders_failures_first():
    def r(seed, passed, crashed, margin_norm, course="gap"):
        return {"course": course, "seed": seed, "passed": passed, "crashed": crashed,
                "reason": "collision" if crashed else ("ok" if passed else "touched a wall"),
                "margin": margin_norm * 0.03, "margin_norm": margin_norm,
                "min_clearance_m": margin_norm * 0.03, "max_err_m": 0.1,
                "mismatch": draw(seed).to_dict(), "factors": draw(seed).factors(Ranges())}

    res = [r(0, True, False, 0.9), r(1, False, True, -0.1), r(2, True, False, 0.2),
           r(3, False, False, 0.0), r(4, True, False, 0.5)]
    s = summarize(res, n_worst=3)
    assert [w["seed"] for w in s["worst"]] == [1, 3, 2]
    assert s["passed"] == 3 and s["pass_rate"] == 0.6 and not s["goal_met"]
    assert s["failure_reasons"] == {"collision": 1, "touched a wall": 1}


# -- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("body,field,value", [
    ({"ranges": {"mass_frac": 1.5}}, "ranges.mass_frac", "1.5"),
    ({"ranges": {"mas_frac": 0.1}}, "ranges.mas_frac", "0.1"),
    ({"ranges": {"mocap_latency_s": [0.03, 0.01]}}, "ranges.mocap_latency_s", "[0.03, 0.01]"),
    ({"ranges": {"gust_mps": "strong"}}, "ranges.gust_mps", "'strong'"),
    ({"ranges": [1, 2]}, "ranges", "[1, 2]"),
    ({"range": {}}, "range", "{}"),
])
def test_bad_campaign_file_is_one_error_exit_2(tmp_path, capsys, body, field, value):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(body))
    rc = campaign.main(["--config", str(path), "--reproduce", "0", "--course", "hover"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and f"'{field}'" in err and value in err, err


@pytest.mark.parametrize("argv,needle", [
    (["--course", "moon"], "moon"),
    (["-n", "0"], "--flights"),
    (["--workers", "0"], "--workers"),
    (["--goal", "1.5"], "--goal"),
    (["--world", "config/worlds/gap_course.yaml", "--course", "hover"], "--world"),
    (["--log", "x.csv"], "--log"),
])
def test_bad_flags_exit_2(capsys, argv, needle):
    assert campaign.main(argv) == 2
    assert needle in capsys.readouterr().err


def test_summarize_rejects_a_file_that_is_no_results_file(tmp_path, capsys):
    bad = tmp_path / "r.jsonl"
    bad.write_text('{"course": "gap"}\n{"seed": 1}\n')
    assert campaign.main(["--summarize", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "line 1" in err


def test_help_through_morpho_sim(capsys):
    from morpho_sim import cli

    assert cli.main(["campaign", "--help"]) == 0
    out = capsys.readouterr().out
    assert "morpho sim campaign" in out and "--scheduler" in out and "--reproduce" in out
    assert all(name in out for name in COURSES)
    assert cli.main(["--help"]) == 0
    assert "campaign" in capsys.readouterr().out
