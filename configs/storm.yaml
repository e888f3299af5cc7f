# A gale: high wind over a long fetch, steep choppy seas and whitecaps, overcast light.
extends: default.yaml
seed: 11
ocean:
  patch_size: 900.0
  choppiness: 1.6
  spectrum:
    type: jonswap
    wind_speed: 24.0
    fetch: 600.0
    spreading: donelan_banner
  foam:
    threshold: 0.7
    coverage: 1.2
camera:
  position: [0.0, 14.0, 0.0]
  look_at: [0.0, 6.0, -120.0]
sun:
  elevation: 32.0
  azimuth: -60.0
  intensity: 0.6
sky:
  aerosol: 12.0        # visibility [km]: turbidity 5 (was fog_density: 8.0e-5)
output:
  dir: out/storm
  name: storm
