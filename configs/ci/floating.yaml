# Objects riding the waves: a buoy and a crate float, a post stands fixed; shadows on.
extends: _base.yaml
seed: 4
scene:
  objects:
    - shape: sphere
      position: [-4.0, 0.0, -25.0]
      size: [1.2, 1.2, 1.2]
      draft: 0.4
      float: true
      material: {albedo: [0.85, 0.25, 0.05], roughness: 0.35}
    - shape: box
      position: [5.0, 0.0, -35.0]
      size: [1.5, 0.6, 1.0]
      rotation: [0.0, 30.0, 0.0]
      draft: 0.2
      float: true
      material: {albedo: [0.55, 0.4, 0.25], roughness: 0.7}
    - shape: capsule
      position: [1.0, 1.0, -45.0]
      size: [0.3, 2.0, 0.3]
      material: {albedo: [0.9, 0.9, 0.9], roughness: 0.2, metallic: 1.0}
