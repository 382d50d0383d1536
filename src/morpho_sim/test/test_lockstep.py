"""Lockstep and Pace: when the simulator may step, on a fake wall clock."""
import math

import pytest

from morpho_sim.lockstep import Lockstep, Pace


def test_free_running_until_the_first_answer_then_waits_for_each():
    L = Lockstep(timeout_s=0.5)
    L.sent("imu", 4000, wall_s=0.0)
    assert not L.blocked(0.001)                        # nothing answered yet: free running
    assert L.answered("imu", 4000, wall_s=0.002)       # the first answer engages it
    assert L.engaged == "imu" and L.events == ["lockstep engaged on imu samples"]
    L.sent("imu", 8000, wall_s=0.004)
    assert L.blocked(0.005) and L.deadline() == pytest.approx(0.504)
    assert L.answered("imu", 8000, wall_s=0.0065)
    assert not L.blocked(0.0066)
    lat = L.latency_summary("imu")
    assert lat["n"] == 2 and lat["max_s"] == pytest.approx(0.0025) and lat["p50_s"] == pytest.approx(0.00225)


def test_an_answer_that_never_comes_costs_one_timeout_then_free_running():
    L = Lockstep(timeout_s=0.1)
    L.sent("imu", 1, 0.0)
    L.answered("imu", 1, 0.001)
    L.sent("imu", 2, 0.004)
    assert L.blocked(0.05)
    assert not L.blocked(0.105)                        # ran out: counted once
    assert L.timeouts == 1 and L.engaged is None and "lockstep timeout" in L.events[-1]
    assert L.timeout_at_s == [2e-6] and L.summary()["timeout_at_s"] == [0.0]
    for k in range(3, 10):                             # the stack is silent: no further waits
        L.sent("imu", k, 0.2 + k * 0.004)
        assert not L.blocked(0.2 + k * 0.004 + 0.2)
    assert L.timeouts == 1
    L.answered("imu", 9, 0.3)                          # a late answer engages it again
    L.sent("imu", 10, 0.31)
    assert L.blocked(0.32)


def test_answers_match_by_sample_time_only():
    L = Lockstep(timeout_s=0.5, remember=4)
    L.sent("mocap", 8, 0.0)
    assert not L.answered("mocap", 9, 0.001)           # no such sample: not an answer
    assert not L.answered("imu", 8, 0.001)             # other kind
    assert L.answered("mocap", 8, 0.002)
    assert not L.answered("mocap", 8, 0.003)           # answered once only
    # an answer to a newer sample than the one awaited also releases the wait (a skipped one)
    L.sent("mocap", 16, 0.01)
    L.sent("mocap", 24, 0.018)
    assert L.blocked(0.019)
    assert L.answered("mocap", 24, 0.02) and not L.blocked(0.02)


def test_samples_forgotten_unanswered_are_counted_after_engagement():
    L = Lockstep(timeout_s=0.5, remember=3)
    for k in range(5):                                 # before any answer: not missed, just free running
        L.sent("imu", k, k * 0.004)
    assert L.unanswered["imu"] == 0
    L.answered("imu", 4, 0.02)
    for k in range(5, 10):
        L.sent("imu", k, k * 0.004)
    assert L.unanswered["imu"] == 4                    # 3 older ones plus the newest beyond the 3 remembered


def test_bad_timeout_is_refused():
    with pytest.raises(ValueError, match="timeout_s"):
        Lockstep(timeout_s=0.0)


def test_pace_is_an_upper_bound_and_slows_instead_of_catching_up():
    P = Pace(speed=1.0, max_lag_s=0.1, wall0=100.0)
    assert P.due(0.004) == pytest.approx(100.004)
    P.stepped(100.004, 0.004)
    # the stack held the simulation for 1 s: re-anchored, the next step is not due in the past
    P.stepped(101.5, 0.008)
    assert P.due(0.012) == pytest.approx(101.504)
    assert P.rtf(101.5, 0.008) == pytest.approx(0.008 / 1.5)
    P2 = Pace(speed=2.0, max_lag_s=0.1, wall0=0.0)
    assert P2.due(1.0) == pytest.approx(0.5)
    assert math.isnan(P2.rtf(0.0, 0.0))
    with pytest.raises(ValueError, match="speed"):
        Pace(speed=0.0, max_lag_s=0.1, wall0=0.0)


def test_recent_rtf_follows_the_last_seconds():
    P = Pace(speed=1.0, max_lag_s=10.0, wall0=0.0)
    t = 0.0
    for k in range(1, 41):                             # 10 s at real time
        t += 0.25
        P.stepped(k * 0.25, t)
    for k in range(41, 81):                            # 10 s at half speed
        t += 0.125
        P.stepped(k * 0.25, t)
    assert P.rtf_recent(20.0, t) == pytest.approx(0.5, abs=0.05)
    assert P.rtf(20.0, t) == pytest.approx(0.75)
