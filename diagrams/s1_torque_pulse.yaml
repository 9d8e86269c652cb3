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
duration: 2.0
# RK3 at 1e-4 keeps the payload pose within 1e-7 m of a 1e-12 RK5 reference
# (S1 benchmark, 2 modes per link); the benchmark reports the check.
integrator: {scheme: runge_kutta3, accuracy: 1.0e-4, max_step_size: 0.01}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0]
