# A floating buoy that rides the waves, next to a fixed marker post.
extends: default.yaml
camera:
  position: [0.0, 3.0, 0.0]
  look_at: [0.0, 0.5, -25.0]
scene:
  objects:
    - shape: sphere
      position: [-1.5, 0.0, -22.0]
      size: [1.0, 1.0, 1.0]
      float: true
      draft: 0.3
      material: {albedo: [0.9, 0.25, 0.05], roughness: 0.35, metallic: 0.0}
    - shape: capsule
      position: [4.0, 1.0, -30.0]
      size: [0.25, 2.0, 0.25]
      material: {albedo: [0.85, 0.85, 0.8], roughness: 0.5, metallic: 0.0}
output:
  dir: out/buoy
  name: buoy
