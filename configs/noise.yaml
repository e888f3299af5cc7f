# The project seed's first wave source: drifting Perlin layers, some shaped by a sine.
extends: default.yaml
ocean:
  model: noise
  patch_size: 200.0
  cascades: 1
  noise: {octaves: 5, amplitude: 0.8, wavelength: 40.0, speed: 1.5, sine_layers: 2}
output:
  dir: out/noise
  name: noise
