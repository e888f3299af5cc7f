seed: 1
ocean:
  resolution: 64
name: "ÿþ"
