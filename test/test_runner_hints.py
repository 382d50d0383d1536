"""`morpho run`'s summary: the hint for a run the machine was too busy to fly."""


def test_a_starved_failed_run_gets_a_hint_to_fly_slower():
    """Recorded rates of runs on this machine: flew well 153/250 and 185/250 Hz; crashed
    starved 109/249 and 124/252 Hz (wrench/IMU)."""
    from morpho_bringup.runner import starvation_hint

    def rates(wrench, imu):
        return {"/morpho/imu": {"rate_hz": imu}, "/morpho/wrench/setpoint": {"rate_hz": wrench}}

    assert starvation_hint(rates(153, 250)) is None and starvation_hint(rates(185, 250)) is None
    for w, i in ((109, 249), (124, 252)):
        hint = starvation_hint(rates(w, i))
        assert hint and "--speed 0.7" in hint and f"{w} Hz" in hint
    assert starvation_hint({}) is None and starvation_hint(rates(0.0, 0.0)) is None
    assert starvation_hint(rates(0.0, 287.0)) is None                # a node died: not load
