# Shared base of the regression cases (files starting with _ are not cases).
# Small and fast: 256 x 144, 8 frames, a coarse FFT grid and two cascades. Every case
# pins its seed; frames are at fixed times start + i / fps, so renders are repeatable.
seed: 11
ocean:
  resolution: 64
  patch_size: 200.0
  cascades: 2
  cascade_ratio: 7.3
  spectrum:
    type: jonswap
    wind_speed: 9.0
    wind_direction: -70.0
camera:
  position: [0.0, 5.0, 0.0]
  look_at: [0.0, 2.0, -100.0]
  fov: 50.0
sun:
  elevation: 22.0
  azimuth: -80.0
render:
  width: 256
  height: 144
  samples: 1
  tonemap: aces
  max_steps: 96
animation:
  fps: 24.0
  start: 0.0
  frames: 8
output:
  dir: out/ci
  exr: false
