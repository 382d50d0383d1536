# The fold servo turns at 30 % of its speed (low battery voltage, a binding linkage).
description: "fold servo at 30 % speed"
faults:
  - {kind: fold_slow, start_s: 0.0, rate_scale: 0.3}
