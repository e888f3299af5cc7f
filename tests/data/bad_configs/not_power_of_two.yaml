# a storm
ocean:
  resolution: 300
