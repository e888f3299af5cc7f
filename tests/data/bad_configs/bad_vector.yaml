camera:
  position: [0, 5]
