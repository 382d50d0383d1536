"""`morpho run --kill NODE@T` on either fault clock (--fault-clock armed | mission), without ROS:
Runner.kill_due on a stand-in for the runner's state, fed by the runner's GraphWatch."""
from types import SimpleNamespace

import pytest

from morpho_bringup import runner as runner_mod
from morpho_bringup.watch import GraphWatch
from morpho_msgs_py.diagnostics import status_msg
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
    run.at(10.0).at(16.5)                     # armed, the mission not started: no clock
    assert killed == []
    watch = object.__new__(GraphWatch)        # the runner's /diagnostics reader, without a node
    watch.state, watch.on_level_change = run.state, None
    watch.state["levels"] = {}
    for stamp, t_s in ((16.5, None), (17.0, "0.300"), (17.5, "0.700")):   # waiting, then running
        values = {"state": "waiting", "t_s": "0.000"} if t_s is None else {"state": "running", "t_s": t_s}
        watch.on_diagnostics(status_msg(stamp, "trajectory_generator", "ok", values["state"], values))
    assert run.state["mission_epoch_s"] == pytest.approx(16.7)   # the first running status's
    run.at(17.0)
    run.at(22.6)
    assert killed == []
    run.at(22.75)
    assert len(killed) == 1
    assert run.lines == ["fault injection: killing node 'state_estimator' (SIGKILL) at 6.05 s after the "
                         "mission start"]
