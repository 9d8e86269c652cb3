# The joint-space PD law of joint_pd.py (beside this file) on the paper's
# x-translation L1: design plant, ideal sensors, 4 s. The law runs inside the
# compiled closed loop, at the paper's own law's speed.
name: own_law_joint_pd
description: "L1 under six joint PD loops (K_p = 300 N m/rad, K_d = 8 N m s/rad), design plant, ideal sensors"
model: ../../models/rig.yaml
plant: design
manoeuvre: line
line: {start: [-0.6, 0.8, 0.0], end: [0.0, 0.8, 0.0], duration: 2.0}
controller:
  C1: 0.5           # the estimator's load share of eq. (9) (logged rho_mu)
  mu: 0.8
  law: "joint_pd:joint_pd"
  params: {kp: 300.0, kd: 8.0}
sensors: ideal
noise: false
seed: 1
modes_per_link: 2
basis: legendre
duration: 4.0
integrator: {scheme: runge_kutta3, accuracy: 1.0e-3, max_step_size: 1.0e-3, use_error_control: false}
log_period: 0.005
sample_times: [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
