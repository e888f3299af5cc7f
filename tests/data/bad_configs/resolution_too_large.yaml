ocean:
  resolution: 8192
