name: closed_loop_study
description: closed-loop verdict at mu = 0.8 and the largest stable mu per plant,
  damping, sampling and estimator
compute: closed_loop
fixed:
  modes_per_link: 10
  mu: 0.8
  C1: 0.5
axes:
  plant:
  - design
  - truth
  zeta_s:
  - 0.0
  - 0.01
  sampled:
  - false
  - true
  estimator:
  - gauges
  - exact
figure: closed_loop_study
