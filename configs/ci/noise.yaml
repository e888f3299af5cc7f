# The procedural noise wave model instead of the FFT.
extends: _base.yaml
ocean:
  model: noise
  noise:
    octaves: 5
    amplitude: 0.6
    wavelength: 30.0
