# A 1-cosine gust, 5 m/s peak toward the north, 2 s long (the discrete gust of MIL-F-8785C).
description: "wind gust 5 m/s north over 2 s at t = 5 s"
faults:
  - {kind: wind_gust, start_s: 5.0, duration_s: 2.0, speed_mps: 5.0, heading_deg: 0.0}
