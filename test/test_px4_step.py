"""The paper's adaptation claim on stock-PX4 semantics (morpho px4-step, ROS-free, deterministic).

A 10 deg body roll step at alpha = pi/2 through the bridge core and the simulated PX4 v1.15
(its rate controller and control allocator). The claims are comparative, against the
unfolded vehicle and the unscheduled PX4: scheduling must bring the folded response back
towards the alpha = 0 one.
"""
import math
import subprocess
import sys

import pytest

from morpho_bringup.px4_step import CASES, run_case, step_metrics

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def results():
    return {c: run_case(c, 10.0, math.pi / 2) for c in CASES}


def test_step_metrics_of_known_responses():
    import numpy as np

    t = np.linspace(0.0, 2.0, 2001)
    first_order = 1.0 - np.exp(-t / 0.1)
    rise, over, settle = step_metrics(t, first_order, 1.0)
    assert rise == pytest.approx(0.1 * math.log(9.0), abs=2e-3)        # 10-90 % of a first-order lag
    assert over == 0.0 and settle == pytest.approx(0.1 * math.log(10.0), abs=2e-3)
    zeta, wn = 0.3, 10.0
    wd = wn * math.sqrt(1 - zeta ** 2)
    second = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    assert step_metrics(t, second, 1.0)[1] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                                           abs=0.1)


def test_unscheduled_px4_rings_when_folded(results):
    ref, fixed = results["alpha 0"], results["fixed"]
    assert fixed.overshoot_pct > ref.overshoot_pct + 5.0
    assert fixed.cross_deg > 3 * ref.cross_deg


def test_scheduled_gains_remove_the_ringing(results):
    fixed, gains = results["fixed"], results["gains"]
    assert gains.k_factors[0] > 1.5                                    # more roll gain, folded
    assert gains.overshoot_pct < fixed.overshoot_pct / 2
    assert gains.cross_deg < fixed.cross_deg / 2
    assert gains.settle_s < fixed.settle_s / 2


def test_the_matching_geometry_restores_the_unfolded_response(results):
    ref = results["alpha 0"]
    for case in ("geometry", "gains + geometry"):
        r = results[case]
        assert r.rise_s == pytest.approx(ref.rise_s, rel=0.1)
        assert r.settle_s == pytest.approx(ref.settle_s, rel=0.1)
        assert r.overshoot_pct <= ref.overshoot_pct + 2.0


def test_cli_refuses_bad_flags():
    r = subprocess.run([sys.executable, "-m", "morpho_bringup.cli", "px4-step", "--step-deg", "90"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--step-deg 90.0: must be in [1, 30] deg" in r.stderr
