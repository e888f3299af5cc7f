render:
  width: 64
  exr_compression: dwa
