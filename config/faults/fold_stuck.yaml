# The fold servo jams at t = 2.5 s of the fold/unfold mission (morpho sim morph), folded;
# the stack has no fold feedback (no encoder), so its fold estimate follows the commands.
description: "fold servo stuck from t = 2.5 s"
faults:
  - {kind: fold_stuck, start_s: 2.5}
