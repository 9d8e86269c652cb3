# The paper's x-translation (Section 6, Figs. 8-11): the payload moves from
# [-0.6, 0.8, 0] to [0, 0.8, 0] in 2 s along arm 1's quintic joint paths,
# then settles until 4 s. C1 = 0.25, mu = 0.8 (the paper's values).
name: x_translation_c025
description: "x-translation, C1 = 0.25, mu = 0.8, gains of eq. (56) at Omega_c = 2.3 rad/s, zeta = 1"
model: models/testbed.yaml
plant: design
manoeuvre: line
line: {start: [-0.6, 0.8, 0.0], end: [0.0, 0.8, 0.0], duration: 2.0}
controller:
  C1: 0.25
  mu: 0.8
  Omega_c: 2.3      # rad/s
  zeta: 1.0         # the paper's 0.4 has no real solution of eq. (56); nearest feasible (MODEL.md 6)
  feedforward: paper
sensors: sampled
noise: true
seed: 1
modes_per_link: 2   # the paper's simulation model
duration: 4.0       # s
integrator: {scheme: runge_kutta3, accuracy: 1.0e-5, max_step_size: 0.01}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
