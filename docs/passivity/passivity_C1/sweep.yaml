name: passivity_C1
description: passivity index of the truth plant against the load share C1, mu = 0.8,
  N = 10
compute: passivity
fixed:
  modes_per_link: 10
  mu: 0.8
  zeta_s: 0.01
  x: -0.3
  y: 0.8
  phi: 0.0
axes:
  C1:
    start: 0.05
    stop: 0.95
    num: 19
figure: nu_vs_C1
