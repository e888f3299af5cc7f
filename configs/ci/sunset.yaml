# Low sun straight ahead: a warm glitter path and subsurface light through the crests.
extends: _base.yaml
seed: 17
ocean:
  resolution: 128
sun:
  elevation: 4.0
  azimuth: -90.0
  temperature: 3200.0
water:
  sss_crest: 4.0
  sss_height_scale: 0.5
sky:
  aerosol: 15.4        # visibility [km]: about Preetham turbidity 4
camera:
  position: [0.0, 4.0, 0.0]
  look_at: [0.0, 3.0, -100.0]
