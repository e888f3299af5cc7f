sun:
  elevation: .nan
