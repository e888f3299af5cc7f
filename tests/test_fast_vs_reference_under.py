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
SPP = 128
"""Reference paths per pixel in the test (about 66 s for the six views on two cores). At 64
the regions' means over 8 seeds still spread by 1-8 % (0.02-0.16 before the reference's
aureole lobe and roulette floor, which decided cells at the 10 % edge: see KNOWN's
history in NEAR_SURFACE_GAP)."""
EDGE_DEG = 5.0
"""Half-width [deg] of the band about Snell's window's edge left out of window and ring."""
SUN_DEG = 20.0
"""Radius [deg] of the region about the refracted sun."""
NEAR_SURFACE = ("the light entering beyond Snell's cone is too bright near the surface "
                "(NEAR_SURFACE_GAP)")
DEEP_LEVEL = "the low sun's light seen level is too dim (NEAR_SURFACE_GAP)"
KNOWN = {
    # (case, region): fast / reference at SPP paths (seed 3) [at 256 paths, seed 7; the
    # mean +- spread of 8 seeds at 64 paths], and why it is not met.
    ("level_low_chl1", "level"): f"0.84 [0.83; 0.85 +- 0.02]: {DEEP_LEVEL}",
    ("level_low_chl1", "down"): f"0.80 [0.86; 0.88 +- 0.06]: {DEEP_LEVEL}",
    ("level_low_chl1", "sun"): f"2.19 [2.16; 2.21 +- 0.11]: {NEAR_SURFACE}",
    ("level_low_clear", "ring"): f"1.12 [1.12; 1.13 +- 0.02]: {NEAR_SURFACE}",
    ("level_low_clear", "level"): f"0.86 [0.83; 0.85 +- 0.03]: {DEEP_LEVEL}",
    ("level_low_clear", "sun"): f"1.30 [1.24; 1.27 +- 0.03]: {NEAR_SURFACE}",
    ("window_chl1", "ring"): f"1.26 [1.24; 1.24 +- 0.02]: {NEAR_SURFACE}",
    ("window_chl1", "level"): f"1.14 [1.14; 1.15 +- 0.08; 110 pixels at grazing total "
                              f"reflection]: {NEAR_SURFACE}",
    ("window_chl1", "sun"): "1.15 [1.15; 1.15 +- 0.01]: the sun's glow through the window",
    ("window_clear", "level"): f"1.23 [1.18; 1.22 +- 0.06; 110 pixels]: {NEAR_SURFACE}",
}
"""Regions that miss #14's 10 % today: strict xfails (a fix makes them fail loudly)."""
BORDERLINE = {
    ("window_clear", "ring"): "0.91 [0.90; 0.93 +- 0.02]",
    ("level_low_clear", "down"): "0.93 [0.92; 0.92 +- 0.03]",
}
"""Regions measured at the 10 % edge."""
NEAR_SURFACE_GAP = """Diagnosis (the light field of `water_light`; 256 reference paths, seed 7, sun
on less sun off for the sun's part, sun.intensity 0 for the sky's).
- A level sea (no waves, no roughness), 3 m down, sun 10 degrees: ring / level / down / sun
  region 0.92 / 0.91 / 0.97 / 0.95 (Chl 1); by light, the sky's 0.89-0.97 and the sun's
  0.89-0.98. The plane-parallel solve is the medium's transport (its irradiance
  reflectance within 1.6 % of the reference's photon Monte Carlo: tests/
  test_water_light.py).
- The same sea with the default's slopes as microfacets only (a flat surface, slope
  variance 0.019 per axis): sky 0.90-0.99, sun 0.91-1.00 in every region; at 0.0095 (the
  default's unresolved part alone) 0.89-0.98. Without the sky refracted by the slopes
  (Snell's cone only) the sky's part read 0.33-0.87.
- The real sea (resolved waves of slope variance about 0.008 per axis, plus the
  unresolved 0.0095 as microfacets): the sun region's sun 2.3x and its sky 1.9x, the
  level view's 0.82-0.85, the ring's 1.0. The reference's sun region is converged
  (0.0251 / 0.0261 / 0.0257 / 0.0268 at seeds 3, 7, 11, 13, 256 paths; the brightest 1 % of
  its pixels hold 1.5-2 % of it). So with resolved waves the reference puts less light
  beyond Snell's cone near the surface (the sun region looks up through 6 m of water at
  61-67 degrees from the zenith; the window's ring at 53 degrees and more) and more far
  from it than a Cox-Munk refraction of the whole slope variance gives.
- Measured and not kept: the sun's beams from a ray cast on the reference's own surface
  (resolved normals, shadowing by the waves; 400k rays, first refraction; its
  inter-reflection adds 1.7 %) read the sun region 1.06 but ring / level / down 0.63-0.69;
  beams of the unresolved slopes alone, sun region 1.02 (Chl 1) / 0.77 (clear), ring and
  level 0.67-0.77; Smith's shadowing per facet in the facet's own frame (renormalised),
  no change (2.36); the peak's cone 4 / 15 / 25 degrees instead of 8: sun region 2.14 /
  2.07 / 1.89, level 0.86 / 0.79 / 0.78.
- The reference's own noise decided several cells at 64 paths until its aureole lobe
  and roulette floor (`reference.AUREOLE_SHARE`, `reference.RR_MIN`): over 8 seeds the
  level view's mean under the high sun (Chl 1) spread 0.90-1.03 and read 0.86 at seed 3
  (a strict xfail, now 0.95-0.97 and a plain test), the low sun's clear ring 1.12 +- 0.06
  and its Chl 1 down 0.87 +- 0.07 read 1.09 and 0.92 at seed 3 (plain tests that passed,
  now 1.12 and 0.80-0.86: strict xfails), the window's level 1.20 +- 0.13 read 1.09
  (now 1.22 +- 0.06: a strict xfail). Three estimators agree on these means (the old
  one over 8 seeds, roulette off, and the new one), so they are the fast path's gaps.
- Split by the fast path's passes (128 paths, seed 3): Chl 1's sun region is the water's
  own light along the ray (the fog pass 2.16 of the reference; surface 0.035), the clear
  one's 0.83 of it plus 0.45 through the surface; level and down are the water's light
  alone (0.80-0.93). Narrowing the slope covariance that refracts the sun and sky into
  the solve by 0.8 / 0.6 took the low sun's Chl 1 sun region 2.19 -> 1.79 -> 1.42 and
  its ring 1.06 -> 0.96 -> 0.86, but level 0.84 -> 0.79 -> 0.74 and down 0.80 -> 0.78 ->
  0.75 (clear: sun 1.30 -> 1.13 -> 0.97, level 0.86 -> 0.82 -> 0.77): as with the beams
  cast on the reference's surface, the reference has less light scattered 13-20 degrees
  from the refracted sun near the surface and more everywhere else than the solve, and
  neither the beams' spread nor the peak's cone (below) moves both toward 1.
- Before the solve (single scattering of a delta-Eddington-scaled medium plus an
  isotropic multiple-scattering source sized to the body above), the low sun's ring /
  level / down read 0.73 / 0.60 / 0.74 (Chl 1) and 0.80 / 0.74 / 0.86 (clear), the flat
  sea's 0.73 / 0.77 / 0.68: delta-Eddington's scaled phase function back-scatters 1.6x the
  particles' b_b (HG of g = 0.95)."""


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
    Inside the window: T(t) [exp(-f b_p t) n^2 (1 - F) L_sky(refracted) + F L_w(0, r)]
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
    from oceanwarp.render import water_light

    peak = water_light.peak_split(medium.particle_g)[0] * b_p  # what the forward peak takes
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
