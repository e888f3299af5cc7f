# Clear shallow water over a 4 m floor: custom absorption and scatter colour, a finer
# grid (128) with three cascades and the capillary term, high sun.
extends: _base.yaml
seed: 19
ocean:
  resolution: 128
  cascades: 3
  depth: 4.0
  capillary: true
  spectrum:
    type: tma
    wind_speed: 6.0
    fetch: 15.0
water:
  absorption: [0.45, 0.07, 0.04]
  scatter_color: [0.02, 0.12, 0.11]
sun:
  elevation: 55.0
  azimuth: -60.0
camera:
  position: [0.0, 3.0, 0.0]
  look_at: [0.0, 0.0, -40.0]
