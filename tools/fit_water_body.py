"""Fit `optics.TRANSPORT_A` / `TRANSPORT_B`: the water body of the RGB-equivalent medium's
own phase functions (molecular 1 + 0.835 cos^2, Henyey-Greenstein particles) against
Gordon et al.'s (1988) rrs with the path-length factor.

For the RGB media of Chl 0-3 mg/m^3 (green and blue; clear water's green, a single-
scattering body of 2e-4 /sr, is left out) and refracted sun cosines 1, 0.9, 0.8, 0.7, the
independent Monte Carlo of tests/test_water_optics.py (`_mc_upwelling`) gives L_u(0-) /
E_d(0-) over the refracted views 0.7-0.85 and 0.85-1; their mean over Gordon's rrs times
(mu_s + 1) / (mu_s + mu_v) is fitted as (A0 + A1 s) (1 + (B0 + B1 (1 - s)) (1 - mu_s)), s
the molecular share of b_b, by least squares (A at mu_s = 1, then B). The Monte Carlo
is tallied over all azimuths: the body's azimuth structure (`optics.body_azimuth_amplitudes`,
single scattering's departure from its azimuthal mean) averages to zero there and does
not enter the fit.

    .venv/bin/python tools/fit_water_body.py [photons]    # 300000: about 3 min on 2 cores

The media are made with the current constants (the scale k moves b and b_b together, so
s and g stay, and the ratio to Gordon hardly depends on u): rerun after changing them
until they settle (the second pass moved the gain by < 2 %, within the MC's noise).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_water_optics import _mc_upwelling  # noqa: E402

from oceanwarp.render import optics  # noqa: E402
from oceanwarp.schema import Water  # noqa: E402

CHL = (0.0, 0.05, 0.3, 1.0, 3.0)
MU_SUN = (1.0, 0.9, 0.8, 0.7)
BINS = np.array([0.7, 0.85, 1.0])


def main(photons: int = 300_000) -> None:
    mu_v = 0.5 * (BINS[1:] + BINS[:-1])
    zenith, slope = [], []
    for chl in CHL:
        m = optics.water_medium(Water(chlorophyll=chl))
        share = m.molecular_backscatter_share
        a, b, bb = (np.asarray(x) for x in (m.absorption, m.scattering, m.backscattering))
        u = bb / (a + bb)
        for c in (1, 2):
            if chl == 0.0 and c == 1:
                continue
            gordon = float(optics.gordon_body_rrs(u[c]))
            ratio = {}
            for mu in MU_SUN:
                mc = _mc_upwelling(a[c], b[c], m.molecular_fraction[c], m.particle_g[c], mu,
                                   BINS, photons, seed=int(1000 * mu) + c)
                ratio[mu] = float(np.mean(mc / (gordon * (mu + 1.0) / (mu + mu_v))))
            print(f"Chl {chl:5} {'GB'[c - 1]} s={share[c]:.2f}: " + " ".join(
                f"mu {mu}: {r:.3f}" for mu, r in ratio.items()), flush=True)
            zenith.append((share[c], ratio[1.0]))
            slope += [(share[c], 1.0 - mu, r / ratio[1.0] - 1.0) for mu, r in ratio.items()
                      if mu < 1.0]
    s, a_z = np.array(zenith).T
    a1, a0 = np.polyfit(s, a_z, 1)
    s, x, y = np.array(slope).T
    (b0, b1), *_ = np.linalg.lstsq(np.stack([x, x * (1.0 - s)], 1), y, rcond=None)
    print(f"TRANSPORT_A = ({a0:.4f}, {a1:.4f})\nTRANSPORT_B = ({b0:.4f}, {b1:.4f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 300_000)
