# Rotor 0 (front right, upper arm) loses 30 % of its thrust from t = 5 s (a chipped prop or
# a weak ESC). PX4's mixer does not know; the attitude integrators trim what they can.
description: "rotor 0 loses 30 % of its thrust at t = 5 s"
faults:
  - {kind: motor_loss, start_s: 5.0, motor: 0, loss: 0.3}
