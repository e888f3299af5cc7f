"""The pinhole camera: pose at a time (keyframes), primary rays and pixel sample patterns.

Conventions: right-handed, Y up; the camera looks along ``forward``, ``right`` points to
image +x (columns), ``up`` to image -y (row 0 is the top row). The vertical field of view
spans the image height; the horizontal one follows from the aspect ratio W / H.

Pose: ``position`` with ``look_at``, or ``yaw`` (heading from +X toward +Z) and
``pitch`` (elevation) when yaw is given; ``roll`` turns the camera about ``forward``,
positive angles rotating the up vector toward ``right``. Looking straight
up or down has no horizon to level against: right is then taken from the heading (yaw) or
+X.

Keyframes (`Camera.keys`): each key overrides position, look_at and fov at its time;
omitted fields take the base value. Before the first key the pose is the first key's,
after the last the last key's. Between keys, ``interpolation``:

- ``linear``: piecewise linear in time;
- ``smooth``: a cubic Hermite (Catmull-Rom) spline through the keys, with tangents
  (p[i+1] - p[i-1]) / (t[i+1] - t[i-1]) at inner keys and zero tangents at the first
  and last keys (the camera eases in and out). It passes through every key and is C1.

A yaw/pitch camera with keys that set look_at turns into a look_at camera whose base
target is position + forward(yaw, pitch).

Pixel samples (``render.samples`` per pixel): the R2 low-discrepancy sequence
(Roberts 2018; plastic constant g: alpha = (1/g, 1/g^2)), u_i = frac(0.5 + i alpha + r),
with a per-pixel rotation r from a hash of the pixel when samples > 1 (so neighbouring
pixels do not alias the same pattern) and r = 0 for one sample (the pixel centre).
The same frame always gives the same image. Reconstruction: ``box`` places the samples
uniformly in the pixel with equal weights; ``gaussian`` spreads them over
[-2 sigma, 2 sigma]^2 around the centre and weights each by exp(-r^2 / (2 sigma^2)),
sigma = ``render.filter_width``; the pixel is the weighted mean of its own samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.schema import Camera, Filter, Interpolation, Render
from oceanwarp.util.hashing import lowbias32

wp.set_module_options({"enable_backward": False})

R2_G = 1.32471795724474602596
"""The plastic constant, root of x^3 = x + 1."""
R2_ALPHA = (1.0 / R2_G, 1.0 / (R2_G * R2_G))

FILTER_BOX = wp.constant(0)
FILTER_GAUSSIAN = wp.constant(1)
GAUSSIAN_SUPPORT = 2.0
"""Half width of the Gaussian filter's sample square, in standard deviations."""


@wp.struct
class CameraParams:
    """Everything a kernel needs to make primary rays."""

    origin: wp.vec3
    """Eye position [m]."""
    forward: wp.vec3
    right: wp.vec3
    up: wp.vec3
    tan_half_fov: float
    """tan(vertical fov / 2) [1]."""
    aspect: float
    """Width / height [1]."""
    width: int
    height: int
    pixel_angle: float
    """Angle subtended by one pixel at the image centre [rad]: 2 tan(fov/2) / height."""


@wp.struct
class SampleParams:
    """The per-pixel sample pattern and reconstruction filter."""

    samples: int
    filter: int
    """FILTER_BOX or FILTER_GAUSSIAN."""
    sigma: float
    """Gaussian standard deviation [px]."""
    alpha: wp.vec2
    """R2 sequence increments."""
    seed: int


@dataclass(frozen=True)
class Pose:
    """A resolved camera pose (host side)."""

    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    fov: float
    """Vertical field of view [deg]."""


# ----------------------------------------------------------------------------- host: pose


def _forward_from_angles(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    return np.array([math.cos(pitch) * math.cos(yaw), math.sin(pitch),
                     math.cos(pitch) * math.sin(yaw)])


def _basis(forward: np.ndarray, roll_deg: float, heading_deg: float | None):
    f = forward / np.linalg.norm(forward)
    r = np.cross(f, [0.0, 1.0, 0.0])
    if np.linalg.norm(r) < 1e-9:
        # Straight up or down: level the image with the heading, else with +X.
        if heading_deg is not None:
            h = math.radians(heading_deg)
            r = np.array([-math.sin(h), 0.0, math.cos(h)])
        else:
            r = np.array([1.0, 0.0, 0.0])
        r = r - np.dot(r, f) * f
    r = r / np.linalg.norm(r)
    u = np.cross(r, f)
    if roll_deg:
        a = math.radians(roll_deg)
        r, u = math.cos(a) * r - math.sin(a) * u, math.sin(a) * r + math.cos(a) * u
    return f, r, u


def _key_values(cam: Camera):
    """(times, positions (K, 3), targets (K, 3) or None, fovs (K,)) of the keys."""
    keys = cam.keys
    use_target = cam.yaw is None or any(k.look_at is not None for k in keys)
    times = np.array([k.time for k in keys], dtype=np.float64)
    pos = np.array([k.position if k.position is not None else cam.position for k in keys],
                   dtype=np.float64)
    fov = np.array([k.fov if k.fov is not None else cam.fov for k in keys], dtype=np.float64)
    targets = None
    if use_target:
        rows = []
        for k, p in zip(keys, pos, strict=True):
            if k.look_at is not None:
                rows.append(np.asarray(k.look_at, dtype=np.float64))
            elif cam.yaw is None and cam.look_at is not None:
                rows.append(np.asarray(cam.look_at, dtype=np.float64))
            else:
                fwd = _forward_from_angles(cam.yaw or 0.0, cam.pitch)
                rows.append(p + 100.0 * fwd)
        targets = np.array(rows)
    return times, pos, targets, fov


def _interpolate(times: np.ndarray, values: np.ndarray, t: float, smooth: bool) -> np.ndarray:
    """Piecewise linear or Catmull-Rom (zero end tangents) interpolation of key values."""
    if t <= times[0]:
        return values[0].copy()
    if t >= times[-1]:
        return values[-1].copy()
    i = int(np.searchsorted(times, t, side="right")) - 1
    i = min(max(i, 0), len(times) - 2)
    t0, t1 = times[i], times[i + 1]
    span = t1 - t0
    if span <= 0.0:
        return values[i + 1].copy()
    s = (t - t0) / span
    p0, p1 = values[i], values[i + 1]
    if not smooth:
        return p0 + (p1 - p0) * s

    def tangent(j):
        if j == 0 or j == len(times) - 1:
            return np.zeros_like(values[j])
        return (values[j + 1] - values[j - 1]) / (times[j + 1] - times[j - 1])

    m0, m1 = tangent(i) * span, tangent(i + 1) * span
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0
            + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1)


def camera_pose(cam: Camera, t: float = 0.0) -> Pose:
    """The camera pose at time ``t`` [s]."""
    heading = cam.yaw
    if not cam.keys:
        pos = np.asarray(cam.position, dtype=np.float64)
        if cam.yaw is not None or cam.look_at is None:
            fwd = _forward_from_angles(cam.yaw or 0.0, cam.pitch)
        else:
            fwd = np.asarray(cam.look_at, dtype=np.float64) - pos
        fov = cam.fov
    else:
        times, positions, targets, fovs = _key_values(cam)
        smooth = cam.interpolation == Interpolation.smooth
        pos = _interpolate(times, positions, t, smooth)
        fov = float(_interpolate(times, fovs[:, None], t, smooth)[0])
        if targets is None:
            fwd = _forward_from_angles(cam.yaw or 0.0, cam.pitch)
        else:
            fwd = _interpolate(times, targets, t, smooth) - pos
            if np.linalg.norm(fwd) < 1e-9:  # the spline passed through the eye
                fwd = targets[-1] - positions[-1]
    fov = min(max(fov, 1e-3), 179.0)
    f, r, u = _basis(np.asarray(fwd, dtype=np.float64), cam.roll, heading)
    return Pose(position=pos, forward=f, right=r, up=u, fov=fov)


def camera_params(cam: Camera, width: int, height: int, t: float = 0.0) -> CameraParams:
    """The kernel-side camera at time ``t`` [s] for a ``width`` x ``height`` image."""
    pose = camera_pose(cam, t)
    p = CameraParams()
    p.origin = wp.vec3(*pose.position.astype(np.float32))
    p.forward = wp.vec3(*pose.forward.astype(np.float32))
    p.right = wp.vec3(*pose.right.astype(np.float32))
    p.up = wp.vec3(*pose.up.astype(np.float32))
    tan_half = math.tan(math.radians(pose.fov) * 0.5)
    p.tan_half_fov = tan_half
    p.aspect = width / height
    p.width = int(width)
    p.height = int(height)
    p.pixel_angle = 2.0 * tan_half / height
    return p


def sample_params(render: Render, seed: int = 0) -> SampleParams:
    """The kernel-side sample pattern of ``render`` (samples, filter, filter_width)."""
    s = SampleParams()
    s.samples = int(render.samples)
    s.filter = int(FILTER_GAUSSIAN if render.filter == Filter.gaussian else FILTER_BOX)
    s.sigma = float(render.filter_width)
    s.alpha = wp.vec2(*R2_ALPHA)
    s.seed = int(seed) & 0x7FFFFFFF
    return s


def sample_footprint(render: Render) -> float:
    """Side of the square footprint of one pixel sample [px]: the pixel at one sample (the
    centre stands for it, whatever the filter), else the area the samples spread over
    (the pixel, or the Gaussian's 2 x GAUSSIAN_SUPPORT sigma square) shared among them."""
    samples = int(render.samples)
    if samples <= 1:
        return 1.0
    spread = 1.0
    if render.filter == Filter.gaussian:
        spread = 2.0 * GAUSSIAN_SUPPORT * float(render.filter_width)
    return spread / math.sqrt(samples)


def rows_looking_up(cp: CameraParams, sp: SampleParams, margin: float = 1.0e-5) -> np.ndarray:
    """Per image row: True where every sample ray of the row points up (d.y > margin |d|).

    The unnormalised ray direction is linear in the continuous pixel position, so its
    y component is smallest at a corner of the rectangle the row's samples cover (the
    pixel squares, widened to the Gaussian filter's sample square). Host side, per frame.
    """
    r = 0.5
    if sp.filter == FILTER_GAUSSIAN:
        r = max(0.5, GAUSSIAN_SUPPORT * float(sp.sigma))
    w, h = int(cp.width), int(cp.height)
    f, right, up = (np.array([v[0], v[1], v[2]], dtype=np.float64)
                    for v in (cp.forward, cp.right, cp.up))
    tan, aspect = float(cp.tan_half_fov), float(cp.aspect)
    rows = np.arange(h, dtype=np.float64)
    lowest = np.full(h, np.inf)
    for px in (0.5 - r, w - 0.5 + r):
        sx = (2.0 * px / w - 1.0) * tan * aspect
        for dpy in (-r, r):
            sy = (1.0 - 2.0 * (rows + 0.5 + dpy) / h) * tan
            d = f[None, :] + sx * right[None, :] + sy[:, None] * up[None, :]
            lowest = np.minimum(lowest, d[:, 1] / np.linalg.norm(d, axis=1))
    return lowest > margin


def horizon_pixels(cp: CameraParams) -> np.ndarray:
    """Per pixel (H x W): True where the pixel square straddles the horizon (ray
    directions with y = 0), where one sample's shading mixes the far sea and the sky
    (`horizon_split`). Host side, from the corners' unnormalised ray directions."""
    w, h = int(cp.width), int(cp.height)
    f, right, up = (np.array([v[0], v[1], v[2]], dtype=np.float64)
                    for v in (cp.forward, cp.right, cp.up))
    tan = float(cp.tan_half_fov)
    cols, rows = np.meshgrid(np.arange(w + 1.0), np.arange(h + 1.0))
    y = (f[1] + (2.0 * cols / w - 1.0) * tan * float(cp.aspect) * right[1]
         + (1.0 - 2.0 * rows / h) * tan * up[1])
    corners = np.stack([y[:-1, :-1], y[:-1, 1:], y[1:, :-1], y[1:, 1:]])
    return (corners.min(axis=0) < 0.0) & (corners.max(axis=0) > 0.0)


def project(cam: Camera, width: int, height: int, points, t: float = 0.0) -> np.ndarray:
    """Pixel coordinates (column, row), continuous, of world ``points`` (..., 3).

    Pixel (i, j) covers [i, i + 1) x [j, j + 1); points behind the camera give NaN.
    """
    pose = camera_pose(cam, t)
    d = np.asarray(points, dtype=np.float64) - pose.position
    zc = d @ pose.forward
    tan_half = math.tan(math.radians(pose.fov) * 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = (d @ pose.right) / (zc * tan_half * width / height)
        yn = (d @ pose.up) / (zc * tan_half)
    col = (xn + 1.0) * 0.5 * width
    row = (1.0 - yn) * 0.5 * height
    out = np.stack([col, row], axis=-1)
    out[zc <= 0] = np.nan
    return out


def world_to_camera(pose: Pose) -> np.ndarray:
    """OpenEXR's ``worldToCamera`` of a pose: 4 x 4, for row vectors (p_cam = p_world M).

    Camera space is OpenEXR's (and RenderMan's): left-handed, x right and y up in the
    image, +z the viewing direction, the eye at the origin.
    """
    m = np.eye(4)
    axes = np.stack([pose.right, pose.up, pose.forward], axis=1)  # columns: x, y, z
    m[:3, :3] = axes
    m[3, :3] = -np.asarray(pose.position, dtype=np.float64) @ axes
    return m


def world_to_ndc(pose: Pose, width: int, height: int) -> np.ndarray:
    """OpenEXR's ``worldToNDC``: 4 x 4 for row vectors with the projective divide;
    NDC x, y are (0, 0) at the image's top-left corner and (1, 1) at its bottom-right
    (``project`` / (width, height)), and z is 1 / depth along the view direction [1/m].
    """
    tan_half = math.tan(math.radians(pose.fov) * 0.5)
    aspect = width / height
    proj = np.zeros((4, 4))
    proj[0, 0] = 0.5 / (tan_half * aspect)  # x_ndc = 0.5 x / (z tan aspect) + 0.5
    proj[1, 1] = -0.5 / tan_half  # y_ndc = 0.5 - 0.5 y / (z tan): row 0 is the top
    proj[2, 0] = proj[2, 1] = 0.5
    proj[2, 3] = 1.0  # w = z
    proj[3, 2] = 1.0  # z_ndc = 1 / z
    return world_to_camera(pose) @ proj


# ----------------------------------------------------------------------------- device


@wp.func
def primary_ray(cam: CameraParams, px: float, py: float):
    """Unit direction of the ray through continuous pixel position (px, py)."""
    sx = (2.0 * px / float(cam.width) - 1.0) * cam.tan_half_fov * cam.aspect
    sy = (1.0 - 2.0 * py / float(cam.height)) * cam.tan_half_fov
    return wp.normalize(cam.forward + sx * cam.right + sy * cam.up)


@wp.func
def box_coverage(u: float, a: float, b: float):
    """Fraction of a rectangle on the side n.x < u of a line, u measured from its centre
    along the line's unit normal n, a and b the rectangle's extents along n (|n_x| w and
    |n_y| h): the CDF of the sum of two uniform variables (a trapezoid), exact for a box
    filter and continuous in u, a and b."""
    hi = wp.max(a, b)
    lo = wp.max(wp.min(a, b), 1.0e-6 * hi + 1.0e-30)
    x = wp.clamp(u + 0.5 * (hi + lo), 0.0, hi + lo)  # from the rectangle's lowest corner
    c = (x - 0.5 * lo) / hi
    c = wp.where(x < lo, x * x / (2.0 * hi * lo), c)
    r = hi + lo - x
    c = wp.where(x > hi, 1.0 - r * r / (2.0 * hi * lo), c)
    return wp.clamp(c, 0.0, 1.0)


@wp.func
def horizon_split_rect(cam: CameraParams, px: float, py: float, width: float, height: float):
    """How the sample footprint (a rectangle of ``width`` x ``height`` pixels centred on
    continuous pixel (px, py)) straddles the horizon of a flat world, the image line where
    ray directions have y = 0 (the unnormalised direction of `primary_ray` is linear in
    the pixel position, so the line is straight): (sea coverage in [0, 1], the pixel
    position (x, y) of the middle of the part below it, the same for the part above it).

    The coverage is exact for the rectangle (`box_coverage`) and every output is continuous
    in the camera and the pixel position: a float-level change of either moves them by a
    float-level amount. Where the line is not in the image plane (looking straight up or
    down) the footprint is all sea or all sky.
    """
    sx = (2.0 * px / float(cam.width) - 1.0) * cam.tan_half_fov * cam.aspect
    sy = (1.0 - 2.0 * py / float(cam.height)) * cam.tan_half_fov
    g = cam.forward[1] + sx * cam.right[1] + sy * cam.up[1]
    # d g / d(px, py): 2 tan aspect / W = 2 tan / H = pixel_angle.
    gx = cam.pixel_angle * cam.right[1]
    gy = -cam.pixel_angle * cam.up[1]
    norm = wp.sqrt(gx * gx + gy * gy)
    cover = wp.where(g < 0.0, 1.0, 0.0)
    sea = wp.vec2(px, py)
    sky = wp.vec2(px, py)
    if norm > 1.0e-12:
        nx = gx / norm
        ny = gy / norm
        u = -g / norm  # the line, from the footprint's centre along n (toward the sky)
        half = 0.5 * (wp.abs(nx) * width + wp.abs(ny) * height)
        cover = box_coverage(u, wp.abs(nx) * width, wp.abs(ny) * height)
        cut = wp.clamp(u, -half, half)
        s_sea = 0.5 * (cut - half)
        s_sky = 0.5 * (cut + half)
        sea = wp.vec2(px + nx * s_sea, py + ny * s_sea)
        sky = wp.vec2(px + nx * s_sky, py + ny * s_sky)
    return cover, sea, sky


@wp.func
def horizon_split(cam: CameraParams, px: float, py: float, width: float):
    """`horizon_split_rect` of the square footprint of ``width`` pixels."""
    return horizon_split_rect(cam, px, py, width, width)


@wp.func
def sample_square(sp: SampleParams):
    """Side of the square the pixel's samples spread over [px] (`pixel_sample`): the pixel
    for the box filter, 2 x GAUSSIAN_SUPPORT sigma for the Gaussian."""
    if sp.filter == FILTER_GAUSSIAN:
        return 2.0 * GAUSSIAN_SUPPORT * sp.sigma
    return wp.float32(1.0)


@wp.func
def horizon_split_in_pixel(cam: CameraParams, sp: SampleParams, ix: int, iy: int, px: float,
                           py: float, width: float):
    """`horizon_split` of the sample footprint clipped to the square its pixel's samples
    spread over (`sample_square`, centred on the pixel): a footprint near the pixel's edge
    must not take in the sky or sea of the next pixel (with ``width`` 1 / sqrt(samples)
    a pixel's R2 footprints reached a quarter pixel beyond it; the far sea row under the
    horizon read 5 % sky, 1.13x the reference's box integral there)."""
    half = 0.5 * sample_square(sp)
    cx = float(ix) + 0.5
    cy = float(iy) + 0.5
    x0 = wp.max(px - 0.5 * width, cx - half)
    x1 = wp.min(px + 0.5 * width, cx + half)
    y0 = wp.max(py - 0.5 * width, cy - half)
    y1 = wp.min(py + 0.5 * width, cy + half)
    return horizon_split_rect(cam, 0.5 * (x0 + x1), 0.5 * (y0 + y1), wp.max(x1 - x0, 0.0),
                              wp.max(y1 - y0, 0.0))


_GOLDEN = wp.constant(wp.uint32(0x9E3779B1))
_PRIME = wp.constant(wp.uint32(0x85EBCA77))
_SALT = wp.constant(wp.uint32(0x68E31DA4))


@wp.func
def pixel_hash2(ix: int, iy: int, seed: int):
    """Two uniform floats in [0, 1) from a hash of (pixel, seed)."""
    h = lowbias32(wp.uint32(ix) * _GOLDEN ^ lowbias32(wp.uint32(iy) + wp.uint32(seed) * _PRIME))
    h2 = lowbias32(h ^ _SALT)
    return float(h >> wp.uint32(8)) * (1.0 / 16777216.0), \
        float(h2 >> wp.uint32(8)) * (1.0 / 16777216.0)


@wp.func
def pixel_sample(sp: SampleParams, ix: int, iy: int, s: int):
    """Sample ``s`` of pixel (ix, iy): (continuous px, py, filter weight)."""
    rx = wp.float32(0.0)
    ry = wp.float32(0.0)
    if sp.samples > 1:
        rx, ry = pixel_hash2(ix, iy, sp.seed)
    u = 0.5 + float(s) * sp.alpha[0] + rx
    v = 0.5 + float(s) * sp.alpha[1] + ry
    u = u - wp.floor(u)
    v = v - wp.floor(v)
    w = wp.float32(1.0)
    ox = u - 0.5
    oy = v - 0.5
    if sp.filter == FILTER_GAUSSIAN:
        ox = ox * (2.0 * GAUSSIAN_SUPPORT * sp.sigma)
        oy = oy * (2.0 * GAUSSIAN_SUPPORT * sp.sigma)
        w = wp.exp(-(ox * ox + oy * oy) / (2.0 * sp.sigma * sp.sigma))
    return float(ix) + 0.5 + ox, float(iy) + 0.5 + oy, w


@wp.kernel
def _rays_kernel(cam: CameraParams, sp: SampleParams, s: int, dirs: wp.array2d(dtype=wp.vec3),
                 weights: wp.array2d(dtype=float)):
    iy, ix = wp.tid()
    px, py, w = pixel_sample(sp, ix, iy, s)
    dirs[iy, ix] = primary_ray(cam, px, py)
    weights[iy, ix] = w


def ray_directions(cam: Camera, render: Render, t: float = 0.0, sample: int = 0,
                   device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """Primary ray directions (H, W, 3) and filter weights (H, W) of one sample (tests)."""
    w, h = render.width, render.height
    dirs = wp.empty((h, w), dtype=wp.vec3, device=device)
    weights = wp.empty((h, w), dtype=float, device=device)
    wp.launch(_rays_kernel, dim=(h, w),
              inputs=[camera_params(cam, w, h, t), sample_params(render), int(sample), dirs,
                      weights], device=device)
    return dirs.numpy(), weights.numpy()
