# The paper's x-translation (Section 6, Figs. 8-11): the payload moves from
# [-0.6, 0.8, 0] to [0, 0.8, 0] in 2 s along arm 1's quintic joint paths,
# then settles until 4 s. C1 = 0.25, mu = 0.8 (the paper's values).
name: x_translation_c025
description: "x-translation, C1 = 0.25, mu = 0.8, gains of eq. (56) at Omega_c = 2.3 rad/s, zeta = 1"
# The paper's rig with the high-frequency physics of a real one: 1 % structural
# damping, the gauge amplifiers' 200 Hz filter and 50 Hz low-passes on the
# differenced rates (models/rig.yaml; README "Model defaults"). For the
# paper's model as published: --model testbed.yaml.
model: ../models/rig.yaml
plant: design
manoeuvre: line
line: {start: [-0.6, 0.8, 0.0], end: [0.0, 0.8, 0.0], duration: 2.0}
controller:
  C1: 0.25
  mu: 0.8
  Omega_c: 2.3      # rad/s
  zeta: 1.0         # the paper's 0.4 has no real solution of eq. (56); nearest feasible (docs/model.md section 6)
  feedforward: paper
sensors: sampled
noise: true
seed: 1
modes_per_link: 2   # the paper's simulation model has 2 shape functions per link
# The links' shape functions span x^2, x^3 (docs/basis_convergence.md): the
# first six closed-loop frequencies are then within 0.05 % of converged, and
# the strain-gauge fit v = q1 x^2 + q2 x^3 (Section 6) reads the links'
# deflection exactly. With the paper's 2 clamped-free modes the fit misreads
# mode 2's tip slope, and at mu = 0.8 that measurement spillover destabilises
# modes 5-6 (about 28 Hz); see docs/design.md.
basis: legendre
duration: 4.0       # s
# One RK3 step per 1 ms sensor sample: the held torque is constant over each
# step, and omega_max h = 0.64 for the fastest mode at 2 modes per link, well
# inside RK3's stability limit sqrt(3). Encoder quantisation makes runs differ
# at the 1 mm level whatever the tolerance (benchmarks/bench_l1_line.py).
integrator: {scheme: runge_kutta3, accuracy: 1.0e-3, max_step_size: 1.0e-3, use_error_control: false}
# With plant: truth (and the sampled sensors) the truth plant steps itself at
# the 1 ms sample period with its L-stable implicit integrator (docs/design.md,
# "The truth plant's integration"), so any modes_per_link from 2 to 10 runs as
# it is. At 1e-2 a sample period is one substep at any N. On L1 the
# deterministic loop (noise off, 2^40-count encoders, N = 10) stays within
# 2.3e-5 m of the same plant at 1e-5, a hundred times below the quantised
# loop's run-to-run spread (2 mm between two seeds at N = 10; docs/design.md,
# "Sampled runs are reproducible only bit for bit"); with noise, 1e-2, 1e-3
# and 1e-4 give tracking errors that differ less than two seeds' do, and
# 1e-3 costs 1.5x, 1e-4 3.5x the time.
plant_stepper: {time_step: 1.0e-3, accuracy: 1.0e-2}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
