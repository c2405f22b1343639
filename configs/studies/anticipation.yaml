# Where anticipation helps: the paper's law over its forward window tau_f, under measurement noise
# and a mismatch of the link masses, beside the textbook baselines (PD alone, P-type and D-type ILC,
# gains tuned on the nominal plant by tune-ptype.yaml / tune-dtype.yaml). Every point is the paper's
# task (T = 20 s, 20 trials, configs/paper.yaml) with one set. Run and report it:
#   ailc-hw sweep anticipation --out runs/anticipation && ailc-hw report runs/anticipation
# (72 points; `--ray ADDRESS` spreads them over a Ray cluster)
config: paper
laws: [paper, ptype, dtype, pd]
seeds: 1                                  # the noise is the only random input; see the README
grid:
  tau_f: [0, 0.25, 0.5, 1.0, 2.0]         # forward window of (4) [s] (the paper's law only)
  plant.noise_std_rad: [0.0, 1.0e-5, 1.0e-4]   # measurement noise on q [rad]
  plant.model_error.mass: [0.8, 1.0, 1.2]      # plant link masses / nominal
report:
  at: {plant.noise_std_rad: 0.0, plant.model_error.mass: 1.0}
  heatmap: [plant.noise_std_rad, plant.model_error.mass]
  k: -1
  fraction: 0.5
