# TMA spectrum in 6 m of water: shallow-water dispersion and depth-limited waves.
extends: _base.yaml
seed: 8
ocean:
  depth: 6.0
  spectrum:
    type: tma
    wind_speed: 11.0
    fetch: 40.0
