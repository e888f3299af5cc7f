# A fully developed Pierson-Moskowitz sea with a crossing swell.
extends: _base.yaml
seed: 5
ocean:
  spectrum:
    type: pierson_moskowitz
    wind_speed: 8.0
    spreading: mitsuyasu
    spread: 12.0
    swell:
      enabled: true
      height: 0.8
      period: 10.0
      direction: 20.0
