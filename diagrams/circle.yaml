# The paper's circle (Section 6, Fig. 12): centre (-0.3, 0.75), radius 0.15 m,
# phi = 0; an acceleration half-circle, three circles at 2 pi / T, and a
# deceleration half-circle: 5 T in all. T is not given in the paper (a choice).
name: circle
description: "circle, C1 = 0.5, mu = 0.92, T = 2 s"
model: models/testbed.yaml
plant: design
manoeuvre: circle
circle: {center: [-0.3, 0.75], radius: 0.15, period: 2.0}
controller:
  C1: 0.5
  mu: 0.92
  Omega_c: 2.3      # rad/s
  zeta: 1.0         # nearest feasible value of eq. (56) (MODEL.md 6)
  feedforward: paper
sensors: sampled
noise: true
seed: 1
modes_per_link: 2
duration: 12.0      # s: 5 T = 10 s of manoeuvre, then 2 s of settling
integrator: {scheme: runge_kutta3, accuracy: 1.0e-5, max_step_size: 0.01}
log_period: 0.005
sample_times: [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
