extends: does_not_exist.yaml
seed: 2
