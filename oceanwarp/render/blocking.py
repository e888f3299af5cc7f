"""The far sea's reflected rays blocked by the next crest: a per-view-elevation table (#14).

Where the footprint holds the resolved waves, the shading reflects the sky through one
Beckmann lobe of the whole slope variance (`lobes`), and its height-correlated Smith G2
masks the reflected direction as if heights and slopes were uncorrelated. The real
displaced surface blocks more: at a view 0.4 deg below the horizon, 800 m out, 14 % of
the first reflections (the low ones, ~4 deg, mirroring the bright horizon sky, 25 % of
the reflected light) meet the next crest, where Smith keeps 93 % (tests/
test_fast_vs_reference.py, ``HORIZON_GAP``); in a choppy sea (storm) the visible faces
also lean further toward the eye than the spectrum's Gaussian predicts.

Both are measured once per `Renderer` and spectrum (the statistics are stationary) from
the frame's own displaced surface, on 1-D transects along the camera's view azimuth
(`sampling.surface_at`: heights and exact normals of every cascade):

- a view ray at elevation e_v comes from far upstream; a sample is visible where
  h + s tan(e_v) reaches a new running maximum, its weight the rise of that maximum
  (the projected height it shows the eye; `visible_weights`);
- its mirror direction r about the exact normal is blocked when its slope along the
  transect r.y / (r . f) is below the downrange horizon, the steepest rise
  max_s (h(s + ds) - h(s)) / ds within `REACH` (`downrange_horizon`); 2-D in the
  transect's vertical plane;
- an unblocked ray sees the sky through the lobe of the slopes finer than the samples
  (`lobes.reflected_sky`); a blocked one sees the sea, estimated as the mean rough sea
  seen at the same grazing geometry: the up-normal lobe of the whole slope variance
  viewed at r's elevation, which reflects the sky toward r times its albedo (one
  inter-reflection, the far sea's dark body left out).

``ratio[j]`` (RGB) = keep x min(lean, 1): keep the weighted mean of that over the visible
samples over the same without blocking (the blocking and its inter-reflection), lean
the latter over what the fast path gives for the same view far away (the up-normal lobe
of the whole slope variance; the storm's visible faces leaning toward the eye: 0.59 at
0.23 deg, 0.75 at 2 deg). Lean above 1 is not applied: measured 1.2-1.3 at 8-20 deg
views, where the fast path (the footprint there leaves about half the slope variance
to the lobe) already agreed with the reference (foreground 0.94-1.02, body 0.97-1.06),
and applying it made the body 5-14 % too bright; the lobe's error at full roughness is
not linear in that share, so it is left out (not understood).
`shade_water` multiplies its reflected sky by 1 + u^4 (ratio(v.y) - 1), u the fraction
of the slope variance that the footprint leaves to the lobe (1 far away, where the lobe
stands for the resolved waves; 0 near, where the shading normal holds them), and, for
the waves the shading normal holds, by Smith's height-dependent masking of the mirror
ray (`renderer._sea_blocking`). The table is over mu = v.y, uniform in sqrt(mu /
`MU_MAX`) (`BLOCK_ENTRIES`), clamped beyond.
The u^4 weight is measured, not derived: a table over mu and u of the same mean over what
the shading gives at each footprint on the transects (the field pyramid's filtered
normals, the lobe of the slopes above the cut; lean unclipped) made mid sea, foreground
and body 1.05-1.10 of the reference in every view of tests/test_fast_vs_reference.py;
u^2, measured before the resolved waves' masking existed, then took 4-6 % too much in the
storm's mid sea and the away foreground (0.90 / 0.90 against 0.93 / 0.92 with u^4). The
across view's far sea at 1.12 was the horizon footprints, not this table
(`camera.horizon_split_in_pixel`).
tests/test_blocking.py holds `blocked_fraction` to a brute-force ray cast on a sinusoid.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

BLOCK_ENTRIES = 16
"""Entries of the table in mu = v.y."""
MU_MAX = 0.5
"""Largest view elevation's sine the table holds (30 deg); steeper views read the last [1]."""
MU_MIN = 0.004
"""Smallest view elevation's sine measured (0.23 deg); grazier views read it [1]."""
TRANSECTS = 16
"""Transects of the surface (spread across the view azimuth)."""
SPACING = 0.05
"""Sample spacing of the measured part of a transect [m]. Coarser than the finest texel
(3 cm in the default sea), so the samples miss which ripples face the eye: against eye
rays cast on the same lines of the default sea (their first hits, exact normals, the
reflected rays marched in 3-D) the transects block 0.137 / 0.127 of the mirror rays at
2 / 5 deg views where the ray cast blocks 0.083 / 0.080 (0.095 / 0.087 judged in the
line's plane; 1 cm samples give 0.098 / 0.097). At 1 cm the region means of
tests/test_fast_vs_reference.py move by at most 0.01 and the build takes 1.7 s instead
of 0.3 s on two shared cores, so it stays at 5 cm."""
MEASURE = 60.0
"""Length of each transect's measured part [m]."""
REACH = 30.0
"""How far downrange a reflected ray is followed [m]."""
WARMUP = 400.0
"""Upstream length over which the view rays' shadowing builds up [m] (coarse)."""
WARMUP_SPACING = 0.5
"""Sample spacing of the upstream part [m]."""


def visible_weights(s: np.ndarray, h: np.ndarray, tan_v: float) -> np.ndarray:
    """Projected visible weight of each sample of profiles ``h`` [m] at positions ``s``
    [m] (last axis, increasing downrange) seen by rays from far upstream descending at
    slope ``tan_v``: the rise of the running maximum of h + s tan_v (0 where hidden),
    each step's rise shared by its two samples."""
    g = h + s * tan_v
    m = np.maximum.accumulate(g, axis=-1)
    rise = np.diff(m, axis=-1)
    # The rise between two samples is shared by both (trapezoid): given to the later one
    # alone, the visible points sit half a sample higher (measured on a sinusoid at 1 deg
    # view and 1 cm samples: 0.016 too few blocked).
    w = np.zeros_like(m)
    w[..., 1:] += 0.5 * rise
    w[..., :-1] += 0.5 * rise
    return w


def downrange_horizon(h: np.ndarray, ds: float, steps: int) -> np.ndarray:
    """Tangent of the steepest rise from each sample to those within ``steps`` samples
    downrange: max_k (h[j + k] - h[j]) / (k ds); -inf past the end of the profile."""
    n = h.shape[-1]
    out = np.full(h.shape, -np.inf, dtype=np.float64)
    for k in range(1, min(steps, n - 1) + 1):
        rise = (h[..., k:] - h[..., :-k]) / (k * ds)
        np.maximum(out[..., :-k], rise, out=out[..., :-k])
    return out


def blocked_fraction(h: np.ndarray, ds: float, tan_v: float, tan_r: np.ndarray,
                     steps: int, lo: int, hi: int) -> float:
    """Weighted fraction of the visible samples lo..hi of profiles ``h`` (spacing ``ds``)
    whose reflected rays, rising at slope ``tan_r`` (per sample) downrange, meet the
    surface within ``steps`` samples."""
    s = np.arange(h.shape[-1]) * ds
    w = visible_weights(s, h, tan_v)[..., lo:hi]
    horizon = downrange_horizon(h, ds, steps)[..., lo:hi]
    blocked = np.broadcast_to(tan_r, h.shape)[..., lo:hi] < horizon
    return float((w * blocked).sum() / max(w.sum(), 1e-30))


def _transects(frame, forward: np.ndarray, transects: int):
    """Positions along, heights and normals of the transects: (s, h, n, first fine)."""
    from oceanwarp.ocean import sampling

    f = np.array([forward[0], 0.0, forward[2]], dtype=np.float64)
    f /= max(np.linalg.norm(f), 1e-12)
    side = np.array([-f[2], 0.0, f[0]])
    coarse = np.arange(0.0, WARMUP, WARMUP_SPACING)
    fine = WARMUP + np.arange(0.0, MEASURE + REACH, SPACING)
    s = np.concatenate([coarse, fine])
    offsets = (np.arange(transects) + 0.5) * (max(frame.patch_sizes) / transects)
    pts = offsets[:, None, None] * side + s[None, :, None] * f
    h, n = sampling.surface_at(frame, pts[..., 0], pts[..., 2])
    return s, h.astype(np.float64), n.astype(np.float64), coarse.size, f


def mu_grid(entries: int = BLOCK_ENTRIES) -> np.ndarray:
    """The table's view elevations' sines: MU_MAX (j / (entries - 1))^2, at least MU_MIN."""
    x = np.arange(entries) / (entries - 1)
    return np.maximum(MU_MAX * x * x, MU_MIN)


def build_blocking_table(frame, lt, eta: float, forward, cov_fine, cov_total,
                         device="cpu", *, entries: int = BLOCK_ENTRIES,
                         transects: int = TRANSECTS) -> np.ndarray:
    """``ratio[j]`` (entries x 3, float32; module docstring) for the camera's horizontal
    view direction ``forward``, the lobe tables ``lt``, the slope covariance
    (var_xx, var_zz, cov_xz) finer than the transects' samples ``cov_fine`` and of the
    whole spectrum ``cov_total`` (both with the water's own roughness)."""
    from oceanwarp.render import lobes

    s, h, n, first, f = _transects(frame, np.asarray(forward, np.float64), transects)
    steps = int(round(REACH / SPACING))
    end = s.size - steps
    horizon = downrange_horizon(h[:, first:], SPACING, steps)[:, : end - first]
    up = np.array([0.0, 1.0, 0.0])
    out = np.ones((entries, 3), dtype=np.float32)
    for j, mu in enumerate(mu_grid(entries)):
        c = math.sqrt(1.0 - mu * mu)
        v = np.array([-f[0] * c, mu, -f[2] * c])
        w = visible_weights(s, h, mu / c)[:, first:end]
        sel = w > 0.0
        if not sel.any():
            continue
        nn = n[:, first:end][sel]
        ww = w[sel]
        r = 2.0 * (nn @ v)[:, None] * nn - v
        along = r @ f
        tan_r = np.where(along > 1e-9, r[:, 1] / np.maximum(along, 1e-9), np.inf)
        blocked = (tan_r < horizon[sel]) | (r[:, 1] < 0.0)
        env, alb = lobes.reflected_sky_np(lt, nn, v, cov_fine, eta, device=device)
        # What a blocked ray sees: the rough sea at r's grazing elevation, which mirrors
        # the sky toward r (the up-normal lobe of the whole slope variance, its albedo).
        rh = np.hypot(r[:, 0], r[:, 2])
        el = np.clip(r[:, 1], 1e-3, None)
        vs = np.stack([-r[:, 0], el, -r[:, 2]], axis=-1)
        vs /= np.linalg.norm(vs, axis=-1, keepdims=True)
        vs = np.where((rh > 1e-9)[:, None], vs, up)
        sea = np.zeros_like(env)
        if blocked.any():
            sea_env, _ = lobes.reflected_sky_np(lt, up, vs[blocked], cov_total, eta,
                                                device=device)
            sea[blocked] = alb[blocked, None] * sea_env
        got = np.where(blocked[:, None], sea, env)
        mean = (got * ww[:, None]).sum(axis=0) / ww.sum()
        fast, _ = lobes.reflected_sky_np(lt, up, v, cov_total, eta, device=device)
        fast = np.asarray(fast, np.float64).reshape(3)
        exact = (env * ww[:, None]).sum(axis=0) / ww.sum()
        keep = np.where(exact > 1e-12, mean / np.maximum(exact, 1e-12), 1.0)
        lean = np.where(fast > 1e-12, exact / np.maximum(fast, 1e-12), 1.0)
        out[j] = keep * np.minimum(lean, 1.0)
    return out


MU_MAX_W = wp.constant(MU_MAX)


@wp.func
def blocking_ratio(table: wp.array(dtype=wp.vec3), mu: float) -> wp.vec3:
    """``ratio`` at view elevation sine ``mu`` (linear in sqrt(mu / MU_MAX)); 1 without a
    table."""
    m = table.shape[0]
    if m == 0:
        return wp.vec3(1.0)
    if m == 1:
        return table[0]
    x = wp.sqrt(wp.clamp(mu / MU_MAX_W, 0.0, 1.0)) * float(m - 1)
    i = wp.min(int(x), m - 2)
    return wp.lerp(table[i], table[i + 1], x - float(i))



@wp.kernel
def _ratio_kernel(table: wp.array(dtype=wp.vec3), mu: wp.array(dtype=float),
                  out: wp.array(dtype=wp.vec3)):
    t = wp.tid()
    out[t] = blocking_ratio(table, mu[t])


def blocking_ratio_np(table: np.ndarray, mu, device="cpu") -> np.ndarray:
    """`blocking_ratio` elementwise."""
    mu = np.asarray(mu, np.float32)
    out = wp.empty(mu.size, dtype=wp.vec3, device=device)
    if mu.size:
        wp.launch(_ratio_kernel, dim=mu.size,
                  inputs=[wp.array(np.asarray(table, np.float32), dtype=wp.vec3, device=device),
                          wp.array(mu.reshape(-1), dtype=float, device=device), out],
                  device=device)
    return out.numpy().reshape(*mu.shape, 3)


__all__ = ["BLOCK_ENTRIES", "MU_MAX", "blocked_fraction", "blocking_ratio",
           "blocking_ratio_np", "build_blocking_table", "downrange_horizon", "mu_grid",
           "visible_weights"]
