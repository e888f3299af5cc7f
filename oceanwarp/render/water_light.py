"""The light field inside deep water: a plane-parallel radiative-transfer solve.

A camera under water sees, along every ray, the light the water scatters toward it. In a
horizontally uniform medium lit from above (the sun and the sky refracted in by the
sea's slopes) that light is the scattered radiance field L_s(z, w) of the plane-parallel
problem, a function of the depth z and the propagation direction w alone, and it is
exact along any ray: a ray from depth z toward -w that ends after t metres at depth
z' = z + t w.y gathers

    L_path = L_s(z, w) - exp(-c t) L_s(z', w),

since L_s obeys the transfer equation along every ray with the same source. This module
solves for L_s once per sea and sky, by successive orders of scattering (e.g. Lenoble
1985, Radiative Transfer in Scattering and Absorbing Atmospheres; Mobley 1994, Light
and Water, 9.3):

- The particles' forward peak is truncated at a cone (a delta-M truncation, Wiscombe
  1977, of the "delta-fit" kind, Hu et al. 2000): their Henyey-Greenstein phase
  function is capped at its value CONE_DEG from the forward direction, and the part
  above the cap (the share f of b_p, 0.52-0.67 for g = 0.95-0.967) goes on with the
  light; the capped rest, every angle beyond the cone exact, scatters in the solve.
  Delta-Eddington's f = g^2 with HG(g / (1 + g)) for the rest was tried first: its rest
  back-scatters 1.6x the particles' b_b, and the solve's irradiance reflectance came out
  1.1-1.5x the reference's Monte Carlo. Molecules scatter by 1 + k cos^2 psi (Morel
  1974). Extinction c = a + b_w + (1 - f) b_p. (The peak's own spread of the light about
  each direction is the renderer's glow, `renderer.water_glow`, from `peak_table`.)
- Each channel is solved on its own optical-depth grid tau = c z (geometric, fine under
  the surface, to tau = 29), the directions on a double-Gauss grid in the cosine and a
  trapezoid over the azimuth from the sun's plane (the field is mirror-symmetric about
  it).
- The first order is exact: the beams' single scattering S_1 = omega p(w . w_b) E_b
  exp(-tau / nu_b) toward each direction. Higher orders scatter the discrete field
  (phase matrix rows normalised: energy is conserved exactly) and are transported
  through each layer with the source linear in tau (closed form, so grazing directions
  of any layer thickness are exact).
- The surface reflects the upwelling light back down with the flat sea's Fresnel
  reflectance from inside (total internal reflection beyond the critical angle).
- The output table is the field at the renderer's direction grid: its first order
  evaluated there exactly, higher orders gathered from the discrete field by the same
  phase functions, then transported.

`solve` returns the table; the renderer uploads it and reads it in
`renderer.water_radiance`. The light that enters: `sun_in_water` and `sky_in_water`
(`refracted_beams`: the sea's Gaussian slopes, Smith's shadowing), merged on a grid of
directions (`merge_beams`); the peak's spread of it: `peak_table`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CONE_DEG = 8.0
"""Half angle [deg] of the cone that holds the particles' truncated forward peak."""
TAU_FIRST = 0.002
"""Optical depth of the first layer below the surface [1]."""
TAU_GROWTH = 1.15
"""Ratio of consecutive layer thicknesses [1]."""
TAU_NODES = 56
"""Depth nodes per channel, tau_k = TAU_FIRST (TAU_GROWTH^k - 1) / (TAU_GROWTH - 1)
(to tau = 29; exp(-29) of the light is left below)."""
NU_NODES = 24
"""Gauss-Legendre nodes of the direction cosine per hemisphere (double Gauss: dense near
the horizon and the vertical)."""
PHI_NODES = 25
"""Azimuth nodes in [0, pi] (7.5 degrees apart)."""
SUN_CELL_DEG = 0.5
"""Nadir-angle side of the cells the sun's refracted beams are merged on (`merge_beams`)."""
SKY_CELL_DEG = 1.5
"""... and the sky's."""
MAX_ORDERS = 200
"""Most orders of scattering summed."""
TOLERANCE = 1.0e-5
"""The sum stops when an order adds less than this share of the field so far."""


@dataclass(frozen=True)
class Medium:
    """The scattering water per channel, before delta-M scaling."""

    absorption: np.ndarray
    """a [1/m], (3,)"""
    molecular: np.ndarray
    """b_w [1/m], (3,)"""
    particles: np.ndarray
    """b_p [1/m], (3,)"""
    g: np.ndarray
    """Henyey-Greenstein asymmetry of the particles [1], (3,)"""
    k: float = 0.835
    """Molecular phase function 1 + k cos^2 psi (Morel 1974) [1]"""

    def peak(self) -> np.ndarray:
        """The share f of b_p in the forward peak (`peak_split`), (3,)."""
        return peak_split(self.g)[0]

    def scaled(self):
        """(extinction c [1/m], b_w, b_p (1 - f) [1/m], the cap of HG per channel
        [1/sr]) of the truncated medium."""
        f, cap = peak_split(self.g)
        b_p = self.particles * (1.0 - f)
        return self.absorption + self.molecular + b_p, self.molecular, b_p, cap


def _hg(cos_psi, g):
    x = 1.0 + g * g - 2.0 * g * cos_psi
    return (1.0 - g * g) / (4.0 * math.pi * x * np.sqrt(x))


def peak_split(g) -> tuple[np.ndarray, np.ndarray]:
    """(f, cap) per channel of Henyey-Greenstein phase functions of asymmetry ``g``
    capped at their value ``cap`` [1/sr] CONE_DEG from forward: f = int (p - cap)+ dw,
    the truncated peak's share, in closed form: int_{mu_t}^1 2 pi p dmu =
    (1 - g^2) / (2 g) [1 / (1 - g) - 1 / sqrt(1 + g^2 - 2 g mu_t)] less 2 pi (1 - mu_t)
    cap. g <= 0 (or tiny) has no peak."""
    g = np.atleast_1d(np.asarray(g, dtype=np.float64))
    mu_t = math.cos(math.radians(CONE_DEG))
    cap = _hg(mu_t, g)
    gg = np.maximum(g, 1.0e-6)
    inside = (1.0 - gg * gg) / (2.0 * gg) * (1.0 / (1.0 - gg)
                                             - 1.0 / np.sqrt(1.0 + gg * gg - 2.0 * gg * mu_t))
    f = np.clip(inside - 2.0 * math.pi * (1.0 - mu_t) * cap, 0.0, 1.0)
    peaked = g > 1.0e-3
    return np.where(peaked, f, 0.0), np.where(peaked, cap, np.inf)


def residual_phase(cos_psi, g, f, cap):
    """The capped rest of HG(g) [1/sr], normalised: min(p, cap) / (1 - f)."""
    return np.minimum(_hg(cos_psi, g), cap) / max(1.0 - f, 1.0e-12)


def peak_phase(cos_psi, g, f, cap, order: int = 1):
    """The truncated peak (p - cap)+ / f [1/sr]; for ``order`` n > 1 spread as n of its
    scatterings in a row, by the small-angle rule P_n(psi) = P(psi / sqrt n) / n (the
    variance of n independent small deflections adds up), renormalised on the sphere."""
    spread = math.sqrt(order)
    psi = np.arccos(np.clip(cos_psi, -1.0, 1.0)) / spread
    p = np.maximum(_hg(np.cos(psi), g) - cap, 0.0)
    # Normalised on the sphere by a fine quadrature of the same rule.
    x = np.linspace(0.0, math.radians(CONE_DEG) * spread, 4001)
    q = np.maximum(_hg(np.cos(x / spread), g) - cap, 0.0) * np.sin(x)
    norm = 2.0 * math.pi * float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(x)))
    return p / max(norm, 1.0e-30)


def peak_table(light_dirs, light, g, order: int, sun_dir, zeniths: int, azimuths: int):
    """(zeniths, azimuths, 3) of sum_i P_order(w_i . w) light_i [E0/sr] toward the table
    directions (`solve`'s grid) of light arriving along ``light_dirs`` with irradiance
    ``light`` (N, 3): the light the forward peak spreads about each direction."""
    g = np.asarray(g, dtype=np.float64)
    f, cap = peak_split(g)
    w = table_directions(sun_dir, zeniths, azimuths)
    cos_psi = w @ np.asarray(light_dirs, dtype=np.float64).T
    near = cos_psi > math.cos(min(math.radians(CONE_DEG) * math.sqrt(order), math.pi))
    rows, cols = np.nonzero(near)
    out = np.zeros((w.shape[0], 3))
    for ch in range(3):
        if f[ch] > 0.0 and rows.size:
            p = peak_phase(np.clip(cos_psi[rows, cols], -1.0, 1.0), float(g[ch]), float(f[ch]),
                           float(cap[ch]), order)
            out[:, ch] = np.bincount(rows, p * np.asarray(light, np.float64)[cols, ch],
                                     minlength=w.shape[0])
    return out.reshape(zeniths, azimuths, 3)


def smith_shadowing(l, slope_cov) -> np.ndarray:
    """Smith's G1 = 1 / (1 + Lambda) of light from directions ``l`` (..., 3) (up) over a
    sea of Gaussian slopes (per-axis covariance (var_xx, var_zz, cov_xz)), Lambda the
    renderer's anisotropic Beckmann one (`brdf.beckmann_lambda_aniso`, the slope variance
    in l's azimuth); 0 for l below the horizon."""
    from oceanwarp.render import brdf

    l = np.asarray(l, dtype=np.float64)
    _d, lam = brdf.beckmann_aniso_np(l, np.asarray(slope_cov, dtype=np.float64))
    lam = np.asarray(lam, dtype=np.float64).reshape(l.shape[:-1])
    return np.where(l[..., 1] > 0.0, 1.0 / (1.0 + np.maximum(lam, 0.0)), 0.0)


def refracted_beams(light_dirs, light, ior: float, slope_cov, nodes: int):
    """(directions (N, 3), E_b (N, 3) [E0]): light from directions ``light_dirs`` (K, 3)
    (toward the source, up) of beam irradiance ``light`` (K, 3) refracted into the water
    by the sea's Gaussian slopes (per-axis covariance ``slope_cov`` = (var_xx, var_zz,
    cov_xz), Cox and Munk 1954): for each facet slope m of a nodes x nodes Gauss-Hermite
    product rule, the refracted beam's direction and its irradiance normal to the beam,
    E (l.m)+ (1 - F(l.m)) G1(l) / (m.y mu_w) times the rule's weight -- the flux per
    horizontal area a facet passes (its area per horizontal area is 1 / m.y) over the
    beam's cosine mu_w. G1 is Smith's shadowing by the other waves (`smith_shadowing`):
    without it the facets facing the light intercept l.y (1 + Lambda) of its flux per
    horizontal area (Smith 1967; Walter et al. 2007), 3.75 times for light 1 degree up."""
    from oceanwarp.render import brdf

    x, wgt = np.polynomial.hermite_e.hermegauss(nodes)  # weight exp(-x^2 / 2)
    wgt = wgt / wgt.sum()
    xa, xb = (v.ravel() for v in np.meshgrid(x, x, indexing="ij"))
    wab = np.outer(wgt, wgt).ravel()
    vxx, vzz = (max(float(v), 0.0) for v in slope_cov[:2])
    cxz = float(slope_cov[2])
    l00 = math.sqrt(vxx)
    l10 = cxz / l00 if l00 > 0.0 else 0.0
    l11 = math.sqrt(max(vzz - l10 * l10, 0.0))
    sx, sz = l00 * xa, l10 * xa + l11 * xb
    m = np.stack([-sx, np.ones_like(sx), -sz], axis=-1)
    m /= np.linalg.norm(m, axis=-1, keepdims=True)
    l = np.atleast_2d(np.asarray(light_dirs, dtype=np.float64))
    cos_i = l @ m.T  # (K, F)
    f = brdf.fresnel_dielectric_np(np.clip(cos_i, 0.0, 1.0).ravel(),
                                   np.full(cos_i.size, float(ior))).reshape(cos_i.shape)
    # Snell about m: wt = -l / n + (cos_i / n - cos_t) m.
    cos_t = np.sqrt(np.maximum(1.0 - (1.0 - cos_i**2) / ior**2, 0.0))
    wt = -l[:, None, :] / ior + (cos_i / ior - cos_t)[..., None] * m[None, :, :]
    wt /= np.linalg.norm(wt, axis=-1, keepdims=True)
    ok = (cos_i > 0.0) & (wt[..., 1] < -1e-3)
    flux = wab * cos_i * (1.0 - f) / m[:, 1] * smith_shadowing(l, slope_cov)[:, None]
    e_b = np.where(ok, flux, 0.0) / np.maximum(-wt[..., 1], 1e-3)
    e = np.atleast_2d(np.asarray(light, dtype=np.float64))
    return wt[ok], e_b[ok][:, None] * e[np.nonzero(ok)[0]]


def sun_in_water(sun_dir, sun_irradiance, ior: float, slope_cov, nodes: int = 24):
    """(directions (N, 3), E_b (N, 3) [E0]): the sun refracted into the water by the sea's
    slopes (`refracted_beams` of one light)."""
    return refracted_beams(np.asarray(sun_dir)[None, :], np.asarray(sun_irradiance)[None, :],
                           ior, slope_cov, nodes)


def sky_in_water(radiance_fn, ior: float, slope_cov=None, zeniths: int = 32,
                 azimuths: int = 64, nodes: int = 6):
    """(directions (N, 3), L_w dw_w (N, 3) [E0]): the sky refracted into the water, as
    propagation directions in water (down) and each one's radiance times solid angle (the
    irradiance of a beam). Midpoint rule over the sky's hemisphere; ``radiance_fn`` (N, 3)
    directions -> the sky's radiance (no sun disk).

    A flat surface (``slope_cov`` None or 0): L_w dw_w = (1 - F) L_sky (cos theta_air /
    cos theta_w) dw_air (radiance gains n^2, solid angle shrinks by n^2 cos_air / cos_w),
    all inside Snell's cone. Otherwise every sky direction is refracted by the sea's
    slopes as the sun is (`refracted_beams`, a nodes x nodes rule) and the beams are
    merged on a grid of directions (`merge_beams`): the low sky then also enters outside
    the cone, through the facets tilted toward it (on a flat sea of the default's slopes
    under a 10-degree sun the light seen from under water was 0.59-0.87 of the
    reference's without it, 0.90-0.99 with it)."""
    from oceanwarp.render import brdf

    th = (np.arange(zeniths) + 0.5) * (0.5 * math.pi / zeniths)
    ph = (np.arange(azimuths) + 0.5) * (2.0 * math.pi / azimuths)
    th, ph = np.meshgrid(th, ph, indexing="ij")
    sa, ca = np.sin(th).ravel(), np.cos(th).ravel()
    up = np.stack([sa * np.cos(ph.ravel()), ca, sa * np.sin(ph.ravel())], axis=-1)
    lum = np.asarray(radiance_fn(up), dtype=np.float64).reshape(-1, 3)
    d_omega = sa * (0.5 * math.pi / zeniths) * (2.0 * math.pi / azimuths)
    if slope_cov is not None and float(slope_cov[0]) + float(slope_cov[1]) > 0.0:
        return merge_beams(*refracted_beams(up, lum * d_omega[:, None], ior, slope_cov, nodes),
                           SKY_CELL_DEG)
    cw = np.sqrt(1.0 - (1.0 - ca**2) / ior**2)
    f = brdf.fresnel_dielectric_np(ca, np.full_like(ca, ior))
    wi = np.stack([-up[:, 0] / ior, -cw, -up[:, 2] / ior], axis=-1)
    return wi, lum * ((1.0 - f) * ca / cw * d_omega)[:, None]


def merge_beams(dirs, e_b, cell_deg: float):
    """Beams (directions (N, 3), irradiance normal to each (N, 3)) merged on a grid of
    cells ``cell_deg`` in the nadir angle x 4 ``cell_deg`` in the azimuth: each cell one
    beam along its flux-weighted mean direction carrying its flux (through the
    horizontal), so that the solve's cost does not grow with the rules that made them."""
    dirs = np.asarray(dirs, dtype=np.float64)
    e_b = np.asarray(e_b, dtype=np.float64)
    flux = e_b * np.maximum(-dirs[:, 1], 0.0)[:, None]
    weight = flux.sum(axis=1)
    th = np.degrees(np.arccos(np.clip(-dirs[:, 1], -1.0, 1.0)))
    ph = np.degrees(np.arctan2(dirs[:, 2], dirs[:, 0])) % 360.0
    azimuth_deg = 4.0 * cell_deg
    cells = int(math.ceil(360.0 / azimuth_deg))
    key = np.floor(th / cell_deg).astype(np.int64) * cells + np.floor(ph / azimuth_deg).astype(
        np.int64)
    _u, inv = np.unique(key, return_inverse=True)
    total = np.stack([np.bincount(inv, flux[:, c]) for c in range(3)], axis=-1)
    mean = np.stack([np.bincount(inv, weight * dirs[:, c]) for c in range(3)], axis=-1)
    norm = np.linalg.norm(mean, axis=-1, keepdims=True)
    ok = (norm[:, 0] > 0.0) & (mean[:, 1] < 0.0)
    d = mean[ok] / norm[ok]
    return d, total[ok] / np.maximum(-d[:, 1:2], 1.0e-4)


def _sun_horizontal(sun_dir) -> np.ndarray:
    """The refracted sun's horizontal propagation (x, z), the tables' azimuth 0."""
    s = np.asarray(sun_dir, dtype=np.float64)
    h = np.array([-s[0], -s[2]])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([1.0, 0.0])


def table_directions(sun_dir, zeniths: int, azimuths: int) -> np.ndarray:
    """(zeniths * azimuths, 3) unit propagation directions of the tables' grid."""
    theta = np.linspace(0.0, math.pi, zeniths)
    phi = np.linspace(0.0, math.pi, azimuths)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    return _directions(np.cos(tt).ravel(), pp.ravel(), _sun_horizontal(sun_dir))


def tau_grid() -> np.ndarray:
    """The optical-depth nodes [1] (TAU_NODES,), 0 first."""
    k = np.arange(TAU_NODES, dtype=np.float64)
    return TAU_FIRST * (TAU_GROWTH**k - 1.0) / (TAU_GROWTH - 1.0)


def _phase(cos_psi, b_w, b_p, g, k, f, cap):
    """Scattering coefficient times phase [1/(m sr)] of one channel of the truncated
    medium (b_p its particles' rest, (1 - f) of theirs)."""
    p_w = 3.0 * (1.0 + k * cos_psi**2) / (4.0 * math.pi * (3.0 + k))
    if b_p <= 0.0:
        return b_w * p_w
    return b_w * p_w + b_p * residual_phase(cos_psi, g, f, cap)


def _directions(wy, phi, sun_h):
    """Unit vectors of cosine ``wy`` (up positive) and azimuth ``phi`` from ``sun_h``."""
    hr = np.sqrt(np.maximum(1.0 - wy * wy, 0.0))
    cx = np.cos(phi) * sun_h[0] - np.sin(phi) * sun_h[1]
    cz = np.cos(phi) * sun_h[1] + np.sin(phi) * sun_h[0]
    return np.stack([hr * cx, wy, hr * cz], axis=-1)


def _node_grid():
    """(w.y (M,), azimuth (M,), solid-angle weight (M,)) of the solver's directions."""
    x, wx = np.polynomial.legendre.leggauss(NU_NODES)
    nu = 0.5 * (x + 1.0)  # (0, 1)
    wn = 0.5 * wx
    wy = np.concatenate([nu, -nu])
    wny = np.concatenate([wn, wn])
    phi = np.linspace(0.0, math.pi, PHI_NODES)
    wphi = np.full(PHI_NODES, math.pi / (PHI_NODES - 1))
    wphi[[0, -1]] *= 0.5
    wy, phi = np.meshgrid(wy, phi, indexing="ij")
    wgt = np.outer(wny, 2.0 * wphi)  # each node stands for +phi and -phi
    return wy.ravel(), phi.ravel(), wgt.ravel()


def _fresnel_inside(cos_up, ior):
    """Reflectance from inside the water of light meeting a flat surface at cosine
    ``cos_up`` (1 beyond the critical angle)."""
    from oceanwarp.render import brdf

    return brdf.fresnel_dielectric_np(-np.asarray(cos_up, np.float64),
                                      np.full(np.shape(cos_up), float(ior)))


def _transport(s, wy, dtau, surface=None, bottom=None):
    """The radiance (T, M) of the source per optical depth ``s`` (T, M), linear in tau
    between nodes, toward directions of cosine ``wy`` (M,) (up > 0): upward light from
    the bottom, where it starts as ``bottom`` (a seabed's radiance) or, without one, as
    the last node's source (the sea goes on below); downward light from the surface,
    where it starts as ``surface(L_up at tau 0)`` (M,) or 0."""
    nt = s.shape[0]
    nu = np.maximum(np.abs(wy), 1.0e-9)
    x = dtau[:, None] / nu[None, :]  # (T-1, M)
    a = np.exp(-x)
    small = x < 1.0e-4
    w1 = np.where(small, 0.5 * x, (1.0 - (1.0 + x) * a) / np.where(small, 1.0, x))
    w2 = 1.0 - a - w1  # weight of the source at the far end of the layer (arrival)
    out = np.zeros_like(s)
    up = wy > 0.0
    down = ~up
    # Upward light arrives at node k from k + 1 (below); the bottom node sees its source.
    out[-1, up] = s[-1, up] if bottom is None else bottom
    for k in range(nt - 2, -1, -1):
        out[k, up] = a[k, up] * out[k + 1, up] + w1[k, up] * s[k + 1, up] + w2[k, up] * s[k, up]
    if surface is not None:
        out[0, down] = surface(out[0])[down]
    for k in range(nt - 1):
        out[k + 1, down] = (a[k, down] * out[k, down] + w1[k, down] * s[k, down]
                            + w2[k, down] * s[k + 1, down])
    level = np.abs(wy) < 1.0e-9  # horizontal light: the local source at every depth
    out[:, level] = s[:, level]
    return out


def _mirror_index():
    """Index of the node of the opposite cosine and the same azimuth, for each node
    (`_node_grid`'s order: cosines nu then -nu, the azimuths fastest)."""
    r, p = np.divmod(np.arange(2 * NU_NODES * PHI_NODES), PHI_NODES)
    return ((r + NU_NODES) % (2 * NU_NODES)) * PHI_NODES + p


def channel_grid(extinction, depth: float | None) -> np.ndarray:
    """Each channel's stretch of `tau_grid` (3,): 1 for the deep sea; with a seabed
    ``depth`` metres down, the grid scaled so that its last node lies on the bed (where
    c z is less than the grid's depth)."""
    c = np.asarray(extinction, dtype=np.float64)
    if depth is None or not math.isfinite(depth) or depth <= 0.0:
        return np.ones(3)
    return np.minimum(c * depth / tau_grid()[-1], 1.0)


def solve(medium: Medium, ior: float, beams, sun_dir, zeniths: int, azimuths: int,
          depth: float | None = None, albedo=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The scattered radiance L_s [E0/sr] (TAU_NODES, zeniths, azimuths, 3) at each
    channel's optical depths `tau_grid` (depth z = tau / c of the channel, c from
    `Medium.scaled`) toward the renderer's table directions (angle from the zenith of the
    propagation direction uniform in [0, pi], azimuth from the refracted sun's
    horizontal propagation uniform in [0, pi]).

    ``beams``: (directions (N, 3) of propagation, down; irradiance normal to each (N, 3)
    [E0]): the sun and the sky as they enter the water. ``depth`` [m] (None: endless):
    a Lambertian seabed of ``albedo`` there, each channel's grid stretched onto it
    (`channel_grid`; tau_k = stretch x `tau_grid`); the bed sends albedo / pi of the
    downwelling irradiance back up, each order's feeding the next."""
    dirs = np.asarray(beams[0], dtype=np.float64)
    e_b = np.asarray(beams[1], dtype=np.float64)
    nu_b = np.maximum(-dirs[:, 1], 1.0e-4)
    sun_h = _sun_horizontal(sun_dir)

    ny, nphi, nw = _node_grid()
    nodes = _directions(ny, nphi, sun_h)
    mirror_nodes = _mirror_index()
    f_nodes = _fresnel_inside(ny, ior)

    table_dirs = table_directions(sun_dir, zeniths, azimuths)
    ty = table_dirs[:, 1]
    t_mirror = (np.arange(zeniths)[::-1, None] * azimuths + np.arange(azimuths)[None, :]).ravel()
    f_table = _fresnel_inside(ty, ior)

    c, b_w, b_p, cap = medium.scaled()
    f = medium.peak()
    stretch = channel_grid(c, depth)
    bed = depth is not None and math.isfinite(depth) and depth > 0.0
    down_n = np.where(ny < 0.0, -ny * nw, 0.0)  # the nodes' weights of E_d
    out = np.zeros((TAU_NODES, zeniths * azimuths, 3))
    # The node-to-node phase matrix over both mirror azimuths of each source node.
    cos_nn = np.clip(nodes @ nodes.T, -1.0, 1.0)
    # The mirror image of a node about the sun's plane: azimuth -phi.
    flip = _directions(ny, -nphi, sun_h)
    cos_nf = np.clip(nodes @ flip.T, -1.0, 1.0)
    cos_tn = np.clip(table_dirs @ nodes.T, -1.0, 1.0)
    cos_tf = np.clip(table_dirs @ flip.T, -1.0, 1.0)
    half = 0.5 * nw  # each node's weight shared by its two mirror images
    for ch in range(3):
        if c[ch] <= 0.0:
            continue
        tau = tau_grid() * stretch[ch]
        dtau = np.diff(tau)
        decay = np.exp(-tau[:, None] / nu_b[None, :])  # (T, N)
        # The seabed's radiance up for a downwelling irradiance E there (0 without a bed).
        rho = float(albedo[ch]) / math.pi if bed and stretch[ch] < 1.0 else 0.0
        direct_bed = float(decay[-1] @ (e_b[:, ch] * nu_b))  # the beams that reach it
        args = (float(b_w[ch]), float(b_p[ch]), float(medium.g[ch]), float(medium.k),
                float(f[ch]), float(cap[ch]))
        scat = float(b_w[ch] + b_p[ch])
        if scat <= 0.0 and rho == 0.0:
            continue
        # Scattering source per optical depth of the beams, at the nodes and the table.
        src_n = (_phase(np.clip(nodes @ dirs.T, -1.0, 1.0), *args) * e_b[:, ch]) @ decay.T
        src_t = (_phase(np.clip(table_dirs @ dirs.T, -1.0, 1.0), *args) * e_b[:, ch]) @ decay.T
        s1 = src_n.T / c[ch]  # (T, M)
        pm = (_phase(cos_nn, *args) + _phase(cos_nf, *args)) * half[None, :]
        pm *= (scat / c[ch]) / np.maximum(pm.sum(axis=1, keepdims=True), 1e-30)
        pt = (_phase(cos_tn, *args) + _phase(cos_tf, *args)) * half[None, :]
        pt *= (scat / c[ch]) / np.maximum(pt.sum(axis=1, keepdims=True), 1e-30)

        def reflect_nodes(l0):
            return f_nodes * l0[mirror_nodes]

        total = np.zeros_like(s1)
        order = _transport(s1, ny, dtau, reflect_nodes, rho * direct_bed if rho else None)
        total += order
        for _ in range(MAX_ORDERS):
            # The bed returns this order's downwelling light as the next order's.
            up = rho * float(order[-1] @ down_n) if rho else None
            order = _transport(order @ pm.T, ny, dtau, reflect_nodes, up)
            total += order
            if order.max() <= TOLERANCE * max(total.max(), 1e-30):
                break
        source = src_t.T / c[ch] + total @ pt.T  # (T, table directions)
        # The table's downward light at the surface: the table's own upwelling, reflected;
        # its upward light at the bed: the bed's, of every order's downwelling light.
        up = rho * (direct_bed + float(total[-1] @ down_n)) if rho else None
        out[:, :, ch] = _transport(source, ty, dtau, lambda l0: f_table * l0[t_mirror], up)
    return out.reshape(TAU_NODES, zeniths, azimuths, 3)


def table_fluxes(table) -> tuple[np.ndarray, np.ndarray]:
    """(E_d, E_u) [E0] (TAU_NODES, 3) of the scattered field of a `solve` table: its
    radiance over the downward and the upward hemisphere times the cosine (trapezoid over
    the table's angles, both mirror azimuths)."""
    table = np.asarray(table, dtype=np.float64)
    _nt, ne, na, _ = table.shape
    th = np.linspace(0.0, math.pi, ne)
    ph = np.linspace(0.0, math.pi, na)
    wth = np.full(ne, th[1] - th[0])
    wth[[0, -1]] *= 0.5
    wph = np.full(na, ph[1] - ph[0])
    wph[[0, -1]] *= 0.5
    mu = np.cos(th)
    weight = 2.0 * (wth * np.abs(mu) * np.sin(th))[:, None] * wph[None, :]
    down = np.einsum("ij,kijc->kc", weight * (mu < -1e-9)[:, None], table)
    up = np.einsum("ij,kijc->kc", weight * (mu > 1e-9)[:, None], table)
    return down, up


def downwelling_irradiance(table, beams, medium: Medium, depth: float | None = None,
                           ) -> np.ndarray:
    """E_d [E0] (TAU_NODES, 3) on the horizontal at each channel's optical depths: the
    beams that went in, decaying along their paths (exp(-tau / nu_b); the truncated peak
    goes on with them), plus the scattered field of ``table`` (`solve`) over the downward
    hemisphere (`table_fluxes`); ``depth`` as `solve`'s."""
    dirs = np.asarray(beams[0], dtype=np.float64)
    e_b = np.asarray(beams[1], dtype=np.float64)
    nu_b = np.maximum(-dirs[:, 1], 1.0e-4)
    stretch = channel_grid(medium.scaled()[0], depth)
    direct = np.stack([np.exp(-tau_grid()[:, None] * stretch[ch] / nu_b[None, :])
                       @ (e_b[:, ch] * nu_b) for ch in range(3)], axis=-1)  # (T, 3)
    return direct + table_fluxes(table)[0]
