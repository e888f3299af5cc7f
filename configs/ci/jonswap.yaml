# The default look: a JONSWAP sea under a mid-morning sun, ACES tonemap.
extends: _base.yaml
