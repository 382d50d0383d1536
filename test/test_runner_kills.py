"""`morpho run --kill NODE@T` on either fault clock (--fault-clock armed | mission), without ROS:
Runner.kill_due on a stand-in for the runner's state."""
from types import SimpleNamespace

import pytest

from morpho_bringup import runner as runner_mod
from morpho_sim.faults import schedule_from_cli


class FakeRun:
    """What kill_due reads: the args, the ROS clock, the trajectory status, the processes."""

    def __init__(self, fault_clock: str):
        self.args = SimpleNamespace(fault_schedule=schedule_from_cli(kills=["state_estimator@6"]),
                                    fault_clock=fault_clock)
        self.t = 0.0
        self.node = SimpleNamespace(get_clock=lambda: SimpleNamespace(now=lambda: SimpleNamespace(
            nanoseconds=int(round(self.t * 1e9)))))
        self.flying = False
        self.state = {"traj": {}}
        self.procs = [SimpleNamespace(spec=SimpleNamespace(name="state_estimator"), alive=lambda: True,
                                      proc=SimpleNamespace(pid=424242))]
        self.lines: list[str] = []

    def log(self, text: str) -> None:
        self.lines.append(text)

    def at(self, t: float) -> "FakeRun":
        self.t = t
        runner_mod.Runner.kill_due(self)
        return self


@pytest.fixture
def killed(monkeypatch):
    pids = []
    monkeypatch.setattr(runner_mod.os, "killpg", lambda pid, sig: pids.append((pid, sig)))
    return pids


def test_kill_counts_from_arming(killed):
    run = FakeRun("armed").at(5.0)            # not flying yet: no clock
    run.flying = True
    run.at(10.0).at(15.9)
    assert killed == []
    run.at(16.0)
    assert killed == [(424242, runner_mod.signal.SIGKILL)]
    assert run.lines == ["fault injection: killing node 'state_estimator' (SIGKILL) at 6.00 s after arming"]
    run.at(30.0)
    assert len(killed) == 1                   # once


def test_kill_counts_from_the_mission_start(killed):
    run = FakeRun("mission")
    run.flying = True
    run.state["traj"] = {"state": "waiting", "t_s": "0.000"}
    run.at(10.0).at(16.5)                     # armed, the mission not started: no clock
    assert killed == []
    run.state["traj"] = {"state": "running", "t_s": "0.300"}
    run.at(17.0)                              # the mission started at 16.7
    run.at(22.6)
    assert killed == []
    run.at(22.75)
    assert len(killed) == 1
    assert run.lines == ["fault injection: killing node 'state_estimator' (SIGKILL) at 6.05 s after the "
                         "mission start"]
