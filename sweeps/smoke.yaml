# The smoke sweep: 24 passivity points at N = 2 (mu against the payload's x), under a minute on 2 cores.
# The tests run it on an embedded cluster and on a scheduler with two workers.
name: smoke
description: passivity index of the mu-tip output at N = 2, zeta_s = 0.01, over mu and the payload's x
compute: passivity
fixed:
  modes_per_link: 2
  zeta_s: 0.01
  C1: 0.5
  y: 0.75
  phi: 0.0
axes:
  mu: {start: 0.5, stop: 1.0, num: 6}
  x: [-0.4, -0.3, -0.2, -0.1]
