render:
  png_bits: 12
