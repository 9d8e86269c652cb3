# A Monte Carlo of L1, the paper's line manoeuvre (diagrams/x_translation_c050.yaml), on the truth plant
# with the 1 ms sensors: 200 runs, each with its own sensor-noise seed and uniform +/-5 % errors in the
# payload's mass (and moments) and in the links' EI. The errors are the plant's: the controller keeps its
# nominal M_P. Each run also records the passivity index nu of its drawn plant at the start pose
# (zeta_s = 0.01). About 6 min on 2 cores.
name: monte_carlo_l1
description: "L1 on the truth plant: 200 runs over noise seeds, +/-5 % payload mass and link EI"
compute: simulate
sampling: random
samples: 200
seed: 2000
fixed:
  scenario: x_translation_c050
  plant: truth
  nu_zeta_s: 0.01
axes:
  seed: {choice: {start: 1, stop: 1000000, num: 1000000}}
  payload_scale: {uniform: [0.95, 1.05]}
  EI_scale: {uniform: [0.95, 1.05]}
figure: monte_carlo
