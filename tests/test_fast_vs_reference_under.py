"""The view from under water held to the reference integrator (#14): per view, the mean
linear luminance of each region of the image of `renderer.Renderer` against
`reference.render_reference` of the very same frame, sky and sun (the reference's camera
starts in the medium: the same transport from inside), within 10 %.

Regions (from the pixel-centre rays and the fast path's hits; a flat sea's critical
angle theta_c = asin(1 / n), 48.3 degrees from the zenith for n = 1.34):

- ``window``: Snell's window, rays that reach the surface within theta_c - 5 degrees of
  the zenith (the sky refracted in, the rough surface's lobe blurs the edge);
- ``ring``: rays that reach the surface beyond theta_c + 5 degrees: total internal
  reflection of the water below;
- ``level``: open water looking horizontally, |d.y| < 0.2;
- ``down``: open water looking down, d.y < -0.3;
- ``sun``: within 20 degrees of the refracted sun (through the window or not), left
  out of the other regions.

Views: configs/ci/underwater.yaml's (1 m down looking up toward the sun, sun 22 degrees
up) and a level view from 3 m down toward the sun's azimuth with the sun high (60
degrees) and low (10 degrees); clear (Chl 0.05) and Chl 1 water. Small images (96 x 54),
foam and aerial perspective off (the reference has no air).
``python tests/test_fast_vs_reference_under.py [--spp N] [cases]`` prints the table of
every case (what the README quotes).
"""

from __future__ import annotations

import argparse
import functools
import math

import numpy as np
import pytest

from oceanwarp.util.warp_runtime import init

init()

import oceanwarp  # noqa: E402
from oceanwarp.ocean.simulate import OceanSimulation  # noqa: E402
from oceanwarp.render import camera, march, reference  # noqa: E402
from oceanwarp.render.renderer import Renderer  # noqa: E402

try:  # under pytest (tests is a package), and as a script from tests/
    from .test_fast_vs_reference import check_region, print_table, region_means, region_param
except ImportError:
    from test_fast_vs_reference import check_region, print_table, region_means, region_param

W, H = 96, 54
LUM = np.array([0.2126, 0.7152, 0.0722])
COMMON = [f"render.width={W}", f"render.height={H}", "sky.aerial_perspective=false",
          "ocean.foam.coverage=0.0", "render.samples=4"]
LEVEL = ["camera.position=[0.0, -3.0, 0.0]", "camera.look_at=[0.0, -3.0, -10.0]",
         "camera.fov=60.0"]
"""3 m down, looking level toward -z (the sun's azimuth -80 degrees is 10 degrees off)."""
CLEAR, CHL1 = "water.chlorophyll=0.05", "water.chlorophyll=1.0"
CASES = {
    # name: (config, overrides)
    "window_clear": ("configs/ci/underwater.yaml", [CLEAR]),
    "window_chl1": ("configs/ci/underwater.yaml", [CHL1]),
    "level_high_clear": ("configs/ci/underwater.yaml", [*LEVEL, "sun.elevation=60.0", CLEAR]),
    "level_high_chl1": ("configs/ci/underwater.yaml", [*LEVEL, "sun.elevation=60.0", CHL1]),
    "level_low_clear": ("configs/ci/underwater.yaml", [*LEVEL, "sun.elevation=10.0", CLEAR]),
    "level_low_chl1": ("configs/ci/underwater.yaml", [*LEVEL, "sun.elevation=10.0", CHL1]),
}
REGIONS = ("window", "ring", "level", "down", "sun")
SPP = 64
"""Reference paths per pixel in the test."""
EDGE_DEG = 5.0
"""Half-width [deg] of the band about Snell's window's edge left out of window and ring."""
SUN_DEG = 20.0
"""Radius [deg] of the region about the refracted sun."""
LOW_SUN = ("the water's own light under a low sun is kept too close to the refracted "
           "sun's direction (FORWARD_GAP)")
KNOWN = {
    # (case, region): fast / reference at SPP paths (seed 3); [pooled: against 256 other
    # paths, seeds 3 and 7 at 128, measured before the lobe was carried by the surface's
    # Jacobian (`sampling.world_slope_covariance`), which moved level_low_clear's sun from
    # 1.16 to 1.05 and window_clear's level from 1.12 to 1.02 (now plain tests)]; and why
    # it is not met.
    ("level_low_chl1", "ring"): f"0.73 [0.80]: {LOW_SUN}",
    ("level_low_chl1", "level"): f"0.60 [0.61]: {LOW_SUN}",
    ("level_low_chl1", "down"): f"0.74 [0.64]: {LOW_SUN}",
    ("level_low_chl1", "sun"): f"1.85 [2.24]: {LOW_SUN}",
    ("level_low_clear", "ring"): f"0.80 [0.71]: {LOW_SUN}",
    ("level_low_clear", "level"): f"0.74 [0.75]: {LOW_SUN}",
    ("level_low_clear", "down"): f"0.86 [0.92; the two seeds differ by 18 %]: {LOW_SUN}",
    ("level_high_chl1", "level"): "0.84 [0.94; the two seeds differ by 9 %]: the "
                                  "reference's noise at 64 paths",
    ("window_chl1", "level"): "1.39 [1.04; 110 pixels, the two seeds differ by 23 %]: the "
                              "reference's noise",
    ("window_chl1", "sun"): "1.14 [1.15]: the sun's glow through the window (FORWARD_GAP)",
    ("window_clear", "ring"): "0.79 [0.80]: the sun's part of the ring (69 % of the "
                              "reference's) is 0.63 of it, the sky's 1.17 (FORWARD_GAP)",
}
"""Regions that miss #14's 10 % today: strict xfails (a fix makes them fail loudly)."""
BORDERLINE = {
    ("window_chl1", "window"): "1.09 [1.10]: the sky's glow (`water_glow`) adds 6 %",
}
"""Regions measured at the 10 % edge."""
FORWARD_GAP = """Diagnosis. High sun: every region within 10 % (ring, level, down 0.94-1.04 clear,
0.95-0.96 Chl 1 but level, whose 0.84 is the reference's noise: 0.94 pooled). Low sun
(10 degrees; refracted 47 degrees from the zenith, toward the camera's azimuth): the
misses are all in the water's own light (the fog pass: `renderer.water_view_below`),
0.52-0.92 of the reference in ring, level and down (clear), 0.59-0.74 (Chl 1), and 2.2x
within 20 degrees of the refracted sun for Chl 1 (1.0 clear); the surface's reflection
and transmission there are small (< 0.2 of the reference). Split by the sky alone
(sun.intensity 0, 128 paths) clear water's sky light is 0.65 / 0.86 / 0.83 of the
reference (ring / level / down) and Chl 1's 0.55 / 0.60 / 0.82; the sun's 0.79 / 0.69 /
0.88 and 0.96 / 0.62 / 0.59, and 1.4 (clear) / 3.0 (Chl 1) near the refracted sun: the
light is about right in total but kept too close to its direction. Not the cause
(measured): the glow's angular model -- the forward peak's part of HG(g^n) between
orders 1 and 3 -- equals the exact Poisson mixture of the peak's n-fold convolutions
(from its Legendre moments, g = 0.967) within 5 % at 0-60 degrees for tau 0.2 and 2.
Not modelled, and candidates: slant paths (light spread far from a low beam travelled
further than z / mu_s), the multiple-scattering source's angular shape (isotropic here;
the downwelling diffuse field is not), the sky's light near the critical angle.
Measured on the way (pooled): with the glow as plain HG(g^n) about the mean beam and no
sky glow the low sun's ring / level / down were 0.68 / 0.80 / 0.99 (clear) and 0.72 / 0.69
/ 0.81 (Chl 1), and Chl 1's sun region 1.44, but that glow's wings double-counted the
scaled medium's and its back-scattering added 10-20 % to the high sun's upwelling; without
delta-Eddington scaling (plain quasi-single scattering, c' = a + b_b) Chl 1's sun region
was 7x and the window 1.4x; single scattering with the full c and no glow left Chl 1's
level views at 0.13-0.5. Light scattered once by the peak as the exact single-scattering
path integral of the unscattered beam (full HG, the beam decaying with c) beside the
scaled medium's of the peak-scattered beam, the glow for orders 2 and more: with the view
ray attenuated by c'' the low sun's ring read 0.94 / 1.04 (clear / Chl 1) but its sun
region 1.78 / 4.40 and Chl 1's window 1.12-1.24; attenuated by c, every level view fell
(high sun 0.65-0.91, low sun 0.53-0.82, sun region 1.60 / 2.11). Not kept."""


def case_config(name: str):
    path, extra = CASES[name]
    return oceanwarp.load_config(path, COMMON + extra)


def regions(cfg, fast: Renderer) -> dict[str, np.ndarray]:
    """Pixel masks of the regions (module docstring)."""
    centre = cfg.render.model_copy(update={"samples": 1})
    d, _ = camera.ray_directions(cfg.camera, centre)
    d = d.astype(np.float64)
    hits = fast.hits()
    surface = hits[..., 3] != march.HIT_NONE
    n = float(cfg.water.ior)
    theta_c = math.asin(1.0 / n)
    l = np.asarray(fast.env.sun_dir, dtype=np.float64)
    mu = math.sqrt(max(1.0 - (1.0 - l[1] ** 2) / n**2, 0.0))
    toward = np.array([l[0] / n, mu, l[2] / n])  # where the refracted sun comes from
    sun = (d @ toward) > math.cos(math.radians(SUN_DEG))
    edge = math.radians(EDGE_DEG)
    return {
        "window": surface & (d[..., 1] > math.cos(theta_c - edge)) & ~sun,
        "ring": surface & (d[..., 1] < math.cos(theta_c + edge)) & (d[..., 1] > 0.2) & ~sun,
        "level": (np.abs(d[..., 1]) < 0.2) & ~sun,
        "down": (d[..., 1] < -0.3) & ~sun,
        "sun": sun,
    }


def measure(name: str, spp: int = SPP, device: str = "cpu", seed: int = 3,
            ) -> dict[str, tuple[int, float, float]]:
    """Region -> (pixels, fast mean luminance, reference mean luminance)."""
    cfg = case_config(name)
    frame = OceanSimulation(cfg, device=device).frame(0.0)
    fast = Renderer(cfg, device=device)
    img = fast.render(frame, 0.0).astype(np.float64)
    masks = regions(cfg, fast)
    ref = reference.render_reference(cfg, frame, 0.0, spp=spp, seed=seed,
                                     device=device).astype(np.float64)
    return region_means(img, ref, {r: masks[r] for r in REGIONS})


@functools.cache
def measured(name: str):
    return measure(name, SPP)


@pytest.mark.parametrize("name,region", [region_param(c, r, KNOWN, BORDERLINE)
                                         for c in sorted(CASES) for r in REGIONS])
def test_region_mean_agrees_with_the_reference(name, region):
    check_region(measured(name)[region], region)


# ----------------------------------------------------------------------------- physics

FLAT = ["ocean.cascades=1", "ocean.resolution=64", "ocean.patch_size=64.0",
        "water.roughness=0.0", "render.samples=1", "render.width=32", "render.height=96",
        "camera.fov=40.0", "camera.position=[0.0, -2.0, 0.0]"]
"""A level sea seen from 2 m down (the frame: `_flat_frame`), one ray per pixel."""


def _flat_frame():
    """A sea without waves, its unresolved slopes 1e-8 per axis: a mirror from below."""
    import dataclasses

    from oceanwarp.ocean.sampling import analytic_frame

    frame = analytic_frame([(0.0, 1, 0, 0.0)], patch_size=64.0, n=64)
    v = 1.0e-8
    return dataclasses.replace(frame, unresolved_slope_covariance=((1.0e-3, v, v, 0.0),
                                                                   (1.0e6, v, v, 0.0)))


def _flat_view(elevation_deg: float, extra=()):
    """(config, renderer, image, pixel-centre directions) of the level sea seen from 2 m
    down, the camera tilted up by ``elevation_deg``."""
    e = math.radians(elevation_deg)
    look = f"camera.look_at=[0.0, {-2.0 + 10.0 * math.sin(e)}, {-10.0 * math.cos(e)}]"
    cfg = oceanwarp.load_config("configs/ci/underwater.yaml", [*FLAT, look, *extra])
    fast = Renderer(cfg)
    frame = _flat_frame()
    img = fast.render(frame, 0.0).astype(np.float64)
    d, _ = camera.ray_directions(cfg.camera, cfg.render)
    return cfg, fast, frame, img, d.astype(np.float64)


def test_snells_window_edge_is_at_the_critical_angle():
    """Snell's window: from below a level sea the sky is squeezed into the cone of half
    angle theta_c = asin(1 / n) about the zenith (48.27 degrees for n = 1.34; Snell's
    law, e.g. Born and Wolf, Principles of Optics, 1.5.4); beyond it the surface reflects
    the water totally. The column's steepest drop in radiance lies within one pixel of
    theta_c."""
    cfg, _fast, _frame, img, d = _flat_view(45.0)
    col = img.shape[1] // 2
    lum = img[:, col] @ LUM
    zenith = np.degrees(np.arccos(np.clip(d[:, col, 1], -1.0, 1.0)))
    drop = np.argmax(lum[:-1] / np.maximum(lum[1:], 1e-30))  # rows go down the image
    edge = 0.5 * (zenith[drop] + zenith[drop + 1])
    theta_c = math.degrees(math.asin(1.0 / float(cfg.water.ior)))
    pixel = abs(zenith[drop + 1] - zenith[drop])
    assert abs(edge - theta_c) < pixel, (edge, theta_c, pixel)
    # The window is several times brighter than the water the surface reflects outside it.
    assert lum[drop] > 3.0 * lum[drop + 1]


def test_total_internal_reflection_shows_the_water_below():
    """Beyond Snell's window (flat sea) F = 1: a pixel's radiance is the water's own light
    toward the mirror direction, seen through the water to the surface, plus the water's
    light along that ray: L = T(t) L_w(0, r) + L_path(t) (`renderer.water_view_below`,
    L_w(0, r) that of a ray starting just below the surface along the mirror direction r).
    Inside the window: T(t) [exp(-g^2 b_p t) n^2 (1 - F) L_sky(refracted) + F L_w(0, r)]
    + L_path(t), the radiance of the sky gaining n^2 as it enters the denser water (and the
    light the particles' forward peak takes from it coming back as the glow in L_path).
    Both within 1e-4 relative (float32 arithmetic of the same terms)."""
    from oceanwarp.render.environment import sky_lookup_np
    from oceanwarp.render.renderer import water_view_below_np

    cfg, fast, frame, img, d = _flat_view(45.0)
    n = float(cfg.water.ior)
    t = fast.hits()[..., 0].astype(np.float64)
    col = img.shape[1] // 2
    zenith = np.degrees(np.arccos(d[:, col, 1]))
    theta_c = math.degrees(math.asin(1.0 / n))
    ring = np.nonzero((zenith > theta_c + 3.0) & (fast.hits()[:, col, 3] != march.HIT_NONE))[0]
    window = np.nonzero(zenith < theta_c - 3.0)[0]
    assert ring.size > 5 and window.size > 5
    dv = d[:, col]
    tr, path = water_view_below_np(fast, frame, -2.0, dv, t[:, col])
    mirror = dv * np.array([1.0, -1.0, 1.0])
    _tr, below = water_view_below_np(fast, frame, -1.0e-5, mirror, -1.0)
    expect = tr * below + path
    np.testing.assert_allclose(img[ring, col], expect[ring], rtol=1e-4)
    assert (img[ring, col] @ LUM > 0.0).all()
    # Inside the window: the refracted sky.
    cos_i = dv[:, 1]
    sin_t = np.sqrt(1.0 - cos_i**2) * n
    up = np.stack([dv[:, 0] * n, np.sqrt(np.maximum(1.0 - sin_t**2, 0.0)), dv[:, 2] * n], -1)
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    from oceanwarp.render import brdf

    f = brdf.fresnel_dielectric_np(-cos_i, np.full_like(cos_i, n))
    sky = sky_lookup_np(fast.sky_table, up.astype(np.float32))
    from oceanwarp.render import optics

    medium = optics.water_medium(cfg.water)
    b_p = (1.0 - np.asarray(medium.molecular_fraction)) * np.asarray(medium.scattering)
    peak = np.asarray(medium.particle_g) ** 2 * b_p  # what the forward peak takes
    direct = np.exp(-peak[None, :] * t[:, col, None])
    want = tr * (direct * (n * n * (1.0 - f))[:, None] * sky + f[:, None] * below) + path
    np.testing.assert_allclose(img[window, col], want[window], rtol=1e-4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--spp", type=int, default=SPP)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("cases", nargs="*", default=sorted(CASES))
    args = ap.parse_args()
    print_table(args.cases, REGIONS,
                lambda name: measure(name, args.spp, args.device, args.seed))


if __name__ == "__main__":
    main()
