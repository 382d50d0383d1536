"""`morpho run --strict-px4` (morpho_bringup.runner) builds the sim node's and the bridge's
parameters as the first-flight bench set-up; moved here from morpho_sim's tests, which must not
import the runner (package layering)."""
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


def test_morpho_run_strict_px4_sets_up_the_sim_and_the_bridge_as_the_bench(tmp_path):
    """`morpho run --strict-px4`: the sim node gets strict_px4 and the bench set-up of
    docs/first-flight.md as px4_params (which the sim node accepts), PX4 1.15 by default, and the
    bridge sends its vision ODOMETRY; without it the kind simulation stays as it was (no
    ODOMETRY, 1.13). --strict-px4 with --bench or with 1.13 is refused."""
    from morpho_bringup.runner import _validate, build_parser, build_specs
    from morpho_model.config import ConfigError

    from morpho_sim.sim_node import parse_param_overrides

    hover = str(REPO / "config" / "missions" / "hover.yaml")

    def specs(*extra):
        args = build_parser().parse_args(["--mission", hover, *extra])
        args.start_ned = None
        _validate(args)
        args.start_ned = (0.0, 0.0, 0.0)
        out = build_specs(args, tmp_path, REPO / "config", tmp_path / "mission.yaml", {"px4": 1, "onboard": 2})
        return args, {s.name: s for s in out}

    args, s = specs("--strict-px4")
    assert args.px4_version == "1.15"
    sim, bridge = s["sim"].overrides, s["px4_bridge"].overrides
    assert sim["strict_px4"] is True and sim["px4_version"] == "1.15"
    bench = dict(parse_param_overrides(sim["px4_params"]))
    assert bench["COM_PREARM_MODE"] == 2 and bench["EKF2_HGT_REF"] == 3 and bench["EKF2_MAG_TYPE"] == 5
    file_params = yaml.safe_load((REPO / "config" / "params" / "sim.yaml").read_text())["/**"]["ros__parameters"]
    out = int(file_params["fold_servo_output"])
    dis = f"PWM_MAIN_DIS{out}" if out <= 8 else f"PWM_AUX_DIS{out - 8}"
    assert bench[dis] == pytest.approx(file_params["fold_pwm_at_alpha_min_us"])
    assert bench["EKF2_EV_DELAY"] == pytest.approx(1000.0 * file_params["mocap_latency_s"])
    assert "odometry_rate_hz" not in bridge                 # the bridge's own 50 Hz
    # every name is one the strict stand-in has
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig
    Px4Sitl(load_vehicle(), SitlConfig(strict=True, px4_version="1.15", param_overrides=tuple(bench.items())))

    args, s = specs()
    assert args.px4_version == "1.13" and s["sim"].overrides["strict_px4"] is False
    assert "px4_params" not in s["sim"].overrides and s["px4_bridge"].overrides["odometry_rate_hz"] == 0.0

    for extra in (("--strict-px4", "--bench"), ("--strict-px4", "--px4-version", "1.13")):
        with pytest.raises(ConfigError):
            specs(*extra)


def test_px4_params_text_is_refused_where_px4_could_not_hold_a_value():
    from morpho_sim.sim_node import parse_param_overrides

    assert parse_param_overrides("COM_PREARM_MODE=2; PWM_AUX_DIS1=1000") == (("COM_PREARM_MODE", 2.0),
                                                                            ("PWM_AUX_DIS1", 1000.0))
    assert parse_param_overrides(" ; ") == ()
    for bad in ("COM_OF_LOSS_T=1e39", "COM_OF_LOSS_T=-1e300", "COM_OF_LOSS_T=nan", "COM_OF_LOSS_T=inf",
                "COM_OF_LOSS_T", "=1", "COM_OF_LOSS_T=0x10"):
        with pytest.raises(ValueError, match="COM_OF_LOSS_T|=1"):
            parse_param_overrides(bad)
