# 10,000 passivity points at N = 2: ten values of mu over a 40 x 25 grid of payload positions (phi = 0),
# G(s) from the modes (eq. 29, the linearisation's own G(s) to 1e-12 at a tenth of the cost), each index
# confirmed by the Hamiltonian test (the KYP LMI would double a point's cost). About 3 min on
# 2 cores (make bench).
name: passivity_10k
description: passivity index of the truth plant at N = 2 over mu and the payload's x-y workspace, 10,000 points
compute: passivity
fixed:
  modes_per_link: 2
  C1: 0.5
  zeta_s: 0.01
  phi: 0.0
  confirm: hamiltonian
  method: modal
axes:
  mu: {start: 0.0, stop: 0.9, num: 10}
  x: {start: -0.6, stop: 0.0, num: 40}
  y: {start: 0.5, stop: 0.9, num: 25}
figure: nu_workspace
