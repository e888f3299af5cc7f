"""The fast path's water body against the reference integrator (#14).

The fast path renders the optically deep body in closed form (`renderer._body`: Gordon
et al.'s 1988 rrs with Lee et al.'s 2002 returning light, the path-length factor toward
the view, E_d(0-) through the flat sea's Fresnel, and single scattering's azimuth
structure of both phase functions, `optics.body_azimuth_amplitudes`); the reference integrator
(`render/reference.py`) transports light through the very same `optics.WaterMedium`
(absorption, equivalent scattering, molecular + Henyey-Greenstein phase functions) by
unbiased Monte Carlo. Both read one medium, so for the same sea, sky and sun the body
must agree; #14 asks for 10 % per region.

What is compared: the fast path's ``transmission`` pass ((1 - F) x the body) against
the reference's beauty minus the beauty of the same seed over a purely absorbing water
(what the interface reflects, inter-reflections included, takes the same random numbers
in both and cancels; what is left is the light that came out of the water). Red carries
no signal (clear and Chl 1 water's body is outside the sRGB gamut in red: 0); green and
blue are held to 10 %. Chl 1's backscattering is 73 % the particles' (in green), whose
Henyey-Greenstein lobe is darkest toward the anti-solar point these views look at: with
the molecular azimuth structure alone the fast green was 11-15 % too bright (flat 1.149
+- 0.025, wavy 1.115 +- 0.024 at 4-8 M paths); the particles' term brings it to 1.09 and
1.05. What is left is mostly the azimuth mean: `optics.transport_gain`'s fit leaves Chl
1's green 4-9 % above the independent Monte Carlo of tests/test_water_optics.py. The
Monte Carlo error is the standard error over independent seeds (heavy-tailed: the sun's
next-event estimate under water carries the particles' forward peak), stated per case
below.

Measured at 16384 (flat) / 8192 (wavy) paths per pixel over 16 seeds (the slow test),
fast / reference (G, B) +- standard error: flat Chl 0.05 0.997 +- 0.007, 0.995 +- 0.011;
flat Chl 1 1.092 +- 0.025, 1.021 +- 0.018; wavy Chl 0.05 0.985 +- 0.006, 0.982 +- 0.011;
wavy Chl 1 1.048 +- 0.024, 0.996 +- 0.017.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import oceanwarp
from oceanwarp.ocean.sampling import analytic_frame
from oceanwarp.render import reference as ref
from oceanwarp.render.passes import PassRenderer

ABSORBING = ref.MediumRGB(absorption=(0.35, 0.05, 0.01), scattering=(0.0, 0.0, 0.0))
"""A water that only absorbs: nothing that enters comes back."""

FLAT = ("camera.position=[0.0, 4.0, 0.0]", "camera.look_at=[0.0, 0.0, -4.0]",
        "camera.fov=10.0", "render.width=4", "render.height=4")
"""A flat sea seen 45 degrees down from 4 m (refracted view 32 degrees from the nadir)."""
WAVY = ("camera.position=[0.0, 8.0, 0.0]", "camera.look_at=[0.0, 0.0, -10.0]",
        "camera.fov=20.0", "render.width=6", "render.height=4", "render.samples=4")
"""Swell seen 29-49 degrees down from 8 m."""
SWELL = [(0.15, 4, 1, 0.0), (0.08, -2, 5, 1.0)]
"""(amplitude [m], mx, mz, phase) on a 64 m patch: 16 m and 12 m waves, slopes to 0.1."""


def _cfg(chl: float, view, passes: bool):
    # The sun 45 degrees up behind the camera (no glint), the Preetham sky without fog (the
    # reference has no aerial perspective), mild unresolved slopes (`_frame`).
    sets = ["sky.model=preetham", "sky.fog_density=0.0", "ocean.cascades=1",
            "ocean.resolution=64", "ocean.patch_size=64.0", "sun.elevation=45.0",
            "sun.azimuth=90.0", f"water.chlorophyll={chl}", "water.roughness=0.0", *view]
    if passes:
        sets.append("render.passes=[transmission]")
    return oceanwarp.load_config("configs/default.yaml", sets)


def _frame(waves, slope_variance: float):
    """An analytic sea whose unresolved slopes have ``slope_variance`` per axis [1]."""
    frame = analytic_frame(waves, patch_size=64.0, n=64)
    v = slope_variance
    return dataclasses.replace(frame, unresolved_slope_covariance=((1.0e-3, v, v, 0.0),
                                                                   (1.0e6, v, v, 0.0)))


def _bodies(chl, view, frame, spp: int, seeds: int):
    """(fast body, reference body, its standard error), region means per channel."""
    pr = PassRenderer(_cfg(chl, view, True), threads=2)
    pr.render(frame, 0.0)
    fast = pr.passes()["transmission"].reshape(-1, 3).astype(np.float64).mean(axis=0)
    r = ref.ReferenceRenderer(_cfg(chl, view, False), samples=spp, threads=2)
    water = r.medium
    means = []
    for s in range(seeds):
        r.seed = 1 + s
        r.medium = ABSORBING
        surface = r.render(frame, 0.0).astype(np.float64)
        r.medium = water
        beauty = r.render(frame, 0.0).astype(np.float64)
        means.append((beauty - surface).reshape(-1, 3).mean(axis=0))
    means = np.array(means)
    return fast, means.mean(axis=0), means.std(axis=0, ddof=1) / math.sqrt(seeds)


CASES = [("flat", 0.05), ("flat", 1.0), ("wavy", 0.05), ("wavy", 1.0)]
BUDGET = {("flat", 0.05): 4096, ("flat", 1.0): 16384, ("wavy", 0.05): 2048}
"""Paths per pixel (x 8 seeds) of the quick cases; wavy Chl 1 needs the slow budget."""


def _check(name, chl, spp, seeds, mc_error):
    view, frame = (FLAT, _frame([], 2.0e-3)) if name == "flat" else (WAVY, _frame(SWELL, 0.01))
    fast, body, se = _bodies(chl, view, frame, spp, seeds)
    ratio = fast[1:] / body[1:]  # G, B (red carries no signal)
    # No red in either: the clear and Chl 1 bodies are outside the sRGB gamut there.
    assert fast[0] == 0.0 and abs(body[0]) <= 1e-3 * body[2], (fast, body)
    # The Monte Carlo's own error of G and B at this budget (stated per budget below).
    assert np.all(se[1:] < mc_error * body[1:]), se[1:] / body[1:]
    assert np.all(np.abs(ratio - 1.0) < 0.10), (ratio, se[1:] / body[1:])  # G, B: #14


@pytest.mark.parametrize("name, chl", list(BUDGET))
def test_fast_body_agrees_with_the_reference(name, chl):
    """G and B within 10 %; 0.5 M paths per case for clear water, 2 M for the flat Chl 1
    sea (its body is the noisiest: HG's forward peak in the sun's next-event estimate).
    Measured fast / reference (G, B): flat Chl 0.05 1.006, 1.006 (standard error 1.6,
    3.8 %), flat Chl 1 1.070, 1.005 (4.3, 3.1 %), wavy Chl 0.05 0.959, 0.945 (3.9, 2.1 %);
    the standard error is accepted up to 5 %. About 6-25 s per case on
    2 cores. A heavy-tailed estimator's standard error from 8 seeds is itself uncertain:
    the slow test repeats every case at 4-8x the paths."""
    _check(name, chl, BUDGET[(name, chl)], 8, 0.05)


@pytest.mark.slow
@pytest.mark.parametrize("name, chl", CASES)
def test_fast_body_agrees_with_the_reference_converged(name, chl):
    """All four cases at 16384 (flat) / 8192 (wavy) paths per pixel over 16 seeds (4-8 M
    paths; standard error 1-3 %, accepted up to 3.5 %; one to three minutes per case)."""
    _check(name, chl, 16384 if name == "flat" else 8192, 16, 0.035)
