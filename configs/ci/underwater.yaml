# A metre below the surface looking up: Snell's window, total internal reflection
# outside it, extinction along the view ray.
extends: _base.yaml
seed: 6
camera:
  position: [0.0, -1.0, 0.0]
  look_at: [0.0, 8.0, -10.0]
  fov: 60.0
