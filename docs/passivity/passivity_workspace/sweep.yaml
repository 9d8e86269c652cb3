name: passivity_workspace
description: passivity index of the truth plant over the payload's x-y workspace,
  mu = 0.8, N = 10
compute: passivity
fixed:
  modes_per_link: 10
  mu: 0.8
  C1: 0.5
  zeta_s: 0.01
  phi: 0.0
axes:
  x:
    start: -0.6
    stop: 0.0
    num: 13
  y:
    start: 0.5
    stop: 0.9
    num: 9
figure: nu_workspace
