# 30 % of the MAVLink datagrams lost both ways for 10 s (morpho run only): the 100 Hz
# setpoint stream and command retries ride it out.
description: "MAVLink packet loss 30 % for 10 s at t = 5 s"
faults:
  - {kind: mavlink_loss, start_s: 5.0, duration_s: 10.0, prob: 0.3}
