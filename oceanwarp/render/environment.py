"""The environment: the one interface through which everything reads the sky and the sun.

`Environment.from_config(cfg, device)` builds, once per configuration, what the
renderer (`renderer`, `passes`), the reference integrator and the USD shot exporter
need of the sky, whatever its model (``sky.model``):

- ``params``: the `sky.SkyParams` struct the kernels use for the sun disk (direction,
  disk colour, angular radius, limb darkening) and, for the Preetham model, its sky;
- ``table``: the sky radiance (no sun disk) over the upper hemisphere as a
  hemi-octahedral table (`sky_table_direction`, `sky_lookup`), what primary rays that
  leave the scene and the reflection on the water read per pixel;
- ``sun_dir``, ``sun_irradiance`` [E0], ``sun_angular_radius`` [rad] and
  ``sky_irradiance`` [E0] (the sky's irradiance on a horizontal surface) on the host;
- ``aerial``: the air between the eye and what it sees, an `AerialPerspective` table
  over (distance, elevation, azimuth from the sun) that kernels read with
  `aerial_apply` / `aerial_lookup` (the beauty's ``_fog`` and the ``fog`` pass);
- ``radiance_np(dirs)``: the sky radiance in any direction (what the table holds),
  ``latlong(w, h)``: the sky as a latitude-longitude image (the ``oceanwarp sky`` HDRI),
  ``hdri_metadata()``: what a DCC tool needs to place that image and its sun.

Models (``sky.model``): ``physical`` fills the tables from `atmosphere` (spectral
Rayleigh, Mie and ozone with multiple scattering, Hillaire 2020) for the eye's altitude
(``sky.altitude`` + the camera's height); below the horizon `radiance_np` is the sunlit
ground through the air. ``preetham`` is `sky`'s analytic fit, its aerial perspective the
grey fog exp(-``sky.fog_density`` t) toward the horizon colour. Rays that leave the
scene pointing down see `below_horizon` (the table's horizon, darkened with depth) for
both.

Units: as `sky` -- irradiance 1.0 = E0, the extraterrestrial solar illuminance
(128 klx), radiance in E0 per steradian, linear sRGB. Directions: Y up, azimuth from
+X toward +Z.

Latitude-longitude layout (`latlong`): row i is centred on the polar angle
theta = (i + 0.5) pi / H from the zenith (row 0 next to the zenith, the horizon between
rows H/2 - 1 and H/2, the last row next to the nadir); column j on the azimuth
phi = -180 + (j + 0.5) 360 / W degrees (column 0's left edge looks toward -X, and the
azimuth grows toward +Z). Converted to a Z-up world as (x, y, z) -> (x, -z, y) -- the
usual Y-up to Z-up rotation, which `pipeline/usd` applies with ``--up-axis Z`` -- this is
the layout of Blender's equirectangular environment texture (u = 0.5 toward +X).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from oceanwarp.render import sky
from oceanwarp.schema import Config
from oceanwarp.util.trig import acos_poly, asin_poly

wp.set_module_options({"enable_backward": False})

SKY_TABLE = 128
"""Texels per side of the hemi-octahedral sky radiance table."""
SKY_IRRADIANCE_SAMPLES = 32
"""Zenith x azimuth samples (squared) of the sky irradiance integral."""
LATLONG_AZIMUTH0_DEG = -180.0
"""Azimuth of the left edge of a latlong image's column 0 [deg] (the -X direction)."""
AERIAL_SHAPE = (64, 32, 16)
"""Aerial-perspective table: (distance slices, elevations, azimuths from the sun)."""
AERIAL_HALF_M = 5000.0
"""Distance of the aerial-perspective table's middle slice [m] (t = half u / (1 - u))."""
AERIAL_MAX_M = 1.2e6
"""Distance of its last slice [m]: beyond the sea-level ray's exit from the atmosphere
(sqrt(2 R H) = 1130 km), so the far sea's haze meets the sky at the horizon."""
SKY_VIEW_SHAPE = (256, 128)
"""(elevations, azimuths from the sun) of the sky-view table behind `latlong`."""


@wp.struct
class AerialPerspective:
    """Aerial perspective as a table over (distance, elevation, azimuth from the sun)."""

    inscatter: wp.array3d(dtype=wp.vec3)  # radiance the air adds [E0/sr]
    transmittance: wp.array3d(dtype=wp.vec3)  # [1]
    half: float  # distance of u = 1/2 [m]
    u_max: float  # u of the last slice
    sun_h: wp.vec3  # horizontal unit vector toward the sun's azimuth
    enabled: int


# ----------------------------------------------------------------------------- device


@wp.func
def sky_table_direction(u: float, v: float):
    """Unit direction of hemi-octahedral table coordinates (u, v) in [-1, 1]^2 (y >= 0)."""
    px = 0.5 * (u + v)
    pz = 0.5 * (u - v)
    py = 1.0 - wp.abs(px) - wp.abs(pz)
    return wp.normalize(wp.vec3(px, wp.max(py, 0.0), pz))


@wp.func
def sky_lookup(table: wp.array2d(dtype=wp.vec3), d: wp.vec3):
    """Bilinear sky radiance toward ``d`` (mirrored above the horizon) from the table.

    The hemi-octahedral map needs no trigonometry: p = (d.x, d.z) / |d|_1 lies in the
    diamond |p.x| + |p.z| <= 1, which (u, v) = (p.x + p.z, p.x - p.z) turns into the
    square; its edges are the horizon.
    """
    m = table.shape[0]
    s = wp.abs(d[0]) + wp.abs(d[1]) + wp.abs(d[2])
    px = d[0] / s
    pz = d[2] / s
    scale = 0.5 * float(m - 1)
    x = wp.clamp((px + pz + 1.0) * scale, 0.0, float(m - 1))
    y = wp.clamp((px - pz + 1.0) * scale, 0.0, float(m - 1))
    i0 = wp.min(int(x), m - 2)
    j0 = wp.min(int(y), m - 2)
    fx = x - float(i0)
    fy = y - float(j0)
    top = wp.lerp(table[j0, i0], table[j0, i0 + 1], fx)
    bottom = wp.lerp(table[j0 + 1, i0], table[j0 + 1, i0 + 1], fx)
    return wp.lerp(top, bottom, fy)


@wp.func
def below_horizon(table: wp.array2d(dtype=wp.vec3), params: sky.SkyParams, d: wp.vec3):
    """A ray that leaves the scene pointing down (d.y < 0): the sky's horizon colour at
    its azimuth, darkened toward ``below_horizon_factor`` with depth (either model)."""
    hl = wp.sqrt(d[0] * d[0] + d[2] * d[2])
    h = wp.vec3(1.0, 0.0, 0.0)
    if hl > 1.0e-6:
        h = wp.vec3(d[0] / hl, 0.0, d[2] / hl)
    f = params.below_horizon_factor
    darken = f + (1.0 - f) * wp.exp(d[1] / wp.max(params.below_horizon_width, 1.0e-6))
    return sky_lookup(table, h) * darken


@wp.func
def aerial_direction(ap: AerialPerspective, j: int, k: int, ne: int, na: int):
    """World direction of the table's elevation j and azimuth-from-the-sun k nodes:
    elevation sign(x) x^2 pi / 2 for x in [-1, 1] (dense near the horizon)."""
    x = 2.0 * float(j) / float(ne - 1) - 1.0
    el = wp.sign(x) * x * x * (0.5 * wp.pi)
    az = wp.pi * float(k) / float(na - 1)
    side = wp.vec3(-ap.sun_h[2], 0.0, ap.sun_h[0])
    h = ap.sun_h * wp.cos(az) + side * wp.sin(az)
    return wp.vec3(h[0] * wp.cos(el), wp.sin(el), h[2] * wp.cos(el))


@wp.func(inline=True)
def aerial_lookup(ap: AerialPerspective, d: wp.vec3, t: float):
    """(in-scattered radiance, transmittance) of the air over distance t along d."""
    slices = ap.inscatter.shape[0]
    ne = ap.inscatter.shape[1]
    na = ap.inscatter.shape[2]
    el = asin_poly(d[1]) / (0.5 * wp.pi)
    x = wp.sign(el) * wp.sqrt(wp.abs(el))
    fj = (0.5 * x + 0.5) * float(ne - 1)
    hl = wp.sqrt(d[0] * d[0] + d[2] * d[2])
    c = wp.float32(1.0)
    if hl > 1.0e-6:
        c = wp.clamp((d[0] * ap.sun_h[0] + d[2] * ap.sun_h[2]) / hl, -1.0, 1.0)
    fk = acos_poly(c) / wp.pi * float(na - 1)
    u = t / (t + ap.half)
    fs = wp.clamp(u / ap.u_max, 0.0, 1.0) * float(slices - 1)
    s0 = wp.min(int(fs), slices - 2)
    j0 = wp.clamp(int(fj), 0, ne - 2)
    k0 = wp.clamp(int(fk), 0, na - 2)
    ws = fs - float(s0)
    wj = wp.clamp(fj - float(j0), 0.0, 1.0)
    wk = wp.clamp(fk - float(k0), 0.0, 1.0)
    ins = wp.vec3(0.0)
    tr = wp.vec3(0.0)
    for a in range(2):
        for b in range(2):
            for e in range(2):
                w = wp.where(a == 0, 1.0 - ws, ws) * wp.where(b == 0, 1.0 - wj, wj) * wp.where(
                    e == 0, 1.0 - wk, wk)
                ins = ins + ap.inscatter[s0 + a, j0 + b, k0 + e] * w
                tr = tr + ap.transmittance[s0 + a, j0 + b, k0 + e] * w
    return ins, tr


@wp.func(inline=True)
def aerial_apply(ap: AerialPerspective, color: wp.vec3, d: wp.vec3, t: float):
    """``color`` seen through t metres of air along d: color T + in-scattering."""
    if ap.enabled == 0:
        return color
    ins, tr = aerial_lookup(ap, d, t)
    return wp.cw_mul(color, tr) + ins


@wp.kernel
def preetham_aerial_table(params: sky.SkyParams, table: wp.array2d(dtype=wp.vec3),
                          ap: AerialPerspective, fog_density: float):
    """The Preetham model's aerial perspective: grey extinction exp(-fog t) toward the
    sky's horizon colour in the view direction (the pre-#15 fog)."""
    j, k = wp.tid()
    slices = ap.inscatter.shape[0]
    d = aerial_direction(ap, j, k, ap.inscatter.shape[1], ap.inscatter.shape[2])
    haze = sky_lookup(table, wp.vec3(d[0], wp.max(d[1], 0.0), d[2]))
    for s in range(slices):
        u = ap.u_max * float(s) / float(slices - 1)
        t = ap.half * u / (1.0 - u)
        tr = wp.exp(-fog_density * t)
        ap.inscatter[s, j, k] = haze * (1.0 - tr)
        ap.transmittance[s, j, k] = wp.vec3(tr)


@wp.kernel
def _aerial_lookup_kernel(ap: AerialPerspective, dirs: wp.array(dtype=wp.vec3),
                          dist: wp.array(dtype=float), ins: wp.array(dtype=wp.vec3),
                          trs: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    a, b = aerial_lookup(ap, dirs[i], dist[i])
    ins[i] = a
    trs[i] = b


@wp.kernel
def hemi_octahedral_directions(size: int, out: wp.array2d(dtype=wp.vec3)):
    """The table's texel directions (for filling it from the host)."""
    j, i = wp.tid()
    u = 2.0 * float(i) / float(size - 1) - 1.0
    v = 2.0 * float(j) / float(size - 1) - 1.0
    out[j, i] = sky_table_direction(u, v)


@wp.kernel
def preetham_sky_table(params: sky.SkyParams, table: wp.array2d(dtype=wp.vec3)):
    """Fill the hemi-octahedral table with the Preetham sky (no sun disk)."""
    j, i = wp.tid()
    m = table.shape[0]
    u = 2.0 * float(i) / float(m - 1) - 1.0
    v = 2.0 * float(j) / float(m - 1) - 1.0
    table[j, i] = sky.preetham_sky(sky_table_direction(u, v), params.sun_dir, params)


def preetham_sky_table_launch(params: sky.SkyParams, size: int = SKY_TABLE,
                              device="cpu") -> wp.array:
    """A (size, size) hemi-octahedral table of the Preetham sky of ``params``."""
    table = wp.empty((size, size), dtype=wp.vec3, device=device)
    wp.launch(preetham_sky_table, dim=(size, size), inputs=[params, table], device=device)
    return table


@wp.kernel
def _sky_lookup_kernel(table: wp.array2d(dtype=wp.vec3), dirs: wp.array(dtype=wp.vec3),
                       out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = sky_lookup(table, dirs[i])


def sky_lookup_np(table: wp.array, dirs, device="cpu") -> np.ndarray:
    """``sky_lookup`` of ``table`` for an array of directions (..., 3)."""
    d = np.asarray(dirs, dtype=np.float32)
    flat = wp.array(np.ascontiguousarray(d.reshape(-1, 3)), dtype=wp.vec3, device=device)
    out = wp.empty(flat.shape[0], dtype=wp.vec3, device=device)
    if flat.shape[0]:
        wp.launch(_sky_lookup_kernel, dim=flat.shape[0], inputs=[table, flat, out],
                  device=device)
    return out.numpy().reshape(d.shape)


# ----------------------------------------------------------------------------- host


def hemisphere_irradiance(radiance_fn, samples: int = SKY_IRRADIANCE_SAMPLES) -> np.ndarray:
    """Irradiance on a horizontal surface, E = int L mu dmu dphi over the upper
    hemisphere, by the midpoint rule in (mu = cos zenith, azimuth); ``radiance_fn``
    maps (N, 3) unit directions to (N, 3) radiance."""
    m = samples
    mu = (np.arange(m) + 0.5) / m
    phi = (np.arange(m) + 0.5) / m * 2.0 * math.pi
    mu_g, phi_g = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - mu_g**2)
    dirs = np.stack([s * np.cos(phi_g), mu_g, s * np.sin(phi_g)], axis=-1).reshape(-1, 3)
    radiance = np.asarray(radiance_fn(dirs), dtype=np.float64).reshape(m, m, 3)
    weight = mu_g[..., None] * (1.0 / m) * (2.0 * math.pi / m)
    return (radiance * weight).sum(axis=(0, 1))


def latlong_directions(width: int, height: int) -> np.ndarray:
    """(H, W, 3) unit directions of the pixel centres of a latlong image (module doc)."""
    theta = (np.arange(height) + 0.5) * (math.pi / height)
    phi = np.radians(LATLONG_AZIMUTH0_DEG) + (np.arange(width) + 0.5) * (2.0 * math.pi / width)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    s = np.sin(th)
    return np.stack([s * np.cos(ph), np.cos(th), s * np.sin(ph)], axis=-1)


def _empty_aerial(device) -> AerialPerspective:
    ap = AerialPerspective()
    ap.inscatter = wp.zeros((2, 2, 2), dtype=wp.vec3, device=device)
    ap.transmittance = wp.ones((2, 2, 2), dtype=wp.vec3, device=device)
    ap.half = AERIAL_HALF_M
    ap.u_max = AERIAL_MAX_M / (AERIAL_MAX_M + AERIAL_HALF_M)
    ap.sun_h = wp.vec3(1.0, 0.0, 0.0)
    ap.enabled = 0
    return ap


def _aerial_frame(ap: AerialPerspective, sun_dir: np.ndarray) -> None:
    h = np.array([sun_dir[0], 0.0, sun_dir[2]])
    n = np.linalg.norm(h)
    ap.sun_h = wp.vec3(*(h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])))


class Environment:
    """The sky and the sun of one configuration (module docstring)."""

    model: str
    params: sky.SkyParams
    table: wp.array
    aerial: AerialPerspective
    sun_dir: np.ndarray
    sun_irradiance: np.ndarray
    sun_angular_radius: float
    sky_irradiance: np.ndarray

    def __init__(self, model: str, params: sky.SkyParams, table: wp.array, device,
                 radiance_fn=None, aerial: AerialPerspective | None = None):
        self.model = model
        self.params = params
        self.table = table
        self.device = wp.get_device(device)
        self._radiance_fn = radiance_fn
        self.aerial = aerial if aerial is not None else _empty_aerial(self.device)
        self.sun_dir = np.array([params.sun_dir[0], params.sun_dir[1], params.sun_dir[2]],
                                dtype=np.float64)
        self.sun_irradiance = np.array([params.sun_color[0], params.sun_color[1],
                                        params.sun_color[2]], dtype=np.float64)
        self.sun_angular_radius = float(params.sun_angular_radius)
        self.sky_irradiance = hemisphere_irradiance(self.radiance_np)
        self.timings: dict[str, float] = {}

    @classmethod
    def from_config(cls, cfg: Config, device="cpu") -> Environment:
        """The environment of ``cfg.sun`` and ``cfg.sky`` on ``device``."""
        device = wp.get_device(device)
        if str(cfg.sky.model) == "preetham":
            return cls._preetham(cfg, device)
        return cls._physical(cfg, device)

    @classmethod
    def _preetham(cls, cfg: Config, device) -> Environment:
        from oceanwarp.schema import PREETHAM_TURBIDITY

        turbidity = PREETHAM_TURBIDITY if cfg.sky.turbidity is None else cfg.sky.turbidity
        params = sky.SkyModel.from_params(
            turbidity, cfg.sun.elevation, cfg.sun.azimuth,
            sun_angular_radius_deg=0.5 * cfg.sun.angular_diameter,
            sun_temperature_k=cfg.sun.temperature, sun_intensity=cfg.sun.intensity,
            sky_intensity=cfg.sky.intensity,
        )
        table = preetham_sky_table_launch(params, SKY_TABLE, device=device)
        aerial = None
        if cfg.sky.aerial_perspective:
            from oceanwarp.schema import PREETHAM_FOG_DENSITY

            fog = cfg.sky.fog_density
            fog = PREETHAM_FOG_DENSITY if fog is None else float(fog)
            aerial = _empty_aerial(device)
            aerial.inscatter = wp.empty(AERIAL_SHAPE, dtype=wp.vec3, device=device)
            aerial.transmittance = wp.empty(AERIAL_SHAPE, dtype=wp.vec3, device=device)
            aerial.enabled = 1
            _aerial_frame(aerial, sky.sun_direction(cfg.sun.elevation, cfg.sun.azimuth))
            wp.launch(preetham_aerial_table, dim=AERIAL_SHAPE[1:],
                      inputs=[params, table, aerial, fog], device=device)
        return cls("preetham", params, table, device, aerial=aerial)

    @classmethod
    def _physical(cls, cfg: Config, device) -> Environment:
        import time

        from oceanwarp.render import atmosphere

        clock = time.perf_counter()
        timings = {}
        radius = math.radians(0.5 * cfg.sun.angular_diameter)
        atm = atmosphere.cached(float(cfg.sky.aerosol), float(cfg.sky.ozone),
                                float(cfg.sky.ground_albedo), radius, str(device))
        wp.synchronize_device(device)
        timings["transmittance_and_multiple_scattering_s"] = time.perf_counter() - clock
        altitude = float(cfg.sky.altitude) + max(float(cfg.camera.position[1]), 0.0)
        sun_dir = sky.sun_direction(cfg.sun.elevation, cfg.sun.azimuth)
        gain = float(cfg.sky.intensity)

        # The sun: its irradiance through the same transmittance (with the fraction of
        # the disk above the horizon), and the whole disk's for drawing it.
        irradiance = atm.sun_irradiance_rgb(sun_dir, altitude) * float(cfg.sun.intensity)
        dip = math.acos(atmosphere.BOTTOM_RADIUS_M / (atmosphere.BOTTOM_RADIUS_M + altitude))
        above = (math.radians(cfg.sun.elevation) + dip) / radius
        visible = min(max(0.5 + 0.5 * above, 0.0), 1.0)
        params = sky.SkyModel.from_params(
            2.5, cfg.sun.elevation, cfg.sun.azimuth, sun_angular_radius_deg=math.degrees(radius),
            sun_intensity=cfg.sun.intensity, sky_intensity=0.0)
        params.sun_color = wp.vec3(*irradiance)
        disk = irradiance / visible if visible > 0.0 else np.zeros(3)
        params.sun_disk_color = wp.vec3(*disk)

        clock = time.perf_counter()
        dirs = wp.empty((SKY_TABLE, SKY_TABLE), dtype=wp.vec3, device=device)
        wp.launch(hemi_octahedral_directions, dim=dirs.shape, inputs=[SKY_TABLE, dirs],
                  device=device)
        rgb = atm.sky_rgb(dirs.numpy().reshape(-1, 3), sun_dir, altitude) * gain
        table = wp.array(rgb.reshape(SKY_TABLE, SKY_TABLE, 3).astype(np.float32),
                         dtype=wp.vec3, device=device)
        timings["sky_table_s"] = time.perf_counter() - clock

        aerial = None
        if cfg.sky.aerial_perspective:
            clock = time.perf_counter()
            aerial = _empty_aerial(device)
            _aerial_frame(aerial, sun_dir)
            ins, trs = atm.aerial_perspective(altitude, math.radians(cfg.sun.elevation),
                                              *AERIAL_SHAPE, AERIAL_HALF_M, AERIAL_MAX_M)
            aerial.inscatter = wp.array((ins * gain).astype(np.float32), dtype=wp.vec3,
                                        device=device)
            aerial.transmittance = wp.array(trs.astype(np.float32), dtype=wp.vec3,
                                            device=device)
            aerial.enabled = 1
            timings["aerial_perspective_s"] = time.perf_counter() - clock

        def radiance(d):
            return atm.sky_rgb(d, sun_dir, altitude) * gain

        env = cls("physical", params, table, device, radiance_fn=radiance, aerial=aerial)
        env.atmosphere = atm
        env.altitude = altitude
        env.timings = timings
        return env

    # -- host queries ----------------------------------------------------------------

    def radiance_np(self, dirs: np.ndarray) -> np.ndarray:
        """(N, 3) sky radiance (no sun disk) toward unit ``dirs`` (N, 3), any direction."""
        dirs = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        if self._radiance_fn is not None:
            return self._radiance_fn(dirs)
        return sky.preetham_sky_np(dirs, self.params, device=self.device).astype(np.float64)

    def latlong(self, width: int, height: int, include_sun: bool = False) -> np.ndarray:
        """(H, W, 3) float32 latitude-longitude image of the sky (module docstring);
        with ``include_sun`` the sun disk is drawn into it (a disk smaller than a pixel
        keeps its irradiance: the pixel that holds the sun's centre gets it)."""
        if width < 1 or height < 1:
            raise ValueError(f"latlong size must be positive, got {width}x{height}")
        dirs = latlong_directions(width, height)
        if self._radiance_fn is not None:
            image = self._sky_view(dirs)  # a table, then bilinear: any size costs the same
        else:
            image = self.radiance_np(dirs.reshape(-1, 3)).reshape(height, width, 3)
        if include_sun and self.sun_dir[1] > -math.sin(self.sun_angular_radius):
            image = image + self._sun_pixels(dirs, width, height)
        return image.astype(np.float32)

    def _sky_view(self, dirs: np.ndarray) -> np.ndarray:
        """`radiance_np` through a table over (elevation, azimuth from the sun) -- the sky
        is symmetric about the sun's vertical -- with elevations sign(x) x^2 90 deg, x
        uniform in [-1, 1] (dense at the horizon), read bilinearly."""
        ne, na = SKY_VIEW_SHAPE
        if not hasattr(self, "_sky_view_table"):
            x = np.linspace(-1.0, 1.0, ne)
            el = np.sign(x) * x * x * (0.5 * math.pi)
            az = np.linspace(0.0, math.pi, na)
            sun_az = math.atan2(self.sun_dir[2], self.sun_dir[0])
            e, a = np.meshgrid(el, az + sun_az, indexing="ij")
            grid = np.stack([np.cos(e) * np.cos(a), np.sin(e), np.cos(e) * np.sin(a)], -1)
            self._sky_view_table = self.radiance_np(grid.reshape(-1, 3)).reshape(ne, na, 3)
        table = self._sky_view_table
        el = np.arcsin(np.clip(dirs[..., 1], -1.0, 1.0)) / (0.5 * math.pi)
        fj = (0.5 * np.sign(el) * np.sqrt(np.abs(el)) + 0.5) * (ne - 1)
        hl = np.maximum(np.hypot(dirs[..., 0], dirs[..., 2]), 1e-12)
        h = np.array([self.sun_dir[0], 0.0, self.sun_dir[2]])
        h = h / max(np.linalg.norm(h), 1e-12) if np.linalg.norm(h) > 1e-9 else np.array(
            [1.0, 0.0, 0.0])
        c = np.clip((dirs[..., 0] * h[0] + dirs[..., 2] * h[2]) / hl, -1.0, 1.0)
        fk = np.arccos(c) / math.pi * (na - 1)
        j0 = np.clip(fj.astype(np.int64), 0, ne - 2)
        k0 = np.clip(fk.astype(np.int64), 0, na - 2)
        wj = np.clip(fj - j0, 0.0, 1.0)[..., None]
        wk = np.clip(fk - k0, 0.0, 1.0)[..., None]
        top = table[j0, k0] * (1.0 - wk) + table[j0, k0 + 1] * wk
        bottom = table[j0 + 1, k0] * (1.0 - wk) + table[j0 + 1, k0 + 1] * wk
        return top * (1.0 - wj) + bottom * wj

    def aerial_np(self, dirs, distances) -> tuple[np.ndarray, np.ndarray]:
        """(in-scattered radiance, transmittance), each (N, 3), of the aerial-perspective
        table toward unit ``dirs`` (N, 3) over ``distances`` (N,) [m]."""
        d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float32).reshape(-1, 3))
        t = np.ascontiguousarray(np.broadcast_to(np.asarray(distances, np.float32),
                                                 d.shape[:1]))
        n = d.shape[0]
        ins = wp.empty(n, dtype=wp.vec3, device=self.device)
        trs = wp.empty(n, dtype=wp.vec3, device=self.device)
        if n:
            wp.launch(_aerial_lookup_kernel, dim=n,
                      inputs=[self.aerial, wp.array(d, dtype=wp.vec3, device=self.device),
                              wp.array(t, dtype=float, device=self.device), ins, trs],
                      device=self.device)
        return ins.numpy().astype(np.float64), trs.numpy().astype(np.float64)

    def _sun_pixels(self, dirs: np.ndarray, width: int, height: int) -> np.ndarray:
        """The sun disk's radiance per latlong pixel, conserving its irradiance."""
        pixel_solid = (np.sin((np.arange(height) + 0.5) * (math.pi / height))
                       * (math.pi / height) * (2.0 * math.pi / width))
        disk = sky.sun_radiance_np(dirs.reshape(-1, 3), self.sun_dir, self.sun_angular_radius,
                                   np.array([self.params.sun_disk_color[k] for k in range(3)]),
                                   float(self.params.sun_limb_darkening),
                                   device=self.device).reshape(height, width, 3)
        disk = disk * (dirs[..., 1:2] >= 0.0)
        total = (disk * pixel_solid[:, None, None]).sum(axis=(0, 1))
        target = np.array([self.params.sun_color[k] for k in range(3)], dtype=np.float64)
        if not np.any(total > 0.0):
            # The disk falls between pixel centres: put it into the pixel of its centre.
            el = math.asin(max(-1.0, min(1.0, self.sun_dir[1])))
            az = math.atan2(self.sun_dir[2], self.sun_dir[0])
            i = min(int((math.pi / 2.0 - el) / math.pi * height), height - 1)
            j = int(((az - math.radians(LATLONG_AZIMUTH0_DEG)) % (2.0 * math.pi))
                    / (2.0 * math.pi) * width) % width
            out = np.zeros((height, width, 3))
            out[i, j] = target / pixel_solid[i]
            return out
        return disk * np.where(total > 0.0, target / np.maximum(total, 1e-30), 0.0)

    def hdri_metadata(self) -> dict:
        """What a DCC tool needs to place the latlong image and light it with its sun."""
        az0 = math.radians(LATLONG_AZIMUTH0_DEG)
        sun = self.sun_dir
        return {
            "sky_model": self.model,
            "up_axis": "Y",
            "column0_azimuth_deg": LATLONG_AZIMUTH0_DEG,
            "column0_direction": [math.cos(az0), 0.0, math.sin(az0)],
            "azimuth_convention": "degrees from +X toward +Z; columns grow in "
                                            "azimuth; row 0 zenith, last row nadir",
            "sun_direction": [float(x) for x in sun],
            "sun_elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, sun[1])))),
            "sun_azimuth_deg": math.degrees(math.atan2(sun[2], sun[0])),
            "sun_angular_diameter_deg": math.degrees(2.0 * self.sun_angular_radius),
            "sun_irradiance": [float(x) for x in self.sun_irradiance],
            "sky_irradiance": [float(x) for x in self.sky_irradiance],
            "units": "linear sRGB; radiance in E0/sr, irradiance in E0 = "
                               f"{sky.SOLAR_ILLUMINANCE_LUX:g} lx (extraterrestrial solar "
                               "illuminance)",
        }


__all__ = ["Environment", "SKY_TABLE", "hemisphere_irradiance", "latlong_directions",
           "sky_lookup", "sky_table_direction"]
