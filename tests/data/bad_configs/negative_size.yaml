ocean:
  patch_size: -50
