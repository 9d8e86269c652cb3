# The two-arm flexible closed-loop rig of Damaren, IJRR 19(3), 2000.
#
# Every number of the project's docs/model.md sections 2-6, in SI units. The
# paper's tables use grams: Table 1 gives first moments c in g m and second
# moments J in g m^2, both about the segment's inboard end along its axis;
# Table 2 gives the motor rotor inertias in g m^2. Entries marked "choice"
# are not fixed by the paper; docs/model.md says why each was made.
# Loaded and validated by drake_flexloop.model.rig_loading.load_rig().

base:
  length: 0.600                 # m (Table 1: base B0 0.600 m)
  # choice (docs/model.md section 2): joint 1 at the origin, joint 6 at
  # joint1_position - (length, 0) = (-0.600, 0), so the paper's payload
  # positions x in [-0.6, 0] are symmetric about x = -0.3.
  joint1_position: [0.0, 0.0]   # m, choice

elbows:                         # choice (docs/model.md section 2): "outward" or "inward"
  arm1: outward                 # choice: joint 2 on the x > 0 side of line joint1-joint3
  arm2: outward                 # choice: joint 5 on the x < -0.6 side of line joint6-joint4

# Each flexible body = rigid rotor (inboard) + uniform Euler-Bernoulli link +
# rigid stator (outboard). Links carry only length, mass and EI: the
# bracketed link c, J of Table 1 are not used (docs/model.md section 3; those of B4, B5
# are physically impossible).
bodies:
  B1:                           # body length 0.505 m
    rotor:
      length: 0.037             # m      (Table 1: 0.037 m)
      mass: 2.657               # kg     (Table 1: 2.657 kg)
      first_moment: 1.84e-3     # kg m   (Table 1: 1.84 g m)
      second_moment: 0.232e-3   # kg m^2 (Table 1: 0.232 g m^2)
    link:
      length: 0.406             # m      (Table 1: 0.406 m)
      mass: 0.196               # kg     (Table 1: 0.196 kg)
      EI: 39.3                  # N m^2  (Table 1: 39.3 N m^2)
    stator:
      length: 0.062             # m      (Table 1: 0.062 m)
      mass: 1.924               # kg     (Table 1: 1.924 kg)
      first_moment: 0.112       # kg m   (Table 1: 112. g m)
      second_moment: 8.43e-3    # kg m^2 (Table 1: 8.43 g m^2)
  B2:                           # body length 0.509 m
    rotor:
      length: 0.082             # m      (Table 1: 0.082 m)
      mass: 1.802               # kg     (Table 1: 1.802 kg)
      first_moment: 15.8e-3     # kg m   (Table 1: 15.8 g m)
      second_moment: 2.19e-3    # kg m^2 (Table 1: 2.19 g m^2)
    link:
      length: 0.360             # m      (Table 1: 0.360 m)
      mass: 0.177               # kg     (Table 1: 0.177 kg)
      EI: 39.3                  # N m^2  (Table 1: 39.3 N m^2)
    stator:
      length: 0.067             # m      (Table 1: 0.067 m)
      mass: 0.934               # kg     (Table 1: 0.934 kg)
      first_moment: 54.6e-3     # kg m   (Table 1: 54.6 g m)
      second_moment: 4.15e-3    # kg m^2 (Table 1: 4.15 g m^2)
  B4:                           # body length 0.506 m
    rotor:
      length: 0.067             # m      (Table 1: 0.067 m)
      mass: 0.934               # kg     (Table 1: 0.934 kg)
      first_moment: 7.99e-3     # kg m   (Table 1: 7.99 g m)
      second_moment: 1.02e-3    # kg m^2 (Table 1: 1.02 g m^2)
    link:
      length: 0.327             # m      (Table 1: 0.327 m)
      mass: 0.188               # kg     (Table 1: 0.188 kg)
      EI: 39.3                  # N m^2  (Table 1: 39.3 N m^2)
    stator:
      length: 0.112             # m      (Table 1: 0.112 m)
      mass: 2.100               # kg     (Table 1: 2.100 kg)
      first_moment: 0.206       # kg m   (Table 1: 206. g m)
      second_moment: 24.3e-3    # kg m^2 (Table 1: 24.3 g m^2)
  B5:                           # body length 0.504 m
    rotor:
      length: 0.077             # m      (Table 1: 0.077 m)
      mass: 2.234               # kg     (Table 1: 2.234 kg)
      first_moment: 10.2e-3     # kg m   (Table 1: 10.2 g m)
      second_moment: 3.26e-3    # kg m^2 (Table 1: 3.26 g m^2)
    link:
      length: 0.390             # m      (Table 1: 0.390 m)
      mass: 0.157               # kg     (Table 1: 0.157 kg)
      EI: 39.3                  # N m^2  (Table 1: 39.3 N m^2)
    stator:
      length: 0.037             # m      (Table 1: 0.037 m)
      mass: 2.532               # kg     (Table 1: 2.532 kg)
      first_moment: 92.5e-3     # kg m   (Table 1: 92.5 g m)
      second_moment: 131.3e-3   # kg m^2 (Table 1: 131.3 g m^2; may contain joint 6's motor, see options)

# B3, rigid. Moments about joint 3 along the payload axis (joint 3 to 4):
# mass centre 0.2971 m from joint 3, centroidal inertia 0.5646 kg m^2.
payload:
  length: 0.598                 # m      (Table 1: 0.598 m)
  mass: 15.71                   # kg     (Table 1: 15.71 kg)
  first_moment: 4.667           # kg m   (Table 1: 4667 g m)
  second_moment: 1.951          # kg m^2 (Table 1: 1951 g m^2)

motors:
  # kg m^2, joints 1..6 (Table 2: 127.8, 150.4, 16.05, 16.05, 306.9, 127.8
  # g m^2), reflected through the gearheads; they act on the RELATIVE joint
  # rates: T_motor = 1/2 sum_n I_m,n thetadot_n^2.
  rotor_inertia: [0.1278, 0.1504, 0.01605, 0.01605, 0.3069, 0.1278]

options:
  # choice (docs/model.md section 3): false = use Tables 1 and 2 as printed (reproduces
  # Table 3); true = the B5 stator's J already holds joint 6's motor inertia.
  count_joint6_motor_in_b5_stator: false

flexibility:
  basis: clamped_free           # assumed-mode basis (docs/model.md section 4: exact clamped-free modes, the paper's)
  modes_per_link: 2             # simulation default (the paper's)
  analysis_modes_per_link: 10   # eigenproblem (22) default (the paper's)
  modal_damping_ratio: 0.0      # dimensionless; the constant-ratio case of `damping` (kept for older files); 0 = off
  # Structural damping D_ee on qdot_e (docs/model.md section 11). choice: none, as in
  # the paper (it omits damping); an engineering estimate for the rig's links when
  # on: 0.5-2 % per mode (e.g. model: ratio, ratio: 0.01). Set only the chosen model's fields.
  damping:
    model: none                 # none | ratio | rayleigh | per_mode
    ratio: 0.0                  # dimensionless, model ratio: every mode of (K_ee, Mhat_ee) at the reference pose
    rayleigh_alpha: 0.0         # 1/s, model rayleigh: D_ee = alpha Mhat_ee + beta K_ee
    rayleigh_beta: 0.0          # s, model rayleigh; mode ratio (alpha/omega + beta omega)/2
    ratios: []                  # dimensionless, model per_mode: lowest mode first; later modes take the last

# Section 6 of the paper. Encoders on all 6 joints; three strain gauges on
# each of links 4 and 5 (x measured from the link root, the rotor/link joint).
sensors:
  encoder_counts_per_rev: 4096  # counts per joint revolution; choice (not given in the paper)
  gauge_positions_link4: [0.0654, 0.1635, 0.2616]   # m; choice: 0.2, 0.5, 0.8 of the 0.327 m link
  gauge_positions_link5: [0.0780, 0.1950, 0.3120]   # m; choice: 0.2, 0.5, 0.8 of the 0.390 m link
  # m; choice (not given in the paper): surface strain = this * v'', half
  # the 6 mm thickness of the aluminium links (docs/model.md section 3).
  gauge_distance_from_neutral_axis: 3.0e-3
  strain_noise_std: 1.0e-6      # strain (dimensionless); choice: about 1 microstrain, a typical bridge
  sample_period: 1.0e-3         # s (1 kHz sampling)
  # Signal conditioning (docs/model.md sections 17-18); null = off, today's
  # ideal chain. Estimates when on: 200 Hz, 2nd order; 16 bits over +-2000e-6.
  gauge_filter_cutoff: null     # Hz, strain amplifier low-pass (anti-alias); null = none
  gauge_filter_order: 2         # 1 or 2 (used only with a cutoff)
  gauge_filter_damping: 0.7071067811865476   # dimensionless, order 2 (Butterworth)
  adc_bits: null                # bits of the strain ADC; null = no ADC quantisation (set with adc_range)
  adc_range: null               # strain (dimensionless), full scale +-adc_range
  encoder_rate_filter_cutoff: null   # Hz, first-order low-pass after differencing; null = none
  strain_rate_filter_cutoff: null  # Hz, first-order low-pass after differencing the strains; null = plain differencing (docs/model.md section 18)

# The motors' torque loop and the joints' friction (docs/model.md sections 15-16).
# Defaults off: the paper's ideal torque source and frictionless joints.
actuators:
  torque_loop_bandwidth: null   # Hz, PI current loop as a first-order lag, T = 1/(2 pi f); null = ideal (estimate when on: 1000)
  torque_limit: null            # N m per joint 1..6, saturation of the command; null = none
  viscous_friction: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # N m s/rad per joint
  coulomb_friction: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # N m per joint
  coulomb_velocity_scale: 0.01  # rad/s, Coulomb torque F_c tanh(thetadot / scale)

# The controller of eq. (54) with gains of eq. (56) (docs/model.md section 6). Its payload
# model M_P is separate from the plant's payload above.
controller:
  M_P: [15.7, 15.7, 0.537]      # kg, kg, kg m^2 (the paper's diag{15.7, 15.7, 0.537})
  Omega_c: 2.3                  # rad/s (the paper's)
  zeta_paper: 0.4               # the paper's value: infeasible in eq. (56), see docs/model.md section 6
  zeta: 1.0                     # choice: the nearest feasible value (Lambda = Omega_c, K_d = Omega_c M_P)
  mu_line: 0.8                  # dimensionless, line manoeuvre (the paper's)
  mu_circle: 0.92               # dimensionless, circle manoeuvre (the paper's)
  C1: 0.5                       # load-sharing, C2 = 1 - C1 (the paper runs 0.25, 0.5, 0.75)

reference_pose: [-0.3, 0.8, 0.0]   # m, m, rad: payload [x, y, phi] (Table 3, Fig. 4)

# docs/model.md section 7. Poses are payload [x, y, phi] in m, m, rad.
trajectories:
  line:
    start: [-0.6, 0.8, 0.0]     # m, m, rad (the paper's)
    end: [0.0, 0.8, 0.0]        # m, m, rad (the paper's)
    duration: 2.0               # s (the paper's)
  circle:
    center: [-0.3, 0.75]        # m (the paper's)
    radius: 0.15                # m (the paper's)
    period: 2.0                 # s, T; choice (not given in the paper)
