# Sunset: a low warm sun ahead of the camera, glitter path and glowing crests.
extends: default.yaml
ocean:
  spectrum:
    wind_speed: 8.0
    wind_direction: 100.0   # waves run toward the camera, crests backlit by the sun
water:
  sss_crest: 4.0
sun:
  elevation: 4.0
  azimuth: -90.0
  temperature: 3200.0
sky:
  aerosol: 15.4        # visibility [km]: about Preetham turbidity 4
render:
  exposure: 0.5
output:
  dir: out/sunset
  name: sunset
