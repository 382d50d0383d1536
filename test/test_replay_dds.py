"""DDS replay: the real position and attitude controller processes, fed the golden hover bag's
recorded inputs over DDS in lock-step with /clock, publish what they published in flight."""
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DATA = Path(__file__).resolve().parent / "data"
BAG = DATA / "hover_a0" / "bag"


def _window(node: str):
    """Position controller: from the start of the recording (the node had just started: its
    hold position is known) to 2 s after arming. Attitude controller: from 0.5 s before
    arming (disarmed: its integrators are held at zero) to 1.5 s after."""
    from morpho_bringup.replay import PX4_STATUS, read_topics
    from morpho_msgs_py.diagnostics import status_values

    for r in read_topics(BAG, [PX4_STATUS])[PX4_STATUS]:
        if status_values(r.msg).get("armed") == "true":
            return (0.0, r.stamp + 2.0) if node == "position_controller" else (r.stamp - 0.5, r.stamp + 1.5)
    raise AssertionError("the golden hover bag never arms")


@pytest.mark.parametrize("node", ["position_controller", "attitude_controller"])
def test_dds_replay_of_the_real_node(node, tmp_path):
    from morpho_bringup.replay import replay_dds

    r = replay_dds(BAG, node, t_range=_window(node), log_path=tmp_path / f"{node}.log")
    log = (tmp_path / f"{node}.log").read_text(errors="replace")
    assert r.ok, r.summary() + "\n--- node log ---\n" + log[-3000:]
    out = next(iter(r.outputs.values()))
    assert out["compared"] > 100 and out["missing"] <= 0.02 * out["compared"]


def test_dds_replay_detects_a_changed_gain(tmp_path):
    from morpho_bringup.replay import WRENCH, replay_dds

    r = replay_dds(BAG, "attitude_controller", overrides={"gains.roll_pitch.kd": 0.45},
                   t_range=_window("attitude_controller"), log_path=tmp_path / "att.log")
    assert not r.ok
    assert r.first.topic == WRENCH and r.first.field.startswith("torque_frd")
