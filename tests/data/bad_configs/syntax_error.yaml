ocean:
  resolution: 256
   choppiness: 1
