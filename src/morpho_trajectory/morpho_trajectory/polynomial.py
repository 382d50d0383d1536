r"""Minimum-derivative piecewise polynomials through waypoints, as one sparse linear system.

Problem (per axis, all axes share the knot times): find a piecewise polynomial p(t) through
the knot values p(t_i) = x_i that minimises

    J = sum_segments  integral (d^r p / dt^r)^2 dt,      r = 4 (snap) or r = 3 (jerk),

with the derivatives 1..r-1 fixed at the two ends (rest, or a given start/end velocity) and,
optionally, at "stop" knots. The optimum is a polynomial of degree 2r - 1 on each segment
(7th order for minimum snap, 5th order for minimum jerk) that is C^(2r-2) at every free
interior knot.

Method (Richter, Bry & Roy, "Polynomial trajectory planning for aggressive quadrotor flight
in dense indoor environments", ISRR 2013, unconstrained formulation): the decision variables
are the derivatives 0..r-1 at every knot. Each segment is the Hermite interpolant of its two
end knots' derivatives, so continuity of derivatives 0..r-1 holds by construction, and the
cost is a quadratic form in those knot derivatives whose Hessian H is block tridiagonal
(blocks r x r). Splitting the variables into fixed (F: positions, boundary derivatives) and
free (P: interior derivatives 1..r-1), the optimum solves

    H_PP d_P = -H_PF d_F,

one sparse symmetric positive definite system of size (n - 2)(r - 1) for n knots, built and
solved in time linear in the number of segments (scipy.sparse + spsolve). The matrix depends
only on the knot times, so x, y, z and yaw are solved together as four right-hand sides.

Numerics: time is scaled by the mean segment duration before assembling H, and each segment
stores its coefficients on the unit interval tau = (t - t_i) / T_i in [0, 1].
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache
from math import factorial

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

#: Order name -> r, the derivative whose squared integral is minimised.
DERIVATIVE_OF_ORDER = {"snap": 4, "jerk": 3}


def _falling(j: np.ndarray, k: int) -> np.ndarray:
    """j! / (j - k)! elementwise (0 where j < k)."""
    j = np.asarray(j)
    out = np.ones(j.shape, dtype=float)
    for i in range(k):
        out *= (j - i)
    return np.where(j >= k, out, 0.0)


@lru_cache(maxsize=None)
def unit_matrices(r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, M^-1, Q1) for degree 2r-1 polynomials q(tau) = sum_j a_j tau^j on [0, 1].

    M maps coefficients to the end derivatives [q(0), ..., q^(r-1)(0), q(1), ..., q^(r-1)(1)];
    Q1 is the Gram matrix of the r-th derivative: a^T Q1 a = integral_0^1 (q^(r))^2 d tau.
    """
    n = 2 * r
    j = np.arange(n)
    M = np.zeros((n, n))
    for k in range(r):
        M[k, k] = factorial(k)
        M[r + k, :] = _falling(j, k)
    f = _falling(j, r)
    with np.errstate(divide="ignore", invalid="ignore"):
        Q1 = np.outer(f, f) / (j[:, None] + j[None, :] - 2 * r + 1)
    Q1[(j[:, None] < r) | (j[None, :] < r)] = 0.0
    Minv = np.linalg.inv(M)
    return M, Minv, Q1


@lru_cache(maxsize=None)
def _unit_cost(r: int) -> np.ndarray:
    """K = M^-T Q1 M^-1: the cost on [0, 1] as a quadratic form in the end derivatives."""
    _, Minv, Q1 = unit_matrices(r)
    K = Minv.T @ Q1 @ Minv
    return 0.5 * (K + K.T)


@dataclass(frozen=True)
class PiecewisePolynomial:
    """Piecewise polynomials of degree 2r-1 for several axes sharing knot times.

    ``coeffs[s, axis, j]`` multiplies tau^j on segment s, tau = (t - times[s]) / durations[s].
    ``knot_derivs[i, k, axis]`` is the k-th time derivative (k < r) at knot i.
    """

    times: np.ndarray
    coeffs: np.ndarray
    r: int
    knot_derivs: np.ndarray

    @property
    def durations(self) -> np.ndarray:
        return np.diff(self.times)

    @property
    def degree(self) -> int:
        return 2 * self.r - 1

    @property
    def n_segments(self) -> int:
        return self.coeffs.shape[0]

    def segment_index(self, t) -> np.ndarray:
        """Segment holding each time (times outside the knots map to the first/last segment)."""
        t = np.asarray(t, dtype=float)
        idx = np.searchsorted(self.times, t, side="right") - 1
        return np.clip(idx, 0, self.n_segments - 1)

    def evaluate(self, t, k: int = 0) -> np.ndarray:
        """k-th time derivative at times ``t`` (clamped to the knot span): shape (N, axes)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.times[0], self.times[-1])
        seg = self.segment_index(t)
        n_axes = self.coeffs.shape[1]
        if k >= 2 * self.r:
            return np.zeros((t.size, n_axes))
        T = self.durations[seg]
        tau = (t - self.times[seg]) / T
        j = np.arange(k, 2 * self.r)
        basis = tau[:, None] ** (j - k)[None, :] * _falling(j, k)[None, :]
        values = np.einsum("nj,naj->na", basis, self.coeffs[seg][:, :, k:])
        return values / (T ** k)[:, None]

    def cost(self) -> np.ndarray:
        """J per axis: sum over segments of the integral of the squared r-th derivative."""
        _, _, Q1 = unit_matrices(self.r)
        T = self.durations
        quad = np.einsum("saj,jk,sak->sa", self.coeffs, Q1, self.coeffs)
        return (quad * (T ** (1 - 2 * self.r))[:, None]).sum(axis=0)


def from_knot_derivatives(times, knot_derivs, r: int) -> PiecewisePolynomial:
    """Hermite segments from knot derivatives ``knot_derivs`` (n, r, axes): C^(r-1) by construction."""
    times = np.asarray(times, dtype=float)
    D = np.asarray(knot_derivs, dtype=float)
    T = np.diff(times)
    _, Minv, _ = unit_matrices(r)
    scale = T[:, None] ** np.arange(r)[None, :]                   # (m, r): T^k
    e = np.concatenate([D[:-1] * scale[:, :, None], D[1:] * scale[:, :, None]], axis=1)  # (m, 2r, axes)
    coeffs = np.einsum("jl,sla->saj", Minv, e)
    return PiecewisePolynomial(times, coeffs, r, D)


def solve_min_derivative(times, values, r: int, *, start_derivs=None, end_derivs=None,
                         stop=None) -> PiecewisePolynomial:
    """Minimum-r-th-derivative polynomials through ``values`` (n, axes) at ``times`` (n,).

    ``start_derivs`` / ``end_derivs``: (r-1, axes) derivatives 1..r-1 at the first/last knot
    (default zero: rest-to-rest). ``stop``: (n,) bool, interior knots where derivatives
    1..r-1 are held at zero. Everything else is optimal (see the module docstring).
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    n, n_axes = values.shape
    if times.shape != (n,) or n < 2:
        raise ValueError(f"need n >= 2 knot times matching values, got times {times.shape}, values {values.shape}")
    T = np.diff(times)
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise ValueError("knot times must be finite and strictly increasing")
    if r < 1:
        raise ValueError(f"r must be >= 1, got {r}")
    m = n - 1
    t_ref = float(T.mean())
    Ts = T / t_ref
    kpow = np.arange(r)

    fixed = np.zeros((n, r), dtype=bool)
    fixed[:, 0] = True
    fixed[0, :] = True
    fixed[-1, :] = True
    if stop is not None:
        stop = np.asarray(stop, dtype=bool)
        if stop.shape != (n,):
            raise ValueError(f"stop must have shape ({n},), got {stop.shape}")
        fixed[stop, :] = True

    # knot derivatives in scaled time: d~_k = d_k * t_ref^k
    D = np.zeros((n, r, n_axes))
    D[:, 0, :] = values
    for name, arr, row in (("start_derivs", start_derivs, 0), ("end_derivs", end_derivs, -1)):
        if arr is not None:
            arr = np.asarray(arr, dtype=float).reshape(r - 1, n_axes)
            D[row, 1:, :] = arr * (t_ref ** kpow[1:])[:, None]

    flat = D.reshape(n * r, n_axes)           # a view of D
    free = np.flatnonzero(~fixed.ravel())
    if free.size:
        K = _unit_cost(r)
        korder = np.concatenate([kpow, kpow])
        loc = np.concatenate([kpow, r + kpow])
        power = 1 - 2 * r + korder[:, None] + korder[None, :]
        with np.errstate(all="ignore"):          # overflow: caught as non-finite below
            vals = K[None, :, :] * Ts[:, None, None] ** power[None, :, :]
        base = (np.arange(m) * r)[:, None, None]
        rows = np.broadcast_to(base + loc[None, :, None], vals.shape)
        cols = np.broadcast_to(base + loc[None, None, :], vals.shape)
    # Knot times far apart in scale (1e-300 s next to 10 s) overflow T^(1-2r) or make H
    # singular: numpy and scipy then only warn and return inf/NaN. That is an error of the
    # knot times, said once, never a NaN polynomial handed on as if it were a trajectory.
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if free.size:
            H = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(n * r, n * r))
            fixed_idx = np.flatnonzero(fixed.ravel())
            H_free = H[free]
            H_pp = H_free[:, free].tocsc()
            rhs = -(H_free[:, fixed_idx] @ flat[fixed_idx])
            sol = spsolve(H_pp, rhs)
            flat[free] = np.asarray(sol).reshape(free.size, n_axes)
        D /= (t_ref ** kpow)[None, :, None]
        poly = from_knot_derivatives(times, D, r)
        finite = bool(np.all(np.isfinite(poly.coeffs)))
    if not finite:
        raise ValueError(f"the knot times give no finite minimum-derivative solution (segment durations "
                         f"{T.min():.3g} s to {T.max():.3g} s are too far apart in scale)")
    return poly


__all__ = ["DERIVATIVE_OF_ORDER", "PiecewisePolynomial", "from_knot_derivatives",
           "solve_min_derivative", "unit_matrices"]
