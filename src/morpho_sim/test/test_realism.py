"""The realistic simulator's parts against known answers: the Dryden model's variance and PSD,
mocap jitter, model mismatch, per-rotor motor lags, battery sag and the paper's flight
times, rotor gyroscopic terms, the folded propellers' wake."""
import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from morpho_model.geometry import rotor_thrust_axes_frd
from morpho_model.vehicle import load_vehicle
from morpho_sim.battery import Battery, cell_ocv_v
from morpho_sim.disturbances import DrydenGust, dryden_psd
from morpho_sim.plant import Plant
from morpho_sim.scenarios import LAB, run_scenario
from morpho_sim.sensors import Mocap, small_rotation

V = load_vehicle()
PAPER_HOVER_S = {0.0: 200.75, math.pi / 2: 171.56}      # section IV-A, 4S 3300 mAh


# --- Dryden turbulence ----------------------------------------------------------------------

@pytest.mark.parametrize("comp", ["u", "v", "w"])
def test_dryden_psd_integrates_to_sigma_squared(comp):
    val, _ = quad(lambda w: dryden_psd(w, 0.7, 2.0, 1.5, comp), 0.0, np.inf, limit=400)
    assert val == pytest.approx(0.49, rel=1e-6)


def test_dryden_realisation_has_the_models_variance_and_spectrum():
    sig, L, Va, dt = (1.0, 0.6, 0.3), 2.0, 1.0, 0.02
    g = DrydenGust(sigma_mps=sig, length_scale_m=L, airspeed_mps=Va, seed=3, dt_s=dt)
    n = 60000                                             # 1200 s = 600 correlation times
    x = np.array([g.gust_uvw(k * dt) for k in range(n)])
    # variance: ~600 independent correlation times -> ~6 % standard error on sigma^2
    assert np.allclose(x.var(axis=0), np.square(sig), rtol=0.2)
    # u is exponentially correlated with time constant L / V: rho(L / V) = 1/e
    lag = int(round(L / Va / dt))
    u = x[:, 0] - x[:, 0].mean()
    rho = float(np.dot(u[:-lag], u[lag:]) / np.dot(u, u))
    assert rho == pytest.approx(math.exp(-1.0), abs=0.06)
    for i, comp in enumerate("uvw"):
        f, P = welch(x[:, i], fs=1.0 / dt, nperseg=2048)
        w = 2 * math.pi * f
        Pw = P / (2 * math.pi)                            # per rad/s, one-sided
        for lo, hi in ((0.3, 1.0), (1.0, 3.0), (3.0, 10.0)):   # the knee at V / L = 0.5 rad/s and the roll-off
            sel = (w > lo) & (w < hi)
            ratio = float(np.mean(Pw[sel] / dryden_psd(w[sel], sig[i], L, Va, comp)))
            assert 0.8 < ratio < 1.25, (comp, lo, ratio)


def test_dryden_is_a_pure_function_of_time_and_seed():
    a = DrydenGust(sigma_mps=1.0, seed=5)
    b = DrydenGust(sigma_mps=1.0, seed=5)
    late = b.wind_ned(123.456, (0, 0, 0))                 # b extends its grid out of order
    early = b.wind_ned(1.0, (0, 0, 0))
    assert np.array_equal(a.wind_ned(1.0, (0, 0, 0)), early)
    assert np.array_equal(a.wind_ned(123.456, (5, 5, -1)), late)
    assert not np.allclose(DrydenGust(sigma_mps=1.0, seed=6).wind_ned(1.0, (0, 0, 0)), early)


def test_dryden_longitudinal_axis_follows_the_mean_wind():
    g = DrydenGust(mean_wind_ned=(0.0, 2.0, 0.0), sigma_mps=(1.0, 0.0, 0.0), seed=1)
    w = np.array([g.wind_ned(0.05 * k, (0, 0, 0)) for k in range(400)])
    assert np.allclose(w[:, 0], 0.0) and np.allclose(w[:, 2], 0.0)     # u only: along east
    assert np.std(w[:, 1]) > 0.3 and abs(np.mean(w[:, 1]) - 2.0) < 1.0
    with pytest.raises(ValueError, match="length_scale_m"):
        DrydenGust(length_scale_m=0.0)


# --- mocap jitter -----------------------------------------------------------------------------

def fly(m, t_end=20.0):
    out, t = [], 0.0
    while t < t_end:
        if m.due(t):
            m.measure(t, [0.1 * t, 0.0, -1.0], np.eye(3))
        for s in m.poll(t):
            assert t >= s.arrival_s - 1e-9
            out.append(s)
        t = round(t + 0.0005, 9)
    return out


def test_mocap_jitter_adds_its_mean_latency_in_order_and_keeps_the_noise():
    plain = fly(Mocap(latency_s=0.01, dropout_prob=0.0, seed=4))
    jit = fly(Mocap(latency_s=0.01, jitter_s=0.002, dropout_prob=0.0, seed=4))
    lat = np.array([s.arrival_s - s.stamp_s for s in jit])
    assert lat.min() >= 0.01 - 1e-12
    # exponential extra of mean 2 ms; in-order delivery rarely adds (a 8.3 ms sample gap)
    assert lat.mean() == pytest.approx(0.012, abs=0.0004)
    arr = [s.arrival_s for s in jit]
    assert arr == sorted(arr) and [s.stamp_s for s in jit] == sorted(s.stamp_s for s in jit)
    n = min(len(plain), len(jit))            # same noise stream: the same positions
    assert all(np.array_equal(a.pos_ned, b.pos_ned) for a, b in zip(plain[:n], jit[:n]))


# --- model mismatch and motors ------------------------------------------------------------------

def test_mass_scale_makes_the_nominal_hover_thrust_sink_at_the_known_rate():
    T = Plant(V).hover_thrusts(0.0)
    p = Plant(V, drag=None, mass_scale=1.1)
    p.reset((0, 0, -5.0), rotor_thrusts_n=T)
    p.step(T, dt=0.2)
    # thrust holds m g, the vehicle weighs 1.1 m g: a = g (1 - 1 / 1.1) downwards
    assert p.state.vel_ned[2] == pytest.approx(V.gravity_mps2 * (1 - 1 / 1.1) * 0.2, rel=1e-3)


def test_inertia_scale_halves_the_angular_acceleration():
    rates = []
    for scale in (1.0, 2.0):
        p = Plant(V, drag=None, inertia_scale=scale)
        p.reset((0, 0, -5.0))
        T = p.hover_thrusts(0.0) + np.array([0.3, -0.3, -0.3, 0.3])  # a roll/pitch moment
        p.reset((0, 0, -5.0), rotor_thrusts_n=T)
        p.step(T, dt=0.01)
        rates.append(p.omega_frd)
    assert np.linalg.norm(rates[0]) > 0.01
    assert np.allclose(rates[1], 0.5 * rates[0], rtol=0.01, atol=1e-6)


def test_motor_constant_scale_and_per_rotor_time_constants():
    k = (1.2, 1.0, 0.9, 1.0)
    taus = (0.03, 0.06, 0.03, 0.03)
    p = Plant(V, drag=None, motor_constant_scale=k, motor_time_constants_s=taus, ground=False)
    T0 = np.full(4, 3.0)
    p.reset((0, 0, -50.0), rotor_thrusts_n=T0 * np.array(k))
    p.step(np.full(4, 6.0), dt=0.06)
    target = 6.0 * np.array(k)
    expect = target + (T0 * np.array(k) - target) * np.exp(-0.06 / np.array(taus))   # first order
    assert np.allclose(p.thrusts, expect, rtol=1e-6)
    p.step(np.full(4, 6.0), dt=1.0)
    assert np.allclose(p.thrusts, target, rtol=1e-6)          # thrust per command x k


def test_per_rotor_lag_path_agrees_with_the_scalar_path():
    def fly_plant(taus):
        p = Plant(V, motor_time_constants_s=taus)
        p.reset((0, 0, -2.0))
        T = p.hover_thrusts(0.0)
        for i in range(200):
            p.step(T + 0.4 * np.sin(0.05 * i + np.arange(4)), 0.4 + 0.002 * i, dt=0.002)
        return np.array(p.y)
    a = fly_plant(None)
    assert np.array_equal(a, fly_plant([0.03] * 4))            # equal lags: the scalar path
    b = fly_plant([0.03, 0.03, 0.03, 0.03 * (1 + 1e-9)])        # the vector path, same physics
    assert np.allclose(a, b, atol=1e-7)


# --- battery -----------------------------------------------------------------------------------

def test_cell_curve_known_points():
    assert cell_ocv_v(1.0) == pytest.approx(4.1027, abs=1e-3)    # Chen & Rincon-Mora eq. 4 at SOC 1
    assert cell_ocv_v(0.0) == pytest.approx(2.654, abs=1e-3)
    s = np.linspace(0, 1, 101)
    assert np.all(np.diff([cell_ocv_v(x) for x in s]) > 0)


def hover_time_to_empty(alpha, loss, v_empty_cell=3.5, dt=0.05):
    p = Plant(V, overlap_lift_loss=loss)
    T = p.hover_thrusts(alpha)            # the commands that hold the weight (before the loss)
    b = Battery()
    area = math.pi * (0.5 * V.geometry.prop_diameter_m) ** 2
    t = 0.0
    while b.cell_voltage_v > v_empty_cell and t < 2000.0:
        b.draw(T, area, dt)
        t += dt
    return t


def test_battery_reproduces_the_papers_hover_times():
    t0 = hover_time_to_empty(0.0, 0.0)
    # 3.5 V per cell under load as the "minimum specified battery voltage" (PX4's empty cell)
    assert t0 == pytest.approx(PAPER_HOVER_S[0.0], rel=0.25)
    t90 = hover_time_to_empty(math.pi / 2, LAB.overlap_lift_loss)
    ratio = PAPER_HOVER_S[math.pi / 2] / PAPER_HOVER_S[0.0]     # 0.855
    assert t90 / t0 == pytest.approx(ratio, abs=0.03)
    assert hover_time_to_empty(math.pi / 2, 0.0) == pytest.approx(t0, rel=1e-9)   # no loss: no penalty


def test_battery_sag_lowers_the_thrust_per_command():
    p = Plant(V, drag=None, battery=Battery(capacity_mah=300.0), ground=False)
    p.reset((0, 0, -50.0))
    T = p.hover_thrusts(0.0)
    p.step(T, dt=0.5)
    early = p.thrusts / T
    p.step(T, dt=20.0)
    late = p.thrusts / T
    assert np.all(late < early - 0.05)       # a small pack drained: (V / V_ref)^2 falls
    b = p.battery
    assert np.allclose(late, (b.voltage_v / b.v_ref) ** 2, rtol=2e-3)   # the settled thrust / command
    assert b.soc < 0.7
    pack = Battery()
    Plant(V, battery=pack).step(np.full(4, 5.0), dt=0.5)
    assert pack.soc == 1.0                     # the plant drains its own copy


# --- rotor gyroscopic terms ---------------------------------------------------------------------

def test_rotor_gyro_torque_is_minus_the_rate_of_the_rotor_momentum():
    p = Plant(V, drag=None, rotor_gyro=True, ground=False)
    T = np.array([6.0, 3.0, 4.0, 5.0])
    p.reset((0, 0, -50.0), alpha_rad=0.5, omega_frd=(0.8, -0.5, 0.3), rotor_thrusts_n=T)
    p.fold.command_alpha(1.2)
    p.set_command(T)
    p.advance(20)                              # the fold is moving
    alpha, adot = p.fold.alpha_rad, p.fold.alpha_rate_rad_s
    assert abs(adot) > 0.1
    Jr, s = p.rotor_inertia, np.asarray(V.rotors.spin, float)
    Om = np.sqrt(p.thrusts / (V.rotors.thrust_max_n / 3100.0 ** 2))
    w = p.omega_frd

    def h_world(dt):         # rotors' momentum in the world after dt of body rotation and fold
        a = rotor_thrust_axes_frd(alpha + adot * dt, V)
        return small_rotation(w * dt) @ ((s * Jr * Om) @ a)
    d = 1e-5
    dh = (h_world(d) - h_world(-d)) / (2 * d)  # body-frame d/dt of the momentum (R = I now)
    got = np.asarray(p.rotor_gyro_torque_frd())
    assert np.linalg.norm(got) > 1e-4
    assert np.allclose(got, -dh, rtol=2e-3, atol=1e-7)


def test_rotor_gyro_off_by_default_and_small_in_hover():
    a = Plant(V)
    assert a.rotor_gyro is False
    runs = [run_scenario("hover", 0.0, seed=0, duration_s=3.0,
                         plant_kwargs={"rotor_gyro": g}).metrics()["rmse_xy_m"] for g in (False, True)]
    assert runs[1] == pytest.approx(runs[0], abs=0.003)


# --- folded propellers' wake --------------------------------------------------------------------

def test_wake_fluctuation_only_on_overlapped_lower_rotors():
    for alpha, expect_rms in ((0.0, 0.0), (math.pi / 2, 0.05)):
        p = Plant(V, drag=None, wake_thrust_rms=0.05, wake_correlation_s=0.05, ground=False, seed=2)
        p.reset((0, 0, -500.0), alpha_rad=alpha)
        T = p.hover_thrusts(alpha)
        f = []
        for _ in range(4000):                          # 8 s at 500 steps/s = 160 correlation times
            p.step(T, dt=0.002)
            f.append(p.rotor_cmd / T)
        f = np.array(f)
        assert np.allclose(f[:, :2], 1.0)              # upper rotors: free air
        assert np.std(f[:, 2]) == pytest.approx(expect_rms, abs=0.012)


# --- scenarios pass the options through --------------------------------------------------------

def test_scenario_passes_plant_and_mocap_options():
    base = run_scenario("hover", 0.0, seed=0, duration_s=2.0).result
    heavy = run_scenario("hover", 0.0, seed=0, duration_s=2.0, plant_kwargs={"mass_scale": 1.1}).result
    assert heavy.pos_ned[-1, 2] - base.pos_ned[-1, 2] > 0.005      # heavier: sags below the hover point
    late = run_scenario("hover", 0.0, seed=0, duration_s=2.0, mocap_kwargs={"latency_s": 0.05}).result
    assert not np.allclose(late.pos_ned, base.pos_ned)
    lab = run_scenario("hover", 0.0, seed=0, duration_s=2.0, realistic=True)
    assert lab.extra.get("realistic") is True and lab.result.t[0] == 0.0
