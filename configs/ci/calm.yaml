# A near-glassy sea in a light breeze; the camera pans slowly (camera keys).
extends: _base.yaml
seed: 21
ocean:
  choppiness: 0.5
  spectrum:
    wind_speed: 3.0
    fetch: 20.0
camera:
  keys:
    - time: 0.0
      look_at: [-10.0, 2.0, -100.0]
    - time: 0.3
      look_at: [10.0, 2.0, -100.0]
