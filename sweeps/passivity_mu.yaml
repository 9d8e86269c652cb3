# The passivity map of docs/passivity.md: nu against mu at the reference pose, one curve per modal damping
# ratio zeta_s (21 x 4 = 84 points at N = 10, about 4 min on 2 cores).
name: passivity_mu
description: passivity index of the truth plant's mu-tip output against mu, for four modal damping ratios, N = 10
compute: passivity
fixed:
  modes_per_link: 10
  C1: 0.5
  x: -0.3        # the reference pose of Table 3 (m, m, rad)
  y: 0.8
  phi: 0.0
axes:
  mu: {start: 0.0, stop: 1.0, num: 21}
  zeta_s: [0.005, 0.01, 0.02, 0.05]
figure: nu_vs_mu
