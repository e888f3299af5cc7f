# Shallow coastal water: TMA spectrum over 6 m depth; slower, shorter waves.
extends: default.yaml
ocean:
  depth: 6.0
  patch_size: 200.0
  spectrum:
    type: tma
    wind_speed: 12.0
    fetch: 40.0
water:
  absorption: [0.45, 0.09, 0.06]   # turbid coastal water [1/m]
  scatter_color: [0.03, 0.12, 0.09]
  seabed_albedo: [0.35, 0.32, 0.25]   # wet sand, seen through the shallows
output:
  dir: out/shallow
  name: shallow
