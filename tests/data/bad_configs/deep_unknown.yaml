scene:
  objects:
    - shape: sphere
      radius: 2
