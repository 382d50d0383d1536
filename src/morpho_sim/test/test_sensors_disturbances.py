"""Sensors (IMU on the lower arm, mocap with rate/latency/dropouts) and disturbances."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_sim.disturbances import ConstantWind, Drag, ImpulsePush, OscillatingFan, total_wind
from morpho_sim.sensors import Imu, Mocap, small_rotation


def test_small_rotation_is_rodrigues():
    rng = np.random.default_rng(0)
    for _ in range(10):
        r = rng.normal(0, 1, 3)
        assert small_rotation(r) == pytest.approx(Rotation.from_rotvec(r).as_matrix())
    assert small_rotation([0, 0, 0]) == pytest.approx(np.eye(3))


def test_imu_noise_free_is_truth_and_noise_statistics():
    R = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2]).as_matrix()
    w = np.array([0.1, -0.2, 0.3])
    f = np.array([0.0, 0.0, -9.81])
    s = Imu(noise=False).sample(0.0, R, w, f)
    assert s.R_fc == pytest.approx(R) and s.gyro_frd == pytest.approx(w) and s.accel_frd == pytest.approx(f)
    imu = Imu(gyro_noise_rad_s=0.01, gyro_bias_rad_s=0.0, attitude_offset_rad=0.0, seed=3)
    g = np.array([imu.sample(0.0, R, w, f).gyro_frd for _ in range(4000)])
    assert g.mean(axis=0) == pytest.approx(w, abs=1e-3)
    assert g.std(axis=0) == pytest.approx(np.full(3, 0.01), rel=0.1)
    a = Imu(seed=5).sample(0.0, R, w, f)
    b = Imu(seed=5).sample(0.0, R, w, f)
    assert a.gyro_frd == pytest.approx(b.gyro_frd)              # seeded
    assert Imu(seed=5).sample(0.0, R, w).accel_frd is None


def test_mocap_rate_latency_and_dropouts():
    m = Mocap(rate_hz=100.0, latency_s=0.02, noise=False)
    got = []
    for k in range(1001):
        t = k * 0.001
        if m.due(t):
            m.measure(t, [t, 0, -1], np.eye(3))
        got += m.poll(t)
    assert m.n_sampled == 101
    assert len(got) == 99                                      # two still in flight
    assert all(abs(s.arrival_s - s.stamp_s - 0.02) < 1e-12 for s in got)
    assert got[5].pos_ned[0] == pytest.approx(got[5].stamp_s)
    m = Mocap(rate_hz=100.0, dropout_prob=0.05, dropout_mean_s=0.05, seed=1)
    for k in range(20000):
        t = k * 0.01
        m.measure(t, [0, 0, -1], np.eye(3))
    frac = m.n_dropped / m.n_sampled
    assert 0.1 < frac < 0.35                                   # bursts of ~5 samples
    noisy = Mocap(pos_noise_m=0.001, dropout_prob=0.0, latency_s=0.0, seed=2)
    pts = []
    for k in range(2000):
        noisy.measure(k / 120, [1, 2, 3], np.eye(3))
        pts += noisy.poll(k / 120)
    p = np.array([s.pos_ned for s in pts])
    assert p.std(axis=0) == pytest.approx(np.full(3, 0.001), rel=0.1)


def test_drag_and_wind():
    d = Drag(0.3, 0.05)
    assert d.force_ned([1.0, 0, 0]) == pytest.approx([-0.35, 0, 0])
    assert d.force_ned([1.0, 0, 0], [1.0, 0, 0]) == pytest.approx(np.zeros(3))
    with pytest.raises(ValueError):
        Drag(-1.0)
    assert total_wind([ConstantWind([1, 2, 0]), ConstantWind([0, 1, 0])], 0.0, np.zeros(3)) == pytest.approx([1, 3, 0])


def test_oscillating_fan_sweeps_and_decays():
    fan = OscillatingFan(position_ned=(-2, 0, -1.2), heading_rad=0.0, turbulence=0.0)
    w = fan.wind_ned(0.0, np.array([0, 0, -1.2]))
    assert w[0] > 2.0 and abs(w[1]) < 1e-9 and w[2] == 0
    far = fan.wind_ned(0.0, np.array([4, 0, -1.2]))
    assert np.linalg.norm(far) < np.linalg.norm(w)
    # a quarter period later the beam points 35 deg east: the hover point sees less wind
    w2 = fan.wind_ned(fan.period / 4, np.array([0, 0, -1.2]))
    assert np.linalg.norm(w2) < np.linalg.norm(w)
    gusty = OscillatingFan(seed=4)
    speeds = [np.linalg.norm(gusty.wind_ned(t, np.zeros(3))) for t in np.linspace(0, 10, 200)]
    assert np.std(speeds) > 0.1
    assert OscillatingFan(seed=4).wind_ned(1.3, np.zeros(3)) == pytest.approx(gusty.wind_ned(1.3, np.zeros(3)))


def test_impulse_push():
    p = ImpulsePush(1.0, 0.2, [5.0, 0, 0], point_frd=[0, 0.1, 0])
    f, m = p.force_torque(0.5, np.zeros(3), np.eye(3))
    assert np.all(f == 0) and np.all(m == 0)
    f, m = p.force_torque(1.1, np.zeros(3), np.eye(3))
    assert f == pytest.approx([5, 0, 0]) and m == pytest.approx(np.cross([0, 0.1, 0], [5, 0, 0]))
    with pytest.raises(ValueError):
        ImpulsePush(0.0, -1.0, [1, 0, 0])


def test_imu_saturates_at_its_full_scale_as_the_sensor_does():
    """+-2000 deg/s, +-16 g (32767 of 32768 LSB): a hard touchdown reads 16 g, not 20, and the
    stack's plausibility bounds (the same full scale) take it."""
    from morpho_sim.sensors import ACCEL_FULL_SCALE_MPS2, GYRO_FULL_SCALE_RAD_S, Imu

    from morpho_control.plausibility import ACCEL_MAX_MPS2, GYRO_MAX_RAD_S

    for noise in (True, False):
        s = Imu(noise=noise, seed=1).sample(0.0, np.eye(3), [50.0, -50.0, 0.1], [0.0, 0.0, -20.0 * 9.80665])
        assert abs(s.gyro_frd[0]) == pytest.approx(GYRO_FULL_SCALE_RAD_S) and s.gyro_frd[1] == -s.gyro_frd[0]
        assert s.accel_frd[2] == pytest.approx(-ACCEL_FULL_SCALE_MPS2)
        assert abs(float(np.float32(s.accel_frd[2]))) <= ACCEL_MAX_MPS2        # as on the wire (float32)
        assert abs(float(np.float32(s.gyro_frd[0]))) <= GYRO_MAX_RAD_S
        assert abs(s.gyro_frd[2] - 0.1) < 0.1                                   # inside: untouched
