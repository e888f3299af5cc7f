# No tonemap: plain sRGB encoding of clipped linear light, darker exposure.
extends: _base.yaml
render:
  tonemap: none
  exposure: -1.0
