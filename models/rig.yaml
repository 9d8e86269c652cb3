# The rig as the experiment files run it: the paper's rig of testbed.yaml
# (Tables 1 and 2, the paper's sensors) with the high-frequency physics a
# real rig has and the paper's model omits. docs/rig_realism.md is the study
# behind these values; docs/model.md sections 11, 17 and 18 give each
# piece's justification. Every value not named here is testbed.yaml's.
#
# Loaded by drake_flexloop.model.rig_loading.load_rig(): `extends` names the file
# this one amends; its mappings merge key by key.
extends: testbed.yaml

flexibility:
  # Structural damping, 1 % of critical on every elastic mode: the middle of
  # the 0.5-2 % of bolted and bonded aluminium structures (docs/model.md
  # section 11). It keeps the 1 ms sampled loop's elastic poles inside the
  # unit circle, which the undamped paper model is not.
  damping:
    model: ratio
    ratio: 0.01

sensors:
  # The strain-gauge amplifiers' anti-alias filter: 2nd-order Butterworth at
  # 200 Hz, below the 500 Hz Nyquist frequency of the 1 kHz sampling
  # (docs/model.md section 17). It keeps the kHz link modes of a fine
  # discretisation out of the gauge fit.
  gauge_filter_cutoff: 200.0    # Hz
  gauge_filter_order: 2
  # First-order 50 Hz low-pass after differencing the strains (docs/model.md
  # section 18): without it one microstrain of gauge noise differences into
  # torque chatter near the 250 Hz quarter of the sample rate, which drives
  # the loop at N >= 4 into divergence within seconds.
  strain_rate_filter_cutoff: 50.0   # Hz
  # The same 50 Hz low-pass after differencing the 4096-count encoders
  # (docs/model.md section 18): one count in 1 ms is 1.5 rad/s of rate; the
  # filter cuts the torque chatter it causes by about four.
  encoder_rate_filter_cutoff: 50.0  # Hz
