# How the P-type baseline's defaults (laws.ptype in configs/paper.yaml) were chosen: on the nominal
# plant (no noise, no model error), the paper's task (T = 20 s, 20 trials), the combination with the
# lowest e_sum at the last trial among those that never tripped. Run it:
#   ailc-hw sweep tune-ptype --out runs/tune-ptype && ailc-hw report runs/tune-ptype
config: paper
laws: [ptype]
grid:
  laws.ptype.gain: [0.25, 0.5, 1.0]           # V per motor-rad of qbar (kp = 0.5); 2.0 tripped
  laws.ptype.lead_samples: [0, 10, 30, 60, 100]
  laws.ptype.q_cutoff_hz: [2.0, 5.0, 10.0]
report:
  heatmap: [laws.ptype.gain, laws.ptype.lead_samples]
