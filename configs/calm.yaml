# A calm, glassy sea: light air, short fetch, the sky mirrored in long gentle swell.
extends: default.yaml
ocean:
  choppiness: 0.6
  spectrum:
    type: jonswap
    wind_speed: 3.0
    fetch: 20.0
    swell: {enabled: true, height: 0.6, period: 11.0, direction: -60.0, spread: 40.0}
water:
  roughness: 0.04
sun:
  elevation: 35.0
output:
  dir: out/calm
  name: calm
