# The mocap's latency jumps by 100 ms for 3 s (a busy network or tracker PC); below the
# estimator's stale_s the estimate is extrapolated (latency compensation).
description: "mocap latency +100 ms for 3 s at t = 5 s"
faults:
  - {kind: mocap_latency, start_s: 5.0, duration_s: 3.0, latency_s: 0.1}
