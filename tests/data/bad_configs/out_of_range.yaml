ocean:
  choppiness: 7.5
