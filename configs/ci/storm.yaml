# A gale: steep choppy waves, whitecaps from the Jacobian, hazy sky.
extends: _base.yaml
seed: 13
ocean:
  resolution: 128
  choppiness: 1.6
  spectrum:
    wind_speed: 20.0
  foam:
    threshold: 0.5
    coverage: 1.5
sky:
  aerosol: 9.4        # visibility [km]: about Preetham turbidity 6
sun:
  elevation: 35.0
camera:
  position: [0.0, 8.0, 0.0]
  look_at: [0.0, 3.0, -100.0]
regress:
  # Breaking foam is numerically chaotic: compiled with FMA contraction (a last-bit
  # difference), 3 % of its pixels move by more than abs_fail (other cases <= 0.75 %),
  # 0.09 % fall below the SSIM floor (others 0) and one pixel moves by 0.21. Limits at
  # about twice that noise; the small real changes still fail (bench_regress --calibrate).
  ssim_mean: 0.995
  ssim_bad_fraction: 0.005
  abs_fail_fraction: 0.06
  abs_hard: 0.6
