# Hazy afternoon: high turbidity and dense aerial perspective, sun behind the camera,
# a higher camera looking down on the swell.
extends: _base.yaml
seed: 23
ocean:
  resolution: 128
sky:
  aerosol: 2.0         # visibility [km] = 3.912 / 0.002 (was fog_density: 0.002)
sun:
  elevation: 40.0
  azimuth: 90.0
camera:
  position: [0.0, 20.0, 0.0]
  look_at: [0.0, 0.0, -120.0]
