ocean:
  resolution: large
