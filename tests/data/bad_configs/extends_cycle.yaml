extends: _cycle_b.yaml
seed: 2
