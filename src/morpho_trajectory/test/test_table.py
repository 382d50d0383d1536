"""SetpointTable: the node's lookup agrees with point-by-point sampling of the trajectory."""
import numpy as np
import pytest

from morpho_model.vehicle import load_vehicle
from morpho_trajectory.mission import load_mission
from morpho_model.paths import config_dir
from morpho_trajectory.table import SetpointTable
from morpho_trajectory.trajectory import solve_mission

V = load_vehicle()


@pytest.fixture(scope="module")
def traj():
    return solve_mission(load_mission(config_dir() / "missions" / "fold_unfold.yaml"), V)


def test_lookup_matches_exact_sampling_within_the_interpolation_bound(traj):
    table = SetpointTable(traj, 0.02)
    rng = np.random.default_rng(1)
    ts = np.concatenate([rng.uniform(0.0, traj.duration_s, 300), [0.0, traj.duration_s, 0.01, 0.02]])
    exact = traj.sample_many(ts)
    acc_max = float(np.max(np.abs(traj.sample_many(np.linspace(0, traj.duration_s, 5000))["acc_ned"])))
    for k, t in enumerate(ts):
        sp = table.at(float(t))
        # linear interpolation of a C2 curve: |error| <= max|p''| h^2 / 8
        assert np.max(np.abs(sp.pos_ned - exact["pos_ned"][k])) <= acc_max * 0.02 ** 2 / 8 + 1e-9
        assert np.max(np.abs(sp.vel_ned - exact["vel_ned"][k])) < 5e-3
        assert sp.alpha_rad == pytest.approx(exact["alpha_rad"][k], abs=5e-3)
        assert sp.yaw_rad == pytest.approx(exact["yaw_rad"][k], abs=1e-3)


def test_time_is_clamped_like_trajectory_sample(traj):
    table = SetpointTable(traj, 0.02)
    end = traj.sample(traj.duration_s)
    assert np.allclose(table.at(traj.duration_s + 5.0).pos_ned, end.pos_ned)
    assert np.allclose(table.at(-1.0).pos_ned, traj.sample(0.0).pos_ned)


def test_bad_step_and_time_are_refused(traj):
    with pytest.raises(ValueError, match="step_s"):
        SetpointTable(traj, 0.0)
    with pytest.raises(ValueError, match="finite"):
        SetpointTable(traj, 0.02).at(float("nan"))
