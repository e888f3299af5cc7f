seed: 1
camra:
  fov: 40
