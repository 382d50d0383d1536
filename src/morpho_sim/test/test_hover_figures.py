"""The paper's hover figures (section IV-A) in the lab conditions (morpho_sim.scenarios.LAB).

The paper: within 0.1 m (X-Y) 0.90 of the time unfolded and 0.82 folded (alpha = pi/2), the
folded hover the worse of the two. Here: the same kind of figure -- below 100 % -- within a
band of the paper's values, folded worse than unfolded for every seed, and the adaptive
law better than the fixed gains folded by more than the seed-to-seed spread. The seeds are
paired (the same seed: the same turbulence, motors and sensor noise for every alpha and law).
"""
import math

import numpy as np
import pytest

from morpho_sim.plots import PAPER_WITHIN_0_1M
from morpho_sim.scenarios import hover_evaluation, run_scenario

SEEDS = (0, 1, 2)
DURATION_S = 20.0            # + the lab's 10 s warm-up
#: the paper's two configurations differ by 0.08 and it calls that "no significant
#: degradation": a simulated figure within that of the paper's is the same kind of result
BAND = 0.08
FOLDED = math.pi / 2


@pytest.fixture(scope="module")
def adaptive():
    return hover_evaluation(alphas=(0.0, FOLDED), controllers=("adaptive",), seeds=SEEDS,
                            duration_s=DURATION_S)


@pytest.fixture(scope="module")
def fixed_folded():
    return hover_evaluation(alphas=(FOLDED,), controllers=("fixed",), seeds=SEEDS,
                            duration_s=DURATION_S)


@pytest.mark.parametrize("alpha", [0.0, FOLDED])
def test_within_0_1m_is_below_100_percent_and_near_the_papers(adaptive, alpha):
    s = adaptive[(alpha, "adaptive")]
    assert not s["crashed"]
    # pooled over the seeds (the paper's figure pools one ~200 s flight; a calm 20 s may
    # stay inside): not the ideal vehicle's 100 %
    assert s["frac_mean"] < 0.99
    assert abs(s["frac_mean"] - PAPER_WITHIN_0_1M[alpha]) < BAND, s["frac_within_0_1m"]


def test_folded_hover_is_worse_than_unfolded(adaptive):
    a0, a90 = adaptive[(0.0, "adaptive")], adaptive[(FOLDED, "adaptive")]
    assert a90["frac_mean"] < a0["frac_mean"]
    # paired seeds: the same air and motors, only the fold differs
    assert all(r90 > r0 for r0, r90 in zip(a0["rmse_xy_m"], a90["rmse_xy_m"]))


def test_adaptive_beats_fixed_gains_folded_by_more_than_the_seed_spread(adaptive, fixed_folded):
    ad, fx = adaptive[(FOLDED, "adaptive")], fixed_folded[(FOLDED, "fixed")]
    assert not fx["crashed"]
    # paired by seed (same air, motors, noise): the law's effect against how much that
    # effect varies from seed to seed
    d = np.array(fx["rmse_xy_m"]) - np.array(ad["rmse_xy_m"])
    assert np.all(d > 0), d
    assert d.mean() > 2.0 * d.std(ddof=1), d
    assert fx["frac_mean"] < ad["frac_mean"]


def test_the_ideal_vehicle_hovers_within_0_1m_all_the_time():
    # the same hover without the lab conditions: what the issue found (100 %), so the
    # figures above come from the conditions, not from the controllers
    m = run_scenario("hover", FOLDED, "adaptive", 0, 10.0).metrics()
    assert m["frac_within_0_1m"] == 1.0 and m["rmse_xy_m"] < 0.03
