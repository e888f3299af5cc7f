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
- ``radiance_np(dirs)``: the sky radiance in any direction (what the table holds),
  ``latlong(w, h)``: the sky as a latitude-longitude image (the ``oceanwarp sky`` HDRI),
  ``hdri_metadata()``: what a DCC tool needs to place that image and its sun.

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

wp.set_module_options({"enable_backward": False})

SKY_TABLE = 128
"""Texels per side of the hemi-octahedral sky radiance table."""
SKY_IRRADIANCE_SAMPLES = 32
"""Zenith x azimuth samples (squared) of the sky irradiance integral."""
LATLONG_AZIMUTH0_DEG = -180.0
"""Azimuth of the left edge of a latlong image's column 0 [deg] (the -X direction)."""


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


class Environment:
    """The sky and the sun of one configuration (module docstring)."""

    model: str
    params: sky.SkyParams
    table: wp.array
    sun_dir: np.ndarray
    sun_irradiance: np.ndarray
    sun_angular_radius: float
    sky_irradiance: np.ndarray

    def __init__(self, model: str, params: sky.SkyParams, table: wp.array, device,
                 radiance_fn=None):
        self.model = model
        self.params = params
        self.table = table
        self.device = device
        self._radiance_fn = radiance_fn
        self.sun_dir = np.array([params.sun_dir[0], params.sun_dir[1], params.sun_dir[2]],
                                dtype=np.float64)
        self.sun_irradiance = np.array([params.sun_color[0], params.sun_color[1],
                                        params.sun_color[2]], dtype=np.float64)
        self.sun_angular_radius = float(params.sun_angular_radius)
        self.sky_irradiance = hemisphere_irradiance(self.radiance_np)

    @classmethod
    def from_config(cls, cfg: Config, device="cpu") -> Environment:
        """The environment of ``cfg.sun`` and ``cfg.sky`` on ``device``."""
        device = wp.get_device(device)
        params = sky.SkyModel.from_params(
            cfg.sky.turbidity, cfg.sun.elevation, cfg.sun.azimuth,
            sun_angular_radius_deg=0.5 * cfg.sun.angular_diameter,
            sun_temperature_k=cfg.sun.temperature, sun_intensity=cfg.sun.intensity,
            sky_intensity=cfg.sky.intensity,
        )
        table = preetham_sky_table_launch(params, SKY_TABLE, device=device)
        return cls("preetham", params, table, device)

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
        image = self.radiance_np(dirs.reshape(-1, 3)).reshape(height, width, 3)
        if include_sun and self.sun_dir[1] > -math.sin(self.sun_angular_radius):
            image = image + self._sun_pixels(dirs, width, height)
        return image.astype(np.float32)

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
            "oceanwarp:sky_model": self.model,
            "oceanwarp:up_axis": "Y",
            "oceanwarp:column0_azimuth_deg": LATLONG_AZIMUTH0_DEG,
            "oceanwarp:column0_direction": [math.cos(az0), 0.0, math.sin(az0)],
            "oceanwarp:azimuth_convention": "degrees from +X toward +Z; columns grow in "
                                            "azimuth; row 0 zenith, last row nadir",
            "oceanwarp:sun_direction": [float(x) for x in sun],
            "oceanwarp:sun_elevation_deg": math.degrees(math.asin(max(-1.0, min(1.0, sun[1])))),
            "oceanwarp:sun_azimuth_deg": math.degrees(math.atan2(sun[2], sun[0])),
            "oceanwarp:sun_angular_diameter_deg": math.degrees(2.0 * self.sun_angular_radius),
            "oceanwarp:sun_irradiance": [float(x) for x in self.sun_irradiance],
            "oceanwarp:sky_irradiance": [float(x) for x in self.sky_irradiance],
            "oceanwarp:units": "linear sRGB; radiance in E0/sr, irradiance in E0 = "
                               f"{sky.SOLAR_ILLUMINANCE_LUX:g} lx (extraterrestrial solar "
                               "illuminance)",
        }


__all__ = ["Environment", "SKY_TABLE", "hemisphere_irradiance", "latlong_directions",
           "sky_lookup", "sky_table_direction"]
