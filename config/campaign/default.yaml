# Robustness campaign (`morpho sim campaign`): the model mismatch each randomized flight
# draws from its seed (issue 14 item 5). Every draw is uniform; see morpho_sim/mismatch.py.
# A key left out keeps the value below; an unknown key, a non-number or a value out of its
# physical bounds is one error naming this file, the field and the value (exit 2).
description: "Issue 14 item 5 ranges: mass +-10 %, C.O.M. 2 cm, inertia +-20 %, motor constant +-10 %, motor lag 20-60 ms, wind 3 m/s, mocap latency 5-30 ms"
ranges:
  mass_frac: 0.10                      # mass x [0.9, 1.1]
  com_offset_m: 0.02                   # each arm's C.O.M. in [-2, 2] cm along its arm
  inertia_frac: 0.20                   # inertia x [0.8, 1.2]
  motor_constant_frac: 0.10            # each motor's thrust constant x [0.9, 1.1]
  motor_time_constant_s: [0.020, 0.060]  # each motor's first-order lag, s
  gust_mps: 3.0                        # wind speed in [0, 3] m/s, any horizontal heading
  mocap_latency_s: [0.005, 0.030]      # s
