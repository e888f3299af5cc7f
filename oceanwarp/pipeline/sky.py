"""The sky as a latitude-longitude HDRI: ``oceanwarp sky`` (config -> one EXR).

The sky of the config's sun and atmosphere (`render.environment.Environment`, the same
one the renderer shades with) in the renderer's linear units (radiance in E0 per
steradian, E0 = 128 klx; linear sRGB), laid out as `Environment.latlong` says: row 0
at the zenith, the horizon in the middle, the last row at the nadir, columns linear in
azimuth over 360 degrees from -X (column 0's left edge) toward +Z. The EXR's
``oceanwarp:*`` attributes hold `Environment.hdri_metadata` (column 0's azimuth and
direction, the up axis, the sun's direction, angular diameter and irradiance, units).

By default the sun disk is left out of the pixels and described in the metadata, for a
DCC tool to light with a distant light of that direction, angle and irradiance; with
``include_sun`` it is drawn in, its irradiance conserved.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from oceanwarp.schema import Config

MAX_SIZE = (16384, 8192)
"""The largest latlong written [px]."""


def sky_hdri(cfg: Config, width: int, height: int, include_sun: bool = False,
             device="cpu") -> tuple[np.ndarray, dict]:
    """(H x W x 3 float32 latlong, metadata) of the config's sky."""
    from oceanwarp.render.environment import Environment
    from oceanwarp.util.warp_runtime import init

    init()
    env = Environment.from_config(cfg, device)
    image = env.latlong(width, height, include_sun=include_sun)
    meta = env.hdri_metadata()
    meta["sun_in_image"] = bool(include_sun)
    meta["oiio:ColorSpace"] = "lin_rec709_scene"
    return image, meta


def write_sky_hdri(cfg: Config, path: str | Path, width: int, height: int,
                   include_sun: bool = False, device="cpu") -> dict:
    """Write the latlong HDRI to ``path`` (an EXR, atomically) and return its metadata."""
    from oceanwarp.io import images

    image, meta = sky_hdri(cfg, width, height, include_sun, device)
    images.write_exr(path, image, meta)
    return meta


__all__ = ["MAX_SIZE", "sky_hdri", "write_sky_hdri"]
