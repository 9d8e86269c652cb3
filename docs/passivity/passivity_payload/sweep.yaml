name: passivity_payload
description: passivity index of the truth plant against the payload scale eps_P (Lemma
  3), mu = 0.8, N = 10
compute: passivity
fixed:
  modes_per_link: 10
  mu: 0.8
  C1: 0.5
  zeta_s: 0.01
  x: -0.3
  y: 0.8
  phi: 0.0
axes:
  payload_scale:
    start: 0.1
    stop: 10000.0
    num: 16
    spacing: log
figure: nu_vs_payload
