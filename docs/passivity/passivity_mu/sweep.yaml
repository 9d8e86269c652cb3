name: passivity_mu
description: passivity index of the truth plant's mu-tip output against mu, for four
  modal damping ratios, N = 10
compute: passivity
fixed:
  modes_per_link: 10
  C1: 0.5
  x: -0.3
  y: 0.8
  phi: 0.0
axes:
  mu:
    start: 0.0
    stop: 1.0
    num: 21
  zeta_s:
  - 0.005
  - 0.01
  - 0.02
  - 0.05
figure: nu_vs_mu
