# Benchmark S1 (benchmarks/README.md): torque pulse on the free loop, open loop.
# Start at rest at rho = [-0.3, 0.8, 0], links undeformed; joint 1 torque
# +1.0 N m about +z for 0 <= t < 0.5 s, then 0; no gravity, no damping.
# The switch at 0.5 s is a discontinuity: the run stops there and restarts.
name: s1_torque_pulse
description: "S1: +1 N m on joint 1 for 0.5 s, free loop, 2 s"
model: ../models/testbed.yaml
plant: truth
manoeuvre: torque_pulse
torque_pulse: {joint: 1, torque: 1.0, t_on: 0.0, t_off: 0.5}
initial_pose: [-0.3, 0.8, 0.0]
modes_per_link: 2
# The experiment files' basis (docs/basis_convergence.md): at N = 2 the links'
# shape functions span x^2, x^3. Against the converged answer (the same truth
# plant, legendre, N = 10, runge_kutta5 at 1e-10; N = 4 and 6 are within
# 5e-9 rad and 1.3e-9 m of it) 2 legendre functions keep phi within 4.4e-7 rad
# (the largest, at 2 s) and x, y within 2.8e-8 m at the sample times; the
# paper's 2 clamped-free modes (the model file's basis) are 3.4e-4 rad off in
# phi at 0.5 s (1.6e-4 at 2 s) and 6.1e-5 m in x, y.
basis: legendre
duration: 2.0
# The truth plant steps itself every 5 ms (a multiple of which are the pulse's
# end, the sample times and the log period) with its L-stable implicit
# integrator at 5e-5 (docs/design.md, "The truth plant's integration"): against
# the converged answer (runge_kutta5 at 1e-10) the payload pose at the sample
# times is within 1.1e-7 m and 7e-7 rad at any N from 2 to 10, and N = 10 costs
# two to three times N = 2 (benchmarks/bench_truth_cost.py).
plant_stepper: {time_step: 0.005, accuracy: 5.0e-5}
# For the continuous truth plant (plant_stepper.time_step: 0): RK3 at 1e-4
# keeps the payload pose within 1.7e-7 m and 6.5e-7 rad of the reference at
# N = 2, but its steps shrink with the fastest elastic mode (65 s at N = 10).
integrator: {scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0]
