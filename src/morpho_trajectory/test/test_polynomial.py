"""Minimum-snap / minimum-jerk polynomials: closed forms, continuity, boundaries, optimality."""
import numpy as np
import pytest

from morpho_trajectory.polynomial import (from_knot_derivatives, solve_min_derivative,
                                          unit_matrices)

RNG = np.random.default_rng(7)


def random_problem(n, axes=3, seed=0):
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.4, 2.5, n - 1))])
    values = rng.normal(scale=2.0, size=(n, axes))
    return times, values


def quad_cost(poly, axis, n_gauss=12):
    """Independent cost: Gauss-Legendre quadrature of the sampled r-th derivative."""
    x, w = np.polynomial.legendre.leggauss(n_gauss)
    total = 0.0
    for a, b in zip(poly.times[:-1], poly.times[1:]):
        t = 0.5 * (b - a) * x + 0.5 * (a + b)
        # stay strictly inside the segment so evaluation uses it
        d = poly.evaluate(t, poly.r)[:, axis]
        total += 0.5 * (b - a) * np.sum(w * d * d)
    return total


@pytest.mark.parametrize("r, expected", [
    (4, lambda s: 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7),
    (3, lambda s: 10 * s**3 - 15 * s**4 + 6 * s**5),
])
def test_single_segment_rest_to_rest_closed_form(r, expected):
    poly = solve_min_derivative([0.0, 2.5], [[0.0], [3.0]], r)
    s = np.linspace(0, 1, 11)
    assert np.allclose(poly.evaluate(2.5 * s)[:, 0], 3.0 * expected(s), atol=1e-12)
    assert poly.degree == 2 * r - 1 and poly.coeffs.shape[-1] == 2 * r


@pytest.mark.parametrize("r", [3, 4])
@pytest.mark.parametrize("n", [3, 6, 25])
def test_interpolates_and_is_continuous_to_2r_minus_2(r, n):
    times, values = random_problem(n, seed=n + r)
    poly = solve_min_derivative(times, values, r)
    assert np.allclose(poly.evaluate(times), values, atol=1e-9)
    inner = times[1:-1]
    seg_left = np.arange(n - 2)
    for k in range(2 * r - 1):          # derivatives 0 .. 2r-2 continuous
        # evaluate each side from its own segment's polynomial (no clamping ambiguity)
        left = _eval_on_segment(poly, seg_left, inner, k)
        right = _eval_on_segment(poly, seg_left + 1, inner, k)
        scale = 1.0 + np.abs(left).max()
        assert np.abs(left - right).max() < 1e-7 * scale, f"derivative {k} jumps"
    # the (2r-1)-th derivative is piecewise constant and jumps in general
    left = _eval_on_segment(poly, seg_left, inner, 2 * r - 1)
    right = _eval_on_segment(poly, seg_left + 1, inner, 2 * r - 1)
    assert np.abs(left - right).max() > 1e-6


def _eval_on_segment(poly, seg, t, k):
    from morpho_trajectory.polynomial import _falling
    T = poly.durations[seg]
    tau = (t - poly.times[seg]) / T
    j = np.arange(k, 2 * poly.r)
    basis = tau[:, None] ** (j - k) * _falling(j, k)
    return np.einsum("nj,naj->na", basis, poly.coeffs[seg][:, :, k:]) / (T ** k)[:, None]


@pytest.mark.parametrize("r", [3, 4])
def test_boundary_conditions_rest_and_given_velocity(r):
    times, values = random_problem(5, seed=3)
    poly = solve_min_derivative(times, values, r)
    for k in range(1, r):
        assert np.allclose(poly.evaluate([times[0], times[-1]], k), 0.0, atol=1e-9)
    v0, v1 = np.array([0.5, -0.2, 0.1]), np.array([-1.0, 0.3, 0.0])
    start = np.zeros((r - 1, 3)); start[0] = v0
    end = np.zeros((r - 1, 3)); end[0] = v1
    poly = solve_min_derivative(times, values, r, start_derivs=start, end_derivs=end)
    assert np.allclose(poly.evaluate([times[0]], 1)[0], v0, atol=1e-9)
    assert np.allclose(poly.evaluate([times[-1]], 1)[0], v1, atol=1e-9)
    for k in range(2, r):
        assert np.allclose(poly.evaluate([times[0], times[-1]], k), 0.0, atol=1e-9)


def test_stop_knots_are_at_rest():
    times, values = random_problem(6, seed=4)
    stop = np.zeros(6, bool); stop[2] = True
    poly = solve_min_derivative(times, values, 4, stop=stop)
    for k in range(1, 4):
        assert np.allclose(poly.evaluate([times[2]], k), 0.0, atol=1e-9)


@pytest.mark.parametrize("r", [3, 4])
def test_cost_matches_quadrature(r):
    times, values = random_problem(7, seed=11)
    poly = solve_min_derivative(times, values, r)
    for axis in range(3):
        assert poly.cost()[axis] == pytest.approx(quad_cost(poly, axis), rel=1e-9)


@pytest.mark.parametrize("r", [3, 4])
def test_optimality_perturbing_free_derivatives_raises_cost(r):
    times, values = random_problem(8, axes=2, seed=5)
    poly = solve_min_derivative(times, values, r)
    J0 = poly.cost()
    rng = np.random.default_rng(r)
    for _ in range(20):
        delta = np.zeros_like(poly.knot_derivs)
        delta[1:-1, 1:, :] = rng.normal(size=delta[1:-1, 1:, :].shape)   # the free ones only
        for eps in (1e-1, 1e-3):
            plus = from_knot_derivatives(times, poly.knot_derivs + eps * delta, r).cost()
            minus = from_knot_derivatives(times, poly.knot_derivs - eps * delta, r).cost()
            assert np.all(plus > J0) and np.all(minus > J0)
            # stationary point: the first-order change vanishes (symmetric in eps)
            assert np.allclose(plus - J0, minus - J0, rtol=1e-5, atol=1e-12 * J0.max())


def test_matches_dense_kkt_solution_in_coefficients():
    """Independent formulation: coefficients as unknowns, equality constraints, dense KKT."""
    r = 4
    times, values = random_problem(6, axes=1, seed=9)
    m = len(times) - 1
    N = 2 * r
    _, _, Q1 = unit_matrices(r)
    T = np.diff(times)
    H = np.zeros((m * N, m * N))
    for s in range(m):
        H[s * N:(s + 1) * N, s * N:(s + 1) * N] = Q1 * T[s] ** (1 - 2 * r)
    from morpho_trajectory.polynomial import _falling
    j = np.arange(N)
    rows, rhs = [], []

    def deriv_row(s, tau, k):
        row = np.zeros(m * N)
        row[s * N:(s + 1) * N] = _falling(j, k) * np.where(j >= k, float(tau) ** np.maximum(j - k, 0), 0.0) / T[s] ** k
        return row
    for s in range(m):
        rows += [deriv_row(s, 0.0, 0), deriv_row(s, 1.0, 0)]
        rhs += [values[s, 0], values[s + 1, 0]]
    for s in range(m - 1):
        for k in range(1, r):      # only C^(r-1) imposed: optimality must give the rest
            rows.append(deriv_row(s, 1.0, k) - deriv_row(s + 1, 0.0, k)); rhs.append(0.0)
    for k in range(1, r):
        rows += [deriv_row(0, 0.0, k), deriv_row(m - 1, 1.0, k)]; rhs += [0.0, 0.0]
    A = np.array(rows)
    kkt = np.block([[2 * H, A.T], [A, np.zeros((len(rows), len(rows)))]])
    sol = np.linalg.solve(kkt, np.concatenate([np.zeros(m * N), rhs]))[:m * N].reshape(m, N)
    poly = solve_min_derivative(times, values, r)
    ts = np.linspace(times[0], times[-1], 400)
    dense = np.array([np.polyval(sol[s][::-1], (t - times[s]) / T[s])
                      for t, s in zip(ts, poly.segment_index(ts))])
    assert np.allclose(poly.evaluate(ts)[:, 0], dense, atol=1e-7)


def test_time_scaling_keeps_the_geometric_path():
    times, values = random_problem(6, seed=2)
    a = solve_min_derivative(times, values, 4)
    b = solve_min_derivative(3.0 * times, values, 4)
    ts = np.linspace(0, times[-1], 200)
    assert np.allclose(a.evaluate(ts), b.evaluate(3.0 * ts), atol=1e-8)


def test_many_waypoints_solve_is_accurate():
    times, values = random_problem(1000, axes=4, seed=1)
    poly = solve_min_derivative(times, values, 4)
    assert np.allclose(poly.evaluate(times), values, atol=1e-8)
    assert np.all(np.isfinite(poly.coeffs))


def test_bad_times_are_rejected():
    with pytest.raises(ValueError, match="increasing"):
        solve_min_derivative([0.0, 1.0, 1.0], np.zeros((3, 1)), 4)
    with pytest.raises(ValueError):
        solve_min_derivative([0.0], np.zeros((1, 1)), 4)
