# The runner SIGKILLs the position controller 6 s after arming (morpho run only; the same as
# --kill position_controller@6): the run ends with exit 1 naming the node, after landing.
description: "position controller killed at t = 6 s"
faults:
  - {kind: node_kill, start_s: 6.0, node: position_controller}
