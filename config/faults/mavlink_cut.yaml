# The MAVLink link is cut both ways for 4 s (morpho run only): PX4 leaves OFFBOARD after
# COM_OF_LOSS_T and lands; the bridge reports the link lost after link_timeout_s and, when
# the link returns, neither sends a stale setpoint nor re-enters OFFBOARD by itself.
#   morpho run --mission config/missions/hover.yaml --fault-file config/faults/mavlink_cut.yaml
description: "MAVLink cut for 4 s at t = 6 s"
faults:
  - {kind: mavlink_cut, start_s: 6.0, duration_s: 4.0}
