# 4 samples per pixel with a Gaussian reconstruction filter.
extends: _base.yaml
seed: 9
render:
  samples: 4
  filter: gaussian
  filter_width: 0.6
