# How the D-type baseline's defaults (laws.dtype in configs/paper.yaml) were chosen: as
# tune-ptype.yaml, over the D-type gain (V per motor-rad/s of qbar').
#   ailc-hw sweep tune-dtype --out runs/tune-dtype && ailc-hw report runs/tune-dtype
config: paper
laws: [dtype]
grid:
  laws.dtype.gain: [0.3, 1.0, 3.0, 10.0]      # below 0.3 it barely learns in 20 trials
  laws.dtype.lead_samples: [0, 10, 30]
  laws.dtype.q_cutoff_hz: [2.0, 5.0, 10.0]
report:
  heatmap: [laws.dtype.gain, laws.dtype.lead_samples]
