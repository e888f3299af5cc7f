# Tessendorf's Phillips spectrum with a small-wave cut-off.
extends: _base.yaml
seed: 3
ocean:
  spectrum:
    type: phillips
    wind_speed: 12.0
    phillips_amplitude: 0.0008
    small_wave_cutoff: 0.05
    spreading: cos2
