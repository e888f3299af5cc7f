# AgX display transform with a little exposure lift.
extends: _base.yaml
render:
  tonemap: agx
  exposure: 0.5
