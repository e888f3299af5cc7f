ocean:
  depth: [10]
