animation:
  frames: 0
