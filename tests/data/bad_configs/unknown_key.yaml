ocean:
  spectum:
    type: jonswap
