"""Sampling an `OceanFrame` at world points: bilinear, periodic, displacement-inverted.

Every cascade is a periodic patch, so a sample at world (x, z) wraps into the patch
(the grid is N x N with texel [iz, ix] at x = ix L / N, z = iz L / N). All texel
lookups use ``index & (N - 1)``: N must be a power of two, as the schema requires.

The surface is the displaced grid P(x0, z0) = (x0 + Dx, h, z0 + Dz) summed over
cascades (see `oceanwarp.ocean.frame`). The height *above a world point* (x, z) needs
the grid point x0 whose displaced image lands on x: ``x0 <- x - D(x0)``, a fixed-point
iteration that converges where the surface does not fold (|dD/dx| < 1).

Device functions (`@wp.func`, callable from any kernel):

- ``sample_cascade`` / ``sample_ocean``: bilinear vec8 of one / the first ``count``
  cascades at a *grid* point (x0, z0).
- ``invert_displacement``: the fixed-point iteration from a warm start.
- ``foam_at``: foam coverage at a *world* point.
- ``sample_normal``: the exact normal normalize(dP/dz x dP/dx) of a summed sample.
- ``world_slope_covariance``: finer waves' slope covariance carried from the grid to the
  world by a sample's Jacobian (the shading's and the reference's microfacet lobe).
- ``sample_pyramid``: a trilinear, footprint-filtered sample of the `FieldPyramid`
  (prefiltered levels of all cascades, foam included) for the renderer's shading.

Host wrappers (numpy in and out): `heights_at`, `surface_at` (above world points, with
the displacement inverted) and `displaced_at` (the displaced image of grid points). These
are the package's only bilinear samplers of a frame; the simulation, the renderer and the
mesh exports all sample through them. A host query that is not given its iteration count
uses DISPLACEMENT_ITERATIONS, the schema's default of ``render.displacement_iterations``.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ, OceanFrame, vec8
from oceanwarp.schema import Render

wp.set_module_options({"enable_backward": False})

MAX_CASCADES = 4
"""Cascades a `wp.vec4` of patch sizes can describe."""

DISPLACEMENT_ITERATIONS: int = Render.model_fields["displacement_iterations"].default
"""Fixed-point steps of `surface_at` / `heights_at` when the caller passes none: the
schema's default of render.displacement_iterations, so that a query without a config
inverts the displacement as a default render does (callers with a config pass theirs)."""

P_FOAM = F_DX
"""Pyramid texels reuse the Dx slot for foam coverage (shading needs no displacement);
the Dz slot is zero; every other slot is as in `OceanFrame.fields`."""


# ----------------------------------------------------------------------------- bilinear


@wp.func
def texel_weights(x: float, z: float, scale: float, mask: int):
    """The four texels around grid point (x, z) of a periodic grid with ``scale`` texels
    per metre and ``mask`` = n - 1, and the bilinear weights: (i0, i1, j0, j1, au, av)."""
    u = x * scale
    v = z * scale
    fu = wp.floor(u)
    fv = wp.floor(v)
    i0 = int(fu) & mask
    j0 = int(fv) & mask
    return i0, (i0 + 1) & mask, j0, (j0 + 1) & mask, u - fu, v - fv


@wp.func
def sample_cascade(fields: wp.array3d(dtype=vec8), c: int, patch: float, x: float, z: float):
    """Bilinear, periodically wrapped sample of cascade ``c`` at grid point (x, z) [m]."""
    n = fields.shape[1]
    i0, i1, j0, j1, au, av = texel_weights(x, z, float(n) / patch, n - 1)
    top = wp.lerp(fields[c, j0, i0], fields[c, j0, i1], au)
    bottom = wp.lerp(fields[c, j1, i0], fields[c, j1, i1], au)
    return wp.lerp(top, bottom, av)


@wp.func
def sample_ocean(fields: wp.array3d(dtype=vec8), patches: wp.vec4, count: int, x: float,
                 z: float):
    """Sum of the bilinear samples of the first ``count`` cascades at grid point (x, z)."""
    s = sample_cascade(fields, 0, patches[0], x, z)
    for c in range(1, count):
        s = s + sample_cascade(fields, c, patches[c], x, z)
    return s


@wp.func
def invert_displacement(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    x: float,
    z: float,
    x0: float,
    z0: float,
    iterations: int,
):
    """Fixed-point iteration x0 <- x - D(x0) from the guess (x0, z0).

    Returns ``(sample, x0, z0)``: the summed sample at the final grid point and that
    point; the displaced image of (x0, z0) is (x0 + sample[Dx], z0 + sample[Dz]).
    ``iterations + 1`` samples are taken.
    """
    gx = x0
    gz = z0
    s = sample_ocean(fields, patches, count, gx, gz)
    for _i in range(iterations):
        gx = x - s[F_DX]
        gz = z - s[F_DZ]
        s = sample_ocean(fields, patches, count, gx, gz)
    return s, gx, gz


@wp.func(inline=True)
def sample_normal(s: vec8):
    """Unit normal normalize(dP/dz x dP/dx) of a (summed) sample, from its exact tangents."""
    tx = wp.vec3(1.0 + s[F_DXX], s[F_HX], s[F_DXZ])
    tz = wp.vec3(s[F_DXZ], s[F_HZ], 1.0 + s[F_DZZ])
    n = wp.cross(tz, tx)
    length = wp.length(n)
    if length > 0.0:
        return n / length
    return wp.vec3(0.0, 1.0, 0.0)


JACOBIAN_MIN = wp.constant(0.05)
"""Smallest det A that `world_slope_covariance` inverts, where the surface nearly folds [1]."""


@wp.func(inline=True)
def world_slope_covariance(s: vec8, cov: wp.vec3):
    """The covariance (var_xx, var_zz, cov_xz) in world x and z of slopes that ride on
    the displaced surface of a (summed) sample ``s``, from their covariance ``cov`` over
    the grid.

    Waves finer than the sample are carried by its horizontal displacement: a ripple's
    grid slope g is the world slope A^-1 g, A = I + grad D the sample's Jacobian
    (symmetric: D is a gradient field), as `sample_normal`'s own slopes are. Its
    covariance is A^-1 cov A^-1: steeper where the resolved waves crowd the grid together
    (near crests, det A < 1), gentler where they spread it (troughs). Where the surface
    nearly folds (det A < `JACOBIAN_MIN`) A + delta I with det `JACOBIAN_MIN` is inverted
    instead (both eigenvalues raised alike, the well-resolved axis nearly unchanged).
    """
    a = 1.0 + s[F_DXX]
    b = s[F_DXZ]
    d = 1.0 + s[F_DZZ]
    det = a * d - b * b
    # branch-free (the shading runs lanes side by side): shift 0 where det >= JACOBIAN_MIN
    tr = a + d
    low = det < JACOBIAN_MIN
    shift = wp.where(low, 0.5 * (wp.sqrt(wp.max(tr * tr - 4.0 * (det - JACOBIAN_MIN), 0.0))
                                 - tr), 0.0)
    a = a + shift
    d = d + shift
    inv = 1.0 / wp.where(low, JACOBIAN_MIN, det)
    p = d * inv  # A^-1 = [[p, q], [q, r]]
    q = -b * inv
    r = a * inv
    return wp.vec3(p * p * cov[0] + 2.0 * p * q * cov[2] + q * q * cov[1],
                   q * q * cov[0] + 2.0 * q * r * cov[2] + r * r * cov[1],
                   p * q * cov[0] + (p * r + q * q) * cov[2] + q * r * cov[1])


@wp.func
def sample_foam(foam: wp.array3d(dtype=float), patches: wp.vec4, count: int, x0: float,
                z0: float):
    """Foam coverage in [0, 1] at grid point (x0, z0): 1 - prod_c (1 - foam_c)."""
    n = foam.shape[1]
    mask = n - 1
    clear = wp.float32(1.0)
    for c in range(count):
        i0, i1, j0, j1, au, av = texel_weights(x0, z0, float(n) / patches[c], mask)
        top = wp.lerp(foam[c, j0, i0], foam[c, j0, i1], au)
        bottom = wp.lerp(foam[c, j1, i0], foam[c, j1, i1], au)
        clear *= 1.0 - wp.clamp(wp.lerp(top, bottom, av), 0.0, 1.0)
    return 1.0 - clear


@wp.func
def foam_at(fields: wp.array3d(dtype=vec8), foam: wp.array3d(dtype=float), patches: wp.vec4,
            count: int, x: float, z: float, iterations: int):
    """Foam coverage in [0, 1] of the surface above world point (x, z)."""
    _s, gx, gz = invert_displacement(fields, patches, count, x, z, x, z, iterations)
    return sample_foam(foam, patches, count, gx, gz)


# ----------------------------------------------------------------------------- pyramid


@wp.func(inline=True)
def sample_level(data: wp.array(dtype=vec8), base: int, n: int, patch: float, x: float,
                  z: float):
    i0, i1, j0, j1, au, av = texel_weights(x, z, float(n) / patch, n - 1)
    bu = 1.0 - au
    bv = 1.0 - av
    r0 = base + j0 * n
    r1 = base + j1 * n
    return (data[r0 + i0] * (bu * bv) + data[r0 + i1] * (au * bv) + data[r1 + i0] * (bu * av)
            + data[r1 + i1] * (au * av))


@wp.func
def sample_pyramid(data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32), n: int,
                   levels: int, c: int, patch: float, x0: float, z0: float, lod: float):
    """Trilinear sample of cascade ``c`` of a `FieldPyramid` at grid point (x0, z0).

    ``lod`` is log2 of the filter footprint in texels of level 0 (<= 0: bilinear level 0).
    Slot ``P_FOAM`` holds foam; see `FieldPyramid`.
    """
    l = wp.clamp(lod, 0.0, float(levels - 1))
    l0 = int(wp.floor(l))
    f = l - float(l0)
    s = sample_level(data, offsets[c * levels + l0], n >> l0, patch, x0, z0)
    if f > 0.0:
        s1 = sample_level(data, offsets[c * levels + l0 + 1], n >> (l0 + 1), patch, x0, z0)
        s = wp.lerp(s, s1, f)
    return s


PYRAMID_CHUNK_CUDA = 1
"""Texels of a row per thread of the pyramid kernels on CUDA (one: a GPU wants threads);
on the CPU a thread takes a whole row, so a Warp thread's own cost (unravelling a 3-d
index by integer divisions) is paid per row, not per texel (the level-0 copy of 3 x 256^2
texels took 2.9 ms per frame one texel per thread)."""


def _pyramid_chunk(device, n: int) -> int:
    """Texels of a row per thread of the pyramid kernels on ``device`` for rows of n."""
    return PYRAMID_CHUNK_CUDA if wp.get_device(device).is_cuda else max(int(n), 1)


@wp.kernel
def _pyramid_base(fields: wp.array3d(dtype=vec8), foam: wp.array3d(dtype=float),
                  data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32), levels: int,
                  chunk: int):
    """Level 0: the frame's texels with foam in ``P_FOAM`` and Dz zeroed, ``chunk``
    texels of row j per thread (c, j, k)."""
    c, j, k = wp.tid()
    n = fields.shape[1]
    row = offsets[c * levels] + j * n
    for i in range(k * chunk, wp.min((k + 1) * chunk, n)):
        s = fields[c, j, i]
        s[P_FOAM] = foam[c, j, i]
        s[F_DZ] = 0.0
        data[row + i] = s


@wp.kernel
def _pyramid_reduce(data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32), n: int,
                    levels: int, level: int, chunk: int):
    """Level ``level`` from ``level - 1`` with the separable [1 2 1] / 4 tent, wrapped
    (``chunk`` texels of row j per thread (c, j, k)).

    Texel i of a level sits at the position of texel 2 i of the level below, so every
    level keeps the corner-aligned texel positions x = i L / n_level.
    """
    c, j, k = wp.tid()
    src_n = n >> (level - 1)
    dst_n = n >> level
    src = offsets[c * levels + level - 1]
    dst = offsets[c * levels + level] + j * dst_n
    mask = src_n - 1
    for i in range(k * chunk, wp.min((k + 1) * chunk, dst_n)):
        acc = vec8()
        for dj in range(-1, 2):
            wj = 0.5 - 0.25 * float(wp.abs(dj))
            row = ((2 * j + dj) & mask) * src_n
            for di in range(-1, 2):
                wi = 0.5 - 0.25 * float(wp.abs(di))
                acc = acc + (wj * wi) * data[src + row + ((2 * i + di) & mask)]
        data[dst + i] = acc


class FieldPyramid:
    """Prefiltered levels of every cascade of a frame, for footprint-filtered shading.

    Level 0 is the frame itself (foam in slot ``P_FOAM``); level l has N / 2^l texels
    per side, down to 1 x 1 (the mean). Allocated once for (cascades, N); call
    `update` with each frame. Averaging the derivative slots is exact: the derivative of
    the filtered surface is the filtered derivative, so normals from a filtered sample are
    the normals of the filtered surface.
    """

    def __init__(self, cascades: int, n: int, device="cpu"):
        if n < 1 or n & (n - 1):
            raise ValueError(f"grid size must be a power of two, got {n}")
        self.cascades = int(cascades)
        self.n = int(n)
        self.levels = int(round(math.log2(n))) + 1
        self.device = wp.get_device(device)
        offsets = []
        total = 0
        for _c in range(self.cascades):
            for level in range(self.levels):
                offsets.append(total)
                total += (self.n >> level) ** 2
        self.offsets = wp.array(np.asarray(offsets, dtype=np.int32), dtype=wp.int32,
                                device=self.device)
        self.data = wp.zeros(total, dtype=vec8, device=self.device)

    def update(self, frame: OceanFrame) -> None:
        """Rebuild every level from ``frame`` (same cascades and N as at construction)."""
        c, n = frame.fields.shape[0], frame.fields.shape[1]
        if (c, n) != (self.cascades, self.n):
            raise ValueError(
                f"frame has {c} cascades of {n}^2, pyramid was built for "
                f"{self.cascades} of {self.n}^2"
            )
        chunk = _pyramid_chunk(self.device, n)
        wp.launch(_pyramid_base, dim=(c, n, (n + chunk - 1) // chunk),
                  inputs=[frame.fields, frame.foam, self.data, self.offsets, self.levels,
                          chunk], device=self.device)
        for level in range(1, self.levels):
            m = self.n >> level
            chunk = _pyramid_chunk(self.device, m)
            wp.launch(_pyramid_reduce, dim=(c, m, (m + chunk - 1) // chunk),
                      inputs=[self.data, self.offsets, self.n, self.levels, level, chunk],
                      device=self.device)


# ----------------------------------------------------------------------------- host


def patch_vector(frame: OceanFrame) -> wp.vec4:
    """The frame's patch sizes [m] as a `wp.vec4` (unused slots 1.0)."""
    sizes = list(frame.patch_sizes)
    if not 1 <= len(sizes) <= MAX_CASCADES:
        raise ValueError(f"a frame has 1 to {MAX_CASCADES} cascades, got {len(sizes)}")
    if len(sizes) != frame.fields.shape[0]:
        raise ValueError(
            f"frame has {frame.fields.shape[0]} cascades but {len(sizes)} patch sizes"
        )
    return wp.vec4(*(sizes + [1.0] * (MAX_CASCADES - len(sizes))))


@wp.kernel
def _surface_kernel(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    iterations: int,
    heights: wp.array(dtype=float),
    normals: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    s, _gx, _gz = invert_displacement(fields, patches, count, xs[i], zs[i], xs[i], zs[i],
                                      iterations)
    heights[i] = s[F_H]
    normals[i] = sample_normal(s)


@wp.kernel
def _displacement_kernel(
    fields: wp.array3d(dtype=vec8),
    patches: wp.vec4,
    count: int,
    xs: wp.array(dtype=float),
    zs: wp.array(dtype=float),
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    s = sample_ocean(fields, patches, count, xs[i], zs[i])
    out[i] = wp.vec3(s[F_DX], s[F_H], s[F_DZ])


def _query(frame: OceanFrame, xs, zs, cascades: int | None, device):
    """(shape, size, cascade count, device, fields, xs, zs) of a host query; None arrays
    when the broadcast shape is empty."""
    xs = np.asarray(xs, dtype=np.float32)
    zs = np.asarray(zs, dtype=np.float32)
    shape = np.broadcast_shapes(xs.shape, zs.shape)
    count = frame.fields.shape[0] if cascades is None else int(cascades)
    if not 1 <= count <= frame.fields.shape[0]:
        raise ValueError(f"cascades must be in [1, {frame.fields.shape[0]}], got {count}")
    size = int(np.prod(shape))
    if size == 0:
        return shape, 0, count, None, None, None, None
    device = frame.device if device is None else wp.get_device(device)
    fields = frame.fields if frame.fields.device == device else frame.fields.to(device)
    x = wp.array(np.ascontiguousarray(np.broadcast_to(xs, shape)).reshape(-1), dtype=float,
                 device=device)
    z = wp.array(np.ascontiguousarray(np.broadcast_to(zs, shape)).reshape(-1), dtype=float,
                 device=device)
    return shape, size, count, device, fields, x, z


def surface_at(frame: OceanFrame, xs, zs, iterations: int = DISPLACEMENT_ITERATIONS,
               cascades: int | None = None, device=None) -> tuple[np.ndarray, np.ndarray]:
    """Heights [m] and unit normals of the surface above world points (xs, zs) [m].

    ``xs``/``zs`` broadcast to one shape S; returns float32 arrays of shape S and S + (3,).
    ``iterations`` fixed-point steps invert the displacement (default: the schema's
    render.displacement_iterations default). ``cascades`` limits the sum to the first
    cascades (default: all). ``device`` defaults to the frame's.
    """
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    shape, size, count, device, fields, x, z = _query(frame, xs, zs, cascades, device)
    if size == 0:
        return np.zeros(shape, np.float32), np.zeros((*shape, 3), np.float32)
    heights = wp.empty(size, dtype=float, device=device)
    normals = wp.empty(size, dtype=wp.vec3, device=device)
    wp.launch(_surface_kernel, dim=size,
              inputs=[fields, patch_vector(frame), count, x, z, int(iterations), heights,
                      normals], device=device)
    return heights.numpy().reshape(shape), normals.numpy().reshape(*shape, 3)


def heights_at(frame: OceanFrame, xs, zs, iterations: int = DISPLACEMENT_ITERATIONS,
               cascades: int | None = None, device=None) -> np.ndarray:
    """Heights [m] of the displaced surface above world points (xs, zs) [m] (numpy)."""
    return surface_at(frame, xs, zs, iterations, cascades, device)[0]


def displaced_at(frame: OceanFrame, xs, zs, cascades: int | None = None,
                 device=None) -> np.ndarray:
    """Displaced positions P = (x + Dx, h, z + Dz) [m] of *undisplaced* grid points (xs, zs).

    The forward map of the surface (no inversion): ``xs``/``zs`` broadcast to one shape S
    (pass xs[None, :] and zs[:, None] for a grid); the bilinear samples are summed over
    the first ``cascades`` (default: all) and added to (xs, zs) in float64. Returns float64
    of shape S + (3,).
    """
    shape, size, count, device, fields, x, z = _query(frame, xs, zs, cascades, device)
    if size == 0:
        return np.zeros((*shape, 3), np.float64)
    d = wp.empty(size, dtype=wp.vec3, device=device)
    wp.launch(_displacement_kernel, dim=size,
              inputs=[fields, patch_vector(frame), count, x, z, d], device=device)
    out = d.numpy().astype(np.float64).reshape(*shape, 3)
    out[..., 0] += np.broadcast_to(np.asarray(xs, dtype=np.float64), shape)
    out[..., 2] += np.broadcast_to(np.asarray(zs, dtype=np.float64), shape)
    return out


@wp.kernel
def _world_slope_covariance_kernel(grad: wp.array(dtype=wp.vec3), cov: wp.array(dtype=wp.vec3),
                                   out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    s = vec8()
    s[F_DXX] = grad[i][0]
    s[F_DZZ] = grad[i][1]
    s[F_DXZ] = grad[i][2]
    out[i] = world_slope_covariance(s, cov[i])


def world_slope_covariance_np(grad_d, cov, device=None) -> np.ndarray:
    """`world_slope_covariance` on the host: ``grad_d`` (..., 3) the displacement's
    derivatives (dDx/dx, dDz/dz, dDx/dz) [1], ``cov`` (..., 3) grid slope covariances
    (var_xx, var_zz, cov_xz) [1], broadcast together; float32 of the broadcast shape."""
    g, c = np.broadcast_arrays(np.asarray(grad_d, np.float32), np.asarray(cov, np.float32))
    shape = g.shape
    out = wp.empty(int(np.prod(shape[:-1])), dtype=wp.vec3, device=device)
    wp.launch(_world_slope_covariance_kernel, dim=out.shape[0],
              inputs=[wp.array(g.reshape(-1, 3), dtype=wp.vec3, device=device),
                      wp.array(c.reshape(-1, 3), dtype=wp.vec3, device=device), out],
              device=device)
    return out.numpy().reshape(shape)


def analytic_frame(
    waves,
    patch_size: float = 64.0,
    n: int = 128,
    choppiness: float = 1.0,
    cascades: int = 1,
    cascade_ratio: float = 7.3,
    time: float = 0.0,
    foam_threshold: float | None = None,
    device="cpu",
) -> OceanFrame:
    """An `OceanFrame` of exact periodic sinusoids, for tests, benchmarks and debugging.

    ``waves`` is a list of (amplitude [m], mx, mz, phase [rad]) with integer mode numbers:
    h = A cos(kx x + kz z + phase), k = 2 pi (mx, mz) / patch_size, so the patch tiles.
    Displacement D = -choppiness A (k / |k|) sin(...) (crests sharpen) and every slot holds
    its exact derivative, sampled on the grid of cascade 0. Further cascades (``cascades``
    > 1) are zero-valued patches of side patch_size / cascade_ratio^c. ``foam_threshold``:
    foam = clip((threshold - J) / threshold, 0, 1), else none.
    """
    idx = np.arange(n, dtype=np.float64) * patch_size / n
    x, z = np.meshgrid(idx, idx, indexing="xy")  # [iz, ix]
    f = np.zeros((cascades, n, n, 8), dtype=np.float64)
    for amplitude, mx, mz, phase in waves:
        kx = 2.0 * np.pi * mx / patch_size
        kz = 2.0 * np.pi * mz / patch_size
        k = math.hypot(kx, kz)
        if k == 0.0:
            raise ValueError("a wave needs a non-zero mode (mx, mz)")
        theta = kx * x + kz * z + phase
        c, s = np.cos(theta), np.sin(theta)
        lam = choppiness * amplitude
        f[0, ..., F_H] += amplitude * c
        f[0, ..., F_DX] += -lam * kx / k * s
        f[0, ..., F_DZ] += -lam * kz / k * s
        f[0, ..., F_HX] += -amplitude * kx * s
        f[0, ..., F_HZ] += -amplitude * kz * s
        f[0, ..., F_DXX] += -lam * kx * kx / k * c
        f[0, ..., F_DZZ] += -lam * kz * kz / k * c
        f[0, ..., F_DXZ] += -lam * kx * kz / k * c
    foam = np.zeros((cascades, n, n), dtype=np.float32)
    if foam_threshold is not None:
        jac = (1 + f[0, ..., F_DXX]) * (1 + f[0, ..., F_DZZ]) - f[0, ..., F_DXZ] ** 2
        foam[0] = np.clip((foam_threshold - jac) / foam_threshold, 0.0, 1.0)
    sizes = tuple(patch_size / cascade_ratio**c for c in range(cascades))
    return OceanFrame(
        time=time,
        patch_sizes=sizes,
        fields=wp.array(f.astype(np.float32), dtype=vec8, device=device),
        foam=wp.array(foam, dtype=float, device=device),
    )


__all__ = [
    "analytic_frame",
    "F_DX", "F_DXX", "F_DXZ", "F_DZ", "F_DZZ", "F_H", "F_HX", "F_HZ", "MAX_CASCADES",
    "DISPLACEMENT_ITERATIONS", "P_FOAM", "FieldPyramid", "displaced_at", "foam_at",
    "heights_at", "invert_displacement", "patch_vector", "sample_cascade", "sample_foam",
    "sample_level", "sample_normal", "sample_ocean", "sample_pyramid", "surface_at",
    "texel_weights",
]
