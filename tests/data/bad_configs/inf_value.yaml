render:
  exposure: .inf
