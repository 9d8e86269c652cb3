# The law integral_pd of mylaws.py (beside this file) on L1, for `drake-flexloop compile`
# (make setup): it compiles the loop for the law once, so that the tests of
# tests/experiments/test_own_law.py find it in numba's cache.
name: test_law_integral_pd
description: "L1 under the test law integral_pd"
model: ../../../models/rig.yaml
plant: design
manoeuvre: line
line: {start: [-0.6, 0.8, 0.0], end: [0.0, 0.8, 0.0], duration: 2.0}
controller:
  C1: 0.5           # the estimator's load share of eq. (9) (logged rho_mu)
  mu: 0.8
  law: "mylaws:integral_pd"
  params: {}
sensors: sampled
noise: false
seed: 1
modes_per_link: 2
basis: legendre
duration: 4.0
integrator: {scheme: runge_kutta3, accuracy: 1.0e-3, max_step_size: 1.0e-3, use_error_control: false}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
