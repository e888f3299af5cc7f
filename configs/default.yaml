# Sunny open ocean: a 10 m/s breeze over a long fetch, seen from a boat deck.
# Every key is optional; `oceanwarp config configs/default.yaml` prints all of them.
seed: 7
ocean:
  resolution: 256          # FFT grid per cascade [samples]
  patch_size: 400.0        # largest patch [m]
  cascades: 3
  depth: .inf              # deep water [m]
  choppiness: 1.0
  spectrum:
    type: jonswap
    wind_speed: 10.0       # [m/s] at 10 m
    wind_direction: -70.0  # [deg] from +X toward +Z: mostly away from the camera
    fetch: 300.0           # [km]
    spreading: hasselmann
camera:
  position: [0.0, 6.0, 0.0]     # [m], Y up
  look_at: [0.0, 2.5, -100.0]   # [m]
  fov: 50.0                     # [deg], vertical
sun:
  elevation: 25.0          # [deg]
  azimuth: -80.0           # [deg]: ahead and a little to the right
render:
  width: 1280
  height: 720
  samples: 1
  tonemap: aces
animation:
  fps: 24.0
  start: 0.0
  frames: 1
output:
  dir: out/default
  name: default
