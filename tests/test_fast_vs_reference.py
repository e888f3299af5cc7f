"""The fast path held to the reference integrator (#14): per view, the mean linear
luminance of each region of the image (sky, horizon band, mid sea, foreground, glint
core, glint halo, body) of `renderer.Renderer` against `reference.render_reference` of
the very same frame, sky and sun, within 10 %.

Views: into the sun, across it and away from it; high and low sun; calm and storm.
Small images (96 x 54), foam and aerial perspective off (the reference has no air).
``python tests/test_fast_vs_reference.py [--device cuda] [--spp N]`` prints the table of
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

W, H = 96, 54
LUM = np.array([0.2126, 0.7152, 0.0722])
COMMON = [f"render.width={W}", f"render.height={H}", "sky.aerial_perspective=false",
          "ocean.foam.coverage=0.0", "render.samples=4"]
CASES = {
    # name: (config, overrides)
    "into_sun": ("configs/default.yaml", []),
    "across_high_sun": ("configs/default.yaml", ["sun.elevation=60.0", "sun.azimuth=180.0"]),
    "away_low_sun": ("configs/default.yaml", ["sun.elevation=8.0", "sun.azimuth=90.0"]),
    "calm_into_sun": ("configs/calm.yaml", []),
    "storm_low_sun": ("configs/storm.yaml", ["sun.elevation=15.0"]),
}
REGIONS = ("sky", "horizon", "mid_sea", "foreground", "glint_core", "glint_halo", "body")
MIN_PIXELS = 12
"""Regions with fewer pixels than this are not compared (too few to average)."""
TOLERANCE = 0.10
"""#14: every region's mean within 10 % of the reference."""
SPP = 64
"""Reference paths per pixel in the test. At 16 the reference's own noise was +-5 % of a
region where the sun is reached through inter-reflections or the body (BORDERLINE's
docstring: single pixels 10-50x the region's median), which decided the cells at the 10 %
edge; 64 costs about a minute more on two cores."""
KNOWN = {
    # (case, region): fast / reference measured at 64 spp (CPU), and why it is not met.
    ("storm_low_sun", "glint_halo"): "1.15 (1.13 before the masked rays brought back the "
                                     "next waves' glitter, 1.12 before the resolved waves' "
                                     "masking, 1.10 before the lobe was carried by the "
                                     "Jacobian): its direct sun at large footprints, 1.28 "
                                     "of the reference's (GLINT_GAP)",
    ("storm_low_sun", "foreground"): "1.25 (25 pixels; unchanged by the resolved waves' "
                                     "masking, 1.30 before the lobe was carried by the "
                                     "Jacobian): the 2.5-3 sigma skirt of the glint, 99 % "
                                     "reflected hazy-sky aureole; the fast reflection equals "
                                     "the unblocked first reflection of the frame's exact "
                                     "normals (1.02), the reference keeps ~0.82 of that "
                                     "(BORDERLINE's docstring)",
}
"""Regions that miss #14's 10 % today: strict xfails (a fix makes them fail loudly)."""
HORIZON_GAP = """Diagnosis of the far sea (across, high sun; row 25 of 96 x 54, 800 m, view 0.4 deg
below the horizon): the fast path's reflection (0.0108) equals the resolved surface's own
visible faces reflecting the sky through the unresolved lobe (0.0107: exact visibility of
the frame's displaced surface along 64 transects at 5 cm), but on the transects 14 % of
the first reflections (those at ~4 deg elevation, which mirror the bright horizon) meet
the next crest, 25 % of the reflected radiance, which the lobe's height-correlated Smith
G2 keeps at 93 %; the storm's visible faces also lean further toward the eye than
Smith's Gaussian of the spectrum (exact-visible / Smith lobe 0.59-0.75 at 0.2-2 deg).
`blocking` now measures both on the frame's transects once per renderer and scales the
far sea's reflected sky (horizon band before / after: across 1.43 / 1.12, away 1.44 /
1.08, calm 0.97 / 0.93, into 1.14 / 0.94-0.97, storm 1.75 / 1.02-1.03).
The across view's remaining 1.12 (and away's 1.08) was not the shading: with the water
made black (water.absorption 100 /m) the first row under the horizon (row 25, 0.02-0.92
deg down) read 1.13 at the default 4 samples, 1.08 at 16 and 1.05 at 64, 1.04-1.05 at 4x
the resolution (16 fast pixels per test pixel): the samples' horizon footprints
(1 / sqrt(samples) px squares around R2 points anywhere in the pixel) reached a quarter
pixel beyond it and took in 5 % of the sky above the horizon (0.033 against the sea's
0.008). Clipped to the pixel (`camera.horizon_split_in_pixel`) every sample count and
resolution reads 1.04 (black water) and the horizon band (16 spp) across 1.03, away
1.03, calm 0.94, into 0.91, storm 1.01."""
GLINT_GAP = """Diagnosis of the into-sun glint halo (sun light only: sun on minus sun off, same
random numbers; 64 reference paths a pixel). The reference's sun after one interface event
is the brute-force integral of the Beckmann glitter over the frame's resolved normals plus
the lobe above the grid (tests/test_lobe.py: 0.985 core, 0.996 halo), and its
inter-reflections add 7 % (core) / 6 % (halo) more. Against that direct sun the fast path
is 0.98 (core) / 0.92 (halo); by the mirror facet's tilt 0-1 sigma 0.98, 1-1.5 0.94, 1.5-2
0.88, 2-2.5 1.03, 2.5-3 1.27, 3-4 1.51: light of the 1.5-2 sigma facets is spread into
the tails. Not the cause (measured): the march's hits (the fast shading on the
reference's exact surface gives the same 0.93), the lobe's variance bookkeeping (the
pyramid's filter keeps 12-14 % less slope variance than the spectrum below pi / footprint,
but so does the reference's bilinear grid; k_cut x 0.5 / x 2 moves the halo only to
0.91 / 0.94), shadowing (< 1 %), Smith masking (Lambda < 1e-3 at these views), the sun
disk, the choppy surface's slope statistics (Gaussian within 4 % of the mass per bin).
It grows with the lobe's share: render.normal_filter 0.5 / 1 / 2 gives 0.95 / 0.93 / 0.89.
Since then, measured and ruled out or kept:
- The lobe's ripples ride on the resolved waves, whose displacement crowds them on the
  crests: their world slopes are A^-1 g (`sampling.world_slope_covariance`, now in both
  paths). With it in the fast path alone the core read 0.97, but the reference's own
  lobe above the grid moved its core by +3.5 %: both together core 0.93, halo 0.89 (and
  the 10x zoom of the glint 1.06 -> 1.05, ocean.resolution 512 / 256 1.02 -> 1.01).
- choppiness 0 (same seed, 32 paths): core 0.97, halo 0.91 (0.93 / 0.89 choppy).
- The lobe's variance taken from the surface itself rather than the spectrum: the frame's
  bilinear grids hold 0.0327 of slope variance (0.0055 of it above the finest Nyquist,
  the lobe's part) where the spectrum says 0.0397 (the grids' band limits and bilinear
  interpolation). A table of what the pyramid's trilinear filter really removes at each
  footprint (so that filtered normal + lobe = the surface's own variance at every
  distance; LEAN's bookkeeping) left core and halo at 0.93 / 0.89 and moved the horizon
  band 1.05 -> 0.89: not kept. Narrowing the spectrum's lobe by 0.8 everywhere below the
  grid's Nyquist gave core 0.99, halo 0.91, horizon 1.11: the fast glint wants a
  narrower distribution than the surface's own variance gives it.
- Exact visible transect samples (5 cm) of the frame toward the sun against the lobe of
  the whole spectrum about the up normal, sun glitter per view elevation: 1.19 at 1 deg,
  1.16 at 6, 1.15 at 11, 1.26 at 17, 1.32 at 27 deg (the projected-area weights without
  occlusion give 1.05-1.32: most of it is the spectrum's larger variance, the rest the
  visible faces leaning toward the eye at grazing views).
By distance (this session, 192 x 108, 32 paths): the halo under 60 m reads 0.94, 60-150 m
0.87, 150-400 m 0.82; with the glitter's Smith G2 set to 1 the same read 0.92 / 1.19 / 1.90
(96 x 54). So beyond 60 m the halo hangs on Smith's masking of facets tilted toward the eye
at grazing views, which keeps about 15 % too little there (the blocking table's "lean"
above 1 at 8-20 deg views says the same of the sky); under 60 m it lacks the
inter-reflections. A per-view-elevation table of the frame's exact visible glitter over
the spectrum's lobe (transects, as `blocking`) was measured and not built: into the sun
1.13-1.32, storm 1.19-1.63, calm 0.51-1.35, mostly the realised surface's smaller slope
variance (the projected-area weights without occlusion give nearly the same), and the
storm's halo is already 1.13.
What of the filtered-normal + lobe model spreads the halo is not found yet.
The reference's inter-reflected sun (6-7 %) as the fast path could carry it (this
session, 64 paths): a blocked mirror ray sees the rough sea, whose own glitter toward
it (the whole spectrum's lobe about the up normal, viewed from r mirrored up) was added
for the rays the resolved waves block: nothing measurable (the near sea's blocked rays
point away from the sun); for the far sea's blocked share, taken from the blocking
table: into-sun halo 0.89 -> 0.92, but the storm's halo 1.13 -> 1.17 and the into-sun
horizon 1.05 -> 1.09. Not kept while the storm's skirt is too bright.
Split by light and by path (session 12, 64 paths; "sun" is sun on less sun off in both
paths, "direct" the reference cut after its first surface event, the sky and sun that
event reflects included):
- Into the sun the halo's sun reads 0.89 of the reference and 0.95 of its direct part (the
  core 0.93 / 1.00). The reference's sun after two or more surface events is 6 % of the
  halo's sun and 7 % of the core's; an instrumented reference put 4.9 + 2.2 % of the
  core's on rays leaving the first facet at 0-6 deg and below the horizon: the next waves'
  glitter seen in reflection. The water body adds none of it (absorption 100 /m leaves
  the halo at 0.888). Adding the whole spectrum's glitter, seen from the reflected ray,
  for the resolved waves' blocked share and for mirror rays below the horizon changed no
  cell by 0.005: at 96 x 54 the blocked rays are the lobe's, which that term misses.
- The storm's halo excess is the sun: 1.23 of the reference, 1.28 of its direct part, 43 %
  of the halo's light (its sky part 1.06). By distance the direct part reads 1.00 at
  30-60 m, 1.35 at 60-150 m, 1.19 at 150-400 m and 2.1 beyond; the waves' shadowing of the
  sun is 3 % of it. It falls with the pixel footprint: rendered at 2 / 4 / 8 times the
  resolution and averaged down, the halo's sun reads 1.19 / 1.15 / 1.11 of the direct
  part (into the sun 0.96 / 0.98 / 0.98). So it is the filtered normal + lobe at large
  footprints on the choppy storm (choppiness 1.6), not the shading of resolved facets.
  The foreground reads 1.20-1.25 at every resolution (99 % sky): there the reference's
  first reflection keeps 0.67 of the fast path's.
- At a distance the glitter's masking decides: with the lobe's Lambda(v) set to 0 the
  halo reads 1.94 (storm) and 1.24 (into the sun). Beyond 250 m the masking the
  reference implies is below Smith's in the storm (0.14-0.37 against 0.27-0.47) and
  above it into the sun (0.31-0.71 against 0.29-0.55), so no single change to the lobe's
  masking moves both toward 1.
Built from that: the lobe tables now integrate, over the rays the lobe's masking takes
and those it reflects below the horizon, the whole sea's sun glitter seen from the ray
(`lobes.SeaGlitter`; the sky those rays see stays with the blocking table, and adding it
as well made every sea region 5-12 % too bright). Into the sun the halo read 0.89 -> 0.92
and the core 0.93 -> 0.97 (about half of the reference's 6-7 %); the storm's core 1.03 ->
1.07 and halo 1.13 -> 1.15, calm's halo 1.03 -> 1.05; the across and away views, where
no masked ray meets the glitter, moved by less than 0.005.
Not the storm's slope distribution: the frame's own area-weighted world slopes along the
view (kurtosis 3.9, the default's 3.1) give Smith's Lambda within 3 % of the Gaussian's of
the same variance for rays at 2-10 deg (G1 0.465 / 0.458 at 2 deg), so a masking from the
realized distribution would not move it; what blocks more in the reference is the choppy
surface's heights, which Smith's uncorrelated masking leaves out
(tests/test_height_masking.py measures the Gaussian case)."""
BORDERLINE: dict[tuple[str, str], str] = {}
"""Regions measured at the 10 % edge. Measured at 16 paths a pixel the into-sun horizon
(0.91), the across and away foregrounds (0.90, 0.91) and the storm's mid sea (0.92) were
here too; at 64 they read 1.03, 0.94, 0.92 and 0.93 and are plain tests. The reference at
16 paths a pixel (seed 3) is noisy where the sun is reached through inter-reflections or
the body: single pixels read 10-50x the region's median (across, foreground: the top 1 %
of pixels hold 9 % of the mean), so seeds 1, 2, 3, 4 at 16 spp read the across foreground
0.97, 0.98, 0.90, 0.99 and seed 11 at 64 spp 0.96; the numbers "against 80" pool seed 3
(16) and seed 11 (64).

Where the sky reflection goes (brute force on the frame, 8 x 8 sub-rays a pixel hitting
the fast path's march surface, each reflecting the sky about its exact normal through the
lobe above the grid, no blocking = 1): across, the reference's reflection (its total less
the fast body and sun, which agree) is 0.68 / 0.76 / 0.85 / 0.82 of it in the horizon / mid sea /
foreground / body, the fast path 0.70 / 0.75 / 0.79 / 0.86; storm 0.65 / 0.85 / 0.82 / 0.89
against 0.67 / 0.79 / 1.02 / 0.95. So the real surface does take 15-35 % of the reflected
sky at every distance (blocking by the next waves and inter-reflection). Without the
blocking table's factor the fast path reads 0.97 / 0.86 / 0.83 / 0.88 (across) and
1.33 / 0.87 / 1.03 / 0.96 (storm) of the same brute force: its filtered normal + lobe
alone darkens the mid and near sea by about what the real surface's blocking takes (the
field pyramid keeps less slope variance than the spectrum's cut assigns to the lobe,
GLINT_GAP), and the table's factor (0.86 / 0.95 across, 0.90 / 0.99 storm) then takes
4-7 % too much in the across / away foreground and the storm's mid sea; in the storm's
foreground the lobe spreads the aureole's reflection into the glint's skirt instead
(1.03 where the real surface keeps 0.82). A table over both
the view and the share u, measuring what the shading gives at each footprint on the same
transects (the filtered normals of the field pyramid and the lobe of the slopes above the
cut), was built and measured: it made mid sea, foreground and body 1.05-1.10 in every
case (the transects' model of the shading reads ~8 % below the renderer's own shading of
this frame's foreground, a few waves seen up close, not the transects' statistics), so
a weight in u stays: u^2 then, u^4 since the resolved waves mask their mirror rays
(`renderer._sea_blocking`, Smith's height-dependent masking). Evaluated at the mirror
elevation alone that masking took the storm's foreground to 1.01 and its halo to 1.07,
but it also drew dark dashes along the far swell's troughs of the default view (grazing
mirror rays under a wide lobe); at the lobe-widened elevation the storm's cells read as
before (1.24 / 1.13): the storm's skirt is not the resolved waves' masking.
How the masking's elevation moves the storm (this session, 64 paths, every other cell
within 0.03 of the lobe-widened numbers): its 25 foreground pixels reflect low (mirror
r.y 0.01-0.15) through a lobe as wide as the resolved slopes (0.116 / 0.118 per axis);
at the mirror elevation alone the foreground reads 1.01 and the halo 1.07, at the
lobe-widened elevation 1.25 / 1.13, and Smith's masking averaged over three quantiles of
the lobe's reflected elevations above the horizon 1.18 / 1.10 (1.20 / 1.11 with the nodes
weighted by the sky's radiance; the blocked rays' sea at 0.3 instead of its albedo moved
nothing). So the reference's blocking there is what the mirror ray alone would suffer,
more than the lobe's spread of the rays lets Smith take; on the frame's transects (5 cm,
exact normals) Smith with the heights' correlation blocks more than the exact ray cast at
mu 0.2-0.45 and less only at mu 0.05 (unblocked fraction of the low mirror rays,
r.y < 0.05, exact / Smith: storm 0.04 / 0.26 at mu 0.05, 0.72 / 0.28 at mu 0.3; default
0.10 / 0.37, 0.53 / 0.30), so Smith's bias does not explain it either."""


def case_config(name: str):
    path, extra = CASES[name]
    return oceanwarp.load_config(path, COMMON + extra)


def regions(cfg, fast: Renderer, frame) -> dict[str, np.ndarray]:
    """Pixel masks of the regions, from the pixel-centre rays and the fast path's hits:
    the glint by the tilt beta of the facet that mirrors the sun into the eye against
    the sea's total slope deviation sigma (core beta < sigma, halo sigma..2.5 sigma);
    off the glint the sea by distance (horizon > 300 m, mid 40-300 m, foreground < 40 m)
    and the body where the foreground is seen steeply (d.y < -0.3) and far from the
    glint (beta > 3 sigma). The sky leaves out the pixels within 1.5 pixels of the sun
    disk: the fast path's fixed render.samples pattern point-samples a disk about one
    pixel wide (96 x 54 at 50 deg: 0.93 deg a pixel, the disk 0.53 deg) of ~1e4 times
    the sky's radiance, so which pixel holds how much of it is aliasing, not shading
    (measured on the storm view at sun 15 deg: the two rows it falls in read 0.73 and
    11.7 of the reference, every other sky row 0.998-1.002)."""
    centre = cfg.render.model_copy(update={"samples": 1})
    d, _ = camera.ray_directions(cfg.camera, centre)
    d = d.astype(np.float64)
    hits = fast.hits()
    t = hits[..., 0]
    sea = hits[..., 3] != march.HIT_NONE
    sun = np.asarray(fast.env.sun_dir, dtype=np.float64)
    h = -d + sun
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    tan_beta = np.sqrt(np.maximum(1.0 - h[..., 1] ** 2, 0.0)) / np.maximum(h[..., 1], 1e-9)
    total = frame.unresolved_slope_variance[0][1] if frame.unresolved_slope_variance else 0.02
    sigma = math.sqrt(0.5 * total)
    pixel = 2.0 * math.tan(math.radians(0.5 * cfg.camera.fov)) / cfg.render.height
    cos_sun = math.cos(math.radians(0.5 * cfg.sun.angular_diameter) + 1.5 * pixel)
    near_sun = (d @ sun) > cos_sun
    core = sea & (tan_beta < sigma) & (sun[1] > 0.0)
    halo = sea & ~core & (tan_beta < 2.5 * sigma) & (sun[1] > 0.0)
    off = sea & ~core & ~halo
    out = {
        "sky": ~sea & (d[..., 1] > 0.02) & ~near_sun,
        "glint_core": core,
        "glint_halo": halo,
        "horizon": off & (t > 300.0),
        "mid_sea": off & (t > 40.0) & (t <= 300.0),
        "foreground": off & (t <= 40.0) & ~((d[..., 1] < -0.3) & (tan_beta > 3.0 * sigma)),
        "body": off & (t <= 40.0) & (d[..., 1] < -0.3) & (tan_beta > 3.0 * sigma),
    }
    return out


def measure(name: str, spp: int = 32, device: str = "cpu") -> dict[str, tuple[int, float, float]]:
    """Region -> (pixels, fast mean luminance, reference mean luminance)."""
    cfg = case_config(name)
    sim = OceanSimulation(cfg, device=device)
    frame = sim.frame(0.0)
    fast = Renderer(cfg, device=device)
    img = fast.render(frame, 0.0).astype(np.float64)
    masks = regions(cfg, fast, frame)
    ref = reference.render_reference(cfg, frame, 0.0, spp=spp, seed=3,
                                     device=device).astype(np.float64)
    return region_means(img, ref, masks)


def region_means(img: np.ndarray, ref: np.ndarray, masks: dict) -> dict:
    """Region -> (pixels, mean luminance of ``img``, of ``ref``) for each mask."""
    out = {}
    for region, m in masks.items():
        n = int(m.sum())
        a = float(img[m].mean(axis=0) @ LUM) if n else float("nan")
        b = float(ref[m].mean(axis=0) @ LUM) if n else float("nan")
        out[region] = (n, a, b)
    return out


def region_param(name, region, known: dict, borderline: dict):
    """The test parameter of a (case, region): a strict xfail where ``known`` says it
    misses #14's 10 %, a non-strict one where ``borderline`` says it is at the edge."""
    key = (name, region)
    if key in known:
        return pytest.param(name, region, marks=pytest.mark.xfail(
            strict=True, reason=f"fast / reference {known[key]} (#14's 10 % not met)"))
    if key in borderline:
        return pytest.param(name, region, marks=pytest.mark.xfail(
            strict=False, reason=f"fast / reference {borderline[key]}, at the 10 % edge"))
    return pytest.param(name, region)


def check_region(entry, region: str) -> None:
    """Skip a region with too few pixels, else assert its fast / reference within 10 %."""
    n, a, b = entry
    if n < MIN_PIXELS:
        pytest.skip(f"{region}: {n} pixels in this view")
    assert a / b == pytest.approx(1.0, abs=TOLERANCE), f"fast / reference {a / b:.3f} ({n} px)"


@functools.cache
def measured(name: str):
    return measure(name, SPP)


@pytest.mark.parametrize("name,region", [region_param(c, r, KNOWN, BORDERLINE)
                                         for c in sorted(CASES) for r in REGIONS])
def test_region_mean_agrees_with_the_reference(name, region):
    check_region(measured(name)[region], region)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("cases", nargs="*", default=sorted(CASES))
    args = ap.parse_args()
    print_table(args.cases, REGIONS, lambda name: measure(name, args.spp, args.device))


def print_table(cases, regions, measure_case) -> None:
    """The README's markdown table: fast / reference (pixels) per case and region."""
    print("| case | " + " | ".join(regions) + " |")
    print("|---|" + "---|" * len(regions))
    for name in cases:
        rows = measure_case(name)
        cells = [f"{a / b:.2f} ({n})" if n >= MIN_PIXELS else f"- ({n})"
                 for n, a, b in (rows[r] for r in regions)]
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
