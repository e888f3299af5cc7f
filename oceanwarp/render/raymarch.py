"""Primary rays against the displaced ocean surface: slab clip, safe march, bracket, refine.

The surface the rays see is the sum of the first ``render.march_cascades`` cascades
(shading uses all of them). Along a ray the signed gap is f(t) = side (y(t) - H(x(t), z(t)))
with side = +1 for a camera above the water and -1 below it, so f > 0 before the hit.

1. **Slab clip.** The surface lies in [h_min, h_max] (sums over the march cascades of
   each cascade's extremes, `SurfaceBounds`). The march starts where the ray enters the
   slab and ends where it leaves it, at ``render.max_distance`` or at the nearest scene
   object. A ray above the slab going up (below it going down, under water) never hits.
   Leaving through the far side of the slab guarantees a crossing.
2. **Step.** The height difference alone overshoots steep waves (the seed's holes); the
   slope bound 1/sqrt(1 + max|grad H|^2) is safe but slow. The step here uses what the
   sample knows exactly -- the closing rate c = -df/dt from the local slope of the
   displaced surface -- plus the frame's curvature bound k of the first cascade
   (`SurfaceBounds.curvature`, the largest change of slope per metre between
   neighbouring displaced texels): along the ray the gap can shrink by at most
   c s + k |d_xz|^2 s^2 / 2 over a step s, so the step that can consume at most the
   fraction ``render.march_safety`` of the gap is the root of
   safety f = c s + k |d_xz|^2 s^2 / 2. Far from the surface (safety f > 2 r) the finer
   cascades, whose heights span r together, are budgeted by that range (safety f - r)
   rather than by their curvature; near it their crests may be stepped through (an
   error below their height range). Where the first cascade is flat at the scale of the
   predicted crossing f / c (k f < 2 ``PROBE_FLATNESS`` c^2), the step is a Newton probe
   ``PROBE_OVERSHOOT`` times past it, which brackets the crossing at once. Every step is
   at least ``FOOTPRINT_STEP`` pixel footprints (t times the pixel angle).
3. **Beam (CPU).** The ``CPU_LANES`` rays of a group first march together as one beam
   (`beam_kernel`, eight groups per thread in lock-step, before the lanes' kernel):
   the middle ray's gap less a margin covering every lane (their sideways spread r at
   t, where the surface can be higher by |grad H| r + k r^2 / 2, plus their vertical
   spread). One sample per step serves the whole group; the lanes take over where the
   probes start or where the margin eats the budget.
4. **Far field.** A ray still marching after ``RELAX_AFTER`` steps (grazing, far away)
   accepts crests that poke less than ``render.crest_tolerance`` pixel footprints above
   it (below what its pixel can show): that allowance joins the budget, and its curvature bound
   becomes that of the coarsest `FieldPyramid` level that stays within the allowance
   of the surface (`SurfaceBounds.lod_residual`, `lod_curvature`). A finer cascade leaves
   the march beyond the distance where its height range is ``FADE_PIXELS`` pixels.
5. **Bracket.** The first sample with f <= 0 brackets the crossing with the previous
   one. A ray that runs out of ``render.max_steps`` jumps to the far end of its slab
   interval when a crossing is certain there.
6. **Refine.** For at most ``render.refine_steps``: a Newton step from the last
   evaluation where it stays in the bracket, else Illinois false position, else
   bisection. A lane is done once the distance to the crossing along the ray,
   |f| / |df/dt|, is below the tolerance -- ``REFINE_TOLERANCE`` (0.5 mm), or
   ``REFINE_PIXELS`` of the pixel footprint where that is larger (far away, where float32
   cannot resolve 0.5 mm along t either) -- or once the curvature bound guarantees that
   the Newton step from the last evaluation lands within it. Either test also needs the
   evaluation's inversion step dg to be short (k |dg|^2 below the tolerance): after a
   long step the first-order inversion can be off by more than the tolerance.

Heights at a world point need the choppy displacement inverted (x0 + D(x0) = x). Along
a ray consecutive samples are close, so every evaluation is warm-started from the
displacement found at the previous one (in refinement: interpolated between the
bracket's ends) and takes one Newton step of the inversion with the sample's own
Jacobian (`newton_surface`): one sample per evaluation, quadratic convergence. A march
sample that reports a crossing is confirmed with a second Newton step.
``render.displacement_iterations`` is the fixed-point count where a height is needed
from scratch (the renderer's eye-above-water test).

Rays that go below the horizon but find no surface before ``max_distance`` are given
the mean plane y = 0 beyond it (status ``HIT_FAR``): there the waves are far below a
pixel and the shading treats the sea as a BRDF (`renderer`).

On the CPU each Warp thread marches ``CPU_LANES`` neighbouring pixels of a row in
lock-step (independent dependency chains that the core overlaps; the loop body is
branch-free across lanes); on CUDA one pixel per thread. The kernel is generated per
(lane count, march cascades).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ, OceanFrame
from oceanwarp.ocean.frame import vec8 as Vec8
from oceanwarp.ocean.sampling import FieldPyramid, patch_vector, sample_pyramid, texel_weights
from oceanwarp.render.camera import CameraParams, SampleParams, pixel_sample, primary_ray
from oceanwarp.render.scene import ObjectParams, trace_objects

wp.set_module_options({"enable_backward": False})

CPU_FLAGS = ("-march=native -ffp-contract=fast -mllvm=-inline-threshold=9000"
             " -mllvm=-inline-cold-callsite-threshold=3000 -mllvm=-slp-recursion-max-depth=24")
"""CPU compiler flags of the march kernel: Warp's high inlining thresholds (`surface_newton`
and the slab test are inlined), fused multiply-adds, and a deep SLP vectorizer search (24;
Warp's default of 4 leaves the lanes' arithmetic scalar). With the lane loop split into
branch-free phases, the vectorizer puts the lanes' arithmetic in shared vector
instructions: the 1080p march took 40 % less time than with Warp's default flags. The
shading module keeps LLVM's default inlining, which measured about 10 % faster there."""
CPU_LANES = 8
"""Pixels marched in lock-step by one Warp thread on the CPU."""
CUDA_LANES = 1
"""Pixels per thread on CUDA devices."""

FOOTPRINT_STEP = wp.constant(0.5)
"""Smallest march step in pixel footprints (t x pixel angle) [1]."""
MIN_STEP = wp.constant(1.0e-4)
"""Smallest march step [m], for rays starting at the eye."""
PROBE_OVERSHOOT = wp.constant(1.5)
"""Newton probe length over the predicted distance to the crossing [1]."""
PROBE_FLATNESS = wp.constant(0.25)
"""A probe is taken where the curvature bound lets the surface leave its tangent plane by
at most this fraction of the gap over the predicted distance to the crossing [1]."""
NEWTON_MIN_JACOBIAN = wp.constant(0.05)
"""Jacobian below which the Newton inversion step falls back to a fixed-point step."""
REFINE_TOLERANCE = wp.constant(5.0e-4)
"""Distance to the crossing along the ray [m] below which a refined lane stops early."""
REFINE_PIXELS = wp.constant(1.0 / 1024.0)
"""... or this fraction of the pixel footprint there, where that is larger [1]."""
RELAX_AFTER = wp.constant(6)
"""March steps after which a ray accepts sub-pixel crest misses (``render.crest_tolerance``)."""
LOD_MARGIN = 1.1
"""Safety factor on the tabulated level residuals and curvatures (sampled maxima) [1]."""
FADE_PIXELS = 2.0
"""A finer cascade leaves the march where its height range is this many pixels [1]."""
CLOSING_MIN = wp.constant(0.05)
"""Floor on |df/dt| in that distance estimate (near-tangent rays are ill-conditioned) [1]."""

HIT_NONE = wp.constant(0)
HIT_SURFACE = wp.constant(1)
HIT_FAR = wp.constant(2)

_DONE = wp.constant(0)
_MARCHING = wp.constant(1)
_BRACKET = wp.constant(2)
_HIT = wp.constant(3)


MAX_LOD = 16
LodVec = wp.types.vector(length=MAX_LOD, dtype=wp.float32)

BEAMS = 8
"""Beams (groups of ``CPU_LANES`` rays) marched in lock-step by one thread of `beam_kernel`."""
BeamVec = wp.types.vector(length=16, dtype=wp.float32)
"""Per group: the beam's result for `march_kernel` (and its set-up, in between)."""
B_T, B_UX, B_UZ, B_TQ, B_HQ, B_GXQ, B_GZQ, B_UXQ, B_UZQ, B_STEPS = (wp.constant(i)
                                                                    for i in range(10))
B_DX, B_DY, B_DZ, B_T_END, B_SPREAD_XZ, B_SPREAD_Y = (wp.constant(i) for i in range(10, 16))


@wp.struct
class MarchParams:
    """Per-frame march settings (from `render` and the frame's `SurfaceBounds`)."""

    patches: wp.vec4
    cascades: int
    """Cascades summed while marching."""
    max_distance: float
    max_steps: int
    safety: float
    refine_steps: int
    crest_tolerance: float
    """Pixel footprints by which a relaxed (far, grazing) ray may pass into a crest [1]."""
    side: float
    """+1 camera above the surface, -1 below."""
    h_min: float
    h_max: float
    """Slab of the march surface [m]."""
    curvature: float
    """Curvature bound of the first (largest) cascade [1/m]."""
    curvature_all: float
    """Sum of the curvature bounds of all march cascades [1/m]."""
    ranges: wp.vec4
    """Height range (max - min) of each march cascade [m]."""
    fade: wp.vec4
    """Distance beyond which each cascade is left out of the march [m] (the first: never)."""
    lod_count: int
    lod_residual: LodVec
    """Per pyramid level of the first cascade: largest |h - h_level| [m] (increasing)."""
    lod_curvature: LodVec
    """Per pyramid level of the first cascade: its curvature bound [1/m] (decreasing)."""


@dataclass(frozen=True)
class SurfaceBounds:
    """Extremes of a frame's cascades (host side)."""

    h_min: np.ndarray
    """Per cascade minimum height [m]."""
    h_max: np.ndarray
    """Per cascade maximum height [m]."""
    slope_rms: np.ndarray
    """Per cascade RMS slope of the displaced surface [1]."""
    curvature: np.ndarray
    """Per cascade largest change of the displaced surface's slope per metre [1/m], between
    neighbouring texels: the curvature bound of the (bilinear) surface the march sees."""
    lod_residual: np.ndarray | None = None
    """First cascade, per `FieldPyramid` level: largest height difference to level 0 [m]."""
    lod_curvature: np.ndarray | None = None
    """First cascade, per level: curvature bound of that filtered surface [1/m]."""

    def slab(self, cascades: int) -> tuple[float, float]:
        """[h_min, h_max] of the sum of the first ``cascades`` cascades [m]."""
        lo = float(np.sum(self.h_min[:cascades]))
        hi = float(np.sum(self.h_max[:cascades]))
        pad = 1e-4 * max(1.0, hi - lo)
        return lo - pad, hi + pad


@wp.func
def _slope2(s: Vec8):
    """Squared slope |grad H|^2 of the displaced surface of a sample, from its tangents."""
    tx = wp.vec3(1.0 + s[F_DXX], s[F_HX], s[F_DXZ])
    tz = wp.vec3(s[F_DXZ], s[F_HZ], 1.0 + s[F_DZZ])
    n = wp.cross(tz, tx)
    ny2 = wp.max(n[1] * n[1], 1.0e-12)
    return (n[0] * n[0] + n[2] * n[2]) / ny2


@wp.func
def _world_slope(s: Vec8):
    """World-space gradient (dH/dx, dH/dz) of the displaced surface at a sample."""
    a = 1.0 + s[F_DXX]
    b = s[F_DXZ]
    d = 1.0 + s[F_DZZ]
    det = a * d - b * b
    inv = 1.0 / wp.where(wp.abs(det) > 1.0e-3, det, 1.0e-3)
    return wp.vec2((d * s[F_HX] - b * s[F_HZ]) * inv, (a * s[F_HZ] - b * s[F_HX]) * inv)


BOUNDS_CHUNK = 16
"""Texels of a row that one thread of the bounds kernels reduces on CUDA: (cascade, row,
chunk) threads keep a GPU busy (one thread per row left an H100 at 2.7 ms for N = 512).
On the CPU a thread takes a whole row (fewer atomics; a launch is one serial loop)."""


@wp.kernel
def _bounds_kernel(fields: wp.array3d(dtype=Vec8), patches: wp.vec4, chunk: int,
                   out: wp.array2d(dtype=float)):
    """Per (cascade, row, chunk of columns): min h, max h, sum of squared slopes, largest
    slope change per metre, combined per row by atomics into ``out`` (`_bounds_init`)."""
    c, j, k = wp.tid()
    n = fields.shape[2]
    texel = patches[c] / float(n)
    jn = (j + 1) % n
    lo = wp.float32(1.0e30)
    hi = wp.float32(-1.0e30)
    s2 = wp.float32(0.0)
    kappa = wp.float32(0.0)
    for i in range(k * chunk, wp.min((k + 1) * chunk, n)):
        s = fields[c, j, i]
        lo = wp.min(lo, s[F_H])
        hi = wp.max(hi, s[F_H])
        s2 += _slope2(s)
        g = _world_slope(s)
        sx = fields[c, j, (i + 1) % n]
        sz = fields[c, jn, i]
        # World distance to the neighbours' displaced positions (the patch wraps).
        lx = wp.length(wp.vec2(texel + sx[F_DX] - s[F_DX], sx[F_DZ] - s[F_DZ]))
        lz = wp.length(wp.vec2(sz[F_DX] - s[F_DX], texel + sz[F_DZ] - s[F_DZ]))
        kx = wp.length(_world_slope(sx) - g) / wp.max(lx, 1.0e-6)
        kz = wp.length(_world_slope(sz) - g) / wp.max(lz, 1.0e-6)
        kappa = wp.max(kappa, wp.max(kx, kz))
    # The chunks of a row meet in its output row (min and max are exact in any order).
    row = c * n + j
    wp.atomic_min(out, row, 0, lo)
    wp.atomic_max(out, row, 1, hi)
    wp.atomic_add(out, row, 2, s2)
    wp.atomic_max(out, row, 3, kappa)


@wp.kernel
def _bounds_init(out: wp.array2d(dtype=float)):
    i = wp.tid()
    out[i, 0] = 1.0e30
    out[i, 1] = -1.0e30
    out[i, 2] = 0.0
    out[i, 3] = 0.0


@wp.kernel
def _lod_kernel(data: wp.array(dtype=Vec8), offsets: wp.array(dtype=wp.int32), n: int,
                levels: int, patch: float, chunks: int, out: wp.array3d(dtype=float)):
    """Per (level, row of level 0, chunk of columns): height residual to level 0, and that
    level's curvature.

    The residual is sampled on every second texel of every second row of level 0.
    """
    lv, j, k = wp.tid()
    texel0 = patch / float(n)
    e = wp.float32(0.0)
    if j % 2 == 0:
        span = (n + chunks - 1) // chunks
        for i in range(k * span, wp.min((k + 1) * span, n)):
            if i % 2 == 0:
                h0 = data[offsets[0] + j * n + i][F_H]
                hl = sample_pyramid(data, offsets, n, levels, 0, patch, float(i) * texel0,
                                    float(j) * texel0, float(lv))[F_H]
                e = wp.max(e, wp.abs(h0 - hl))
    kappa = wp.float32(0.0)
    nl = n >> lv
    if j < nl:
        base = offsets[lv]
        texel = patch / float(nl)
        jn = (j + 1) % nl
        span_l = (nl + chunks - 1) // chunks
        for i in range(k * span_l, wp.min((k + 1) * span_l, nl)):
            s = data[base + j * nl + i]
            g = _world_slope(s)
            kx = wp.length(_world_slope(data[base + j * nl + (i + 1) % nl]) - g)
            kz = wp.length(_world_slope(data[base + jn * nl + i]) - g)
            kappa = wp.max(kappa, wp.max(kx, kz) / texel)
    wp.atomic_max(out, lv, j, 0, e)  # out starts at 0 and both are >= 0
    wp.atomic_max(out, lv, j, 1, kappa)


def surface_bounds(frame: OceanFrame, pyramid: FieldPyramid | None = None,
                   chunk: int | None = None) -> SurfaceBounds:
    """Per-cascade height extremes, RMS slopes and curvature bounds of ``frame``.

    With the frame's ``pyramid`` (already updated) it also tabulates, for the first cascade,
    the residual and the curvature of every filtered level (relaxed far-field steps).
    ``chunk``: texels per thread (default `BOUNDS_CHUNK` on CUDA, a whole row on the CPU);
    the tables do not depend on it.
    """
    c, n = frame.fields.shape[0], frame.fields.shape[1]
    if chunk is None:
        chunk = BOUNDS_CHUNK if frame.fields.device.is_cuda else n
    chunk = max(1, min(int(chunk), n))
    chunks = (n + chunk - 1) // chunk
    # Per-row results, small to read back (a pageable copy of per-chunk partials took
    # 7 ms on an H200).
    rows = wp.empty((c * n, 4), dtype=float, device=frame.device)
    wp.launch(_bounds_init, dim=c * n, inputs=[rows], device=frame.device)
    wp.launch(_bounds_kernel, dim=(c, n, chunks),
              inputs=[frame.fields, patch_vector(frame), chunk, rows], device=frame.device)
    lod = None
    if pyramid is not None:
        levels = min(pyramid.levels, MAX_LOD)
        lod = wp.zeros((levels, n, 2), dtype=float, device=frame.device)
        wp.launch(_lod_kernel, dim=(levels, n, chunks),
                  inputs=[pyramid.data, pyramid.offsets, n, pyramid.levels,
                          float(frame.patch_sizes[0]), chunks, lod], device=frame.device)
    r = rows.numpy().reshape(c, n, 4)  # one wait for both kernels
    lod_residual = lod_curvature = None
    if lod is not None:
        table = lod.numpy().max(axis=1).astype(np.float64)
        lod_residual = np.maximum.accumulate(table[:, 0]) * LOD_MARGIN
        lod_curvature = np.minimum.accumulate(table[:, 1]) * LOD_MARGIN
        lod_residual[0] = 0.0
        lod_curvature[0] = r[0, :, 3].max()
    return SurfaceBounds(
        h_min=r[:, :, 0].min(axis=1).astype(np.float64),
        h_max=r[:, :, 1].max(axis=1).astype(np.float64),
        slope_rms=np.sqrt(r[:, :, 2].sum(axis=1) / (n * n)).astype(np.float64),
        curvature=r[:, :, 3].max(axis=1).astype(np.float64),
        lod_residual=lod_residual,
        lod_curvature=lod_curvature,
    )


# ----------------------------------------------------------------------------- device


@wp.func
def slab_interval(oy: float, dy: float, side: float, h_min: float, h_max: float,
                  tmax: float):
    """(t_in, t_out, crosses) of a ray in the surface slab, clipped to [0, tmax].

    ``crosses`` is 1 when the ray leaves the slab on the far side before tmax (a hit is
    then certain). t_out < t_in means no hit is possible.
    """
    y = side * oy
    v = side * dy
    top = h_max
    bottom = h_min
    if side < 0.0:
        top = -h_min
        bottom = -h_max
    t_in = wp.float32(0.0)
    t_out = float(tmax)
    crosses = wp.int32(0)
    if v < 0.0:
        t_in = wp.max((y - top) / (-v), 0.0)
        t_exit = (y - bottom) / (-v)
        if t_exit <= tmax:
            t_out = t_exit
            crosses = 1
    else:
        if y >= top:
            return 1.0, -1.0, 0
        if v > 0.0:
            t_out = wp.min((top - y) / v, tmax)
    return t_in, wp.min(t_out, tmax), crosses


@wp.func
def newton_surface(s: Vec8, px: float, pz: float, gx: float, gz: float):
    """The surface under world (px, pz) from a sample at grid point (gx, gz), to first order.

    One Newton step of the displacement inversion: the residual r = (px, pz) - (g + D(g))
    is mapped back through the sample's 2x2 Jacobian A = I + grad D, dg = A^-1 r, and the
    height is extrapolated along the grid slope: H = h(g) + grad h . dg. The world-space
    gradient of H is A^-T grad h (A is symmetric). Where the surface nearly folds
    (det A < NEWTON_MIN_JACOBIAN) it falls back to the fixed-point step dg = r.
    Returns (H, gx + dgx, gz + dgz, dH/dx, dH/dz). (The march kernel inlines the same
    arithmetic: a call per lane costs more than the arithmetic.)
    """
    rx = px - (gx + s[F_DX])
    rz = pz - (gz + s[F_DZ])
    a = 1.0 + s[F_DXX]
    b = s[F_DXZ]
    d = 1.0 + s[F_DZZ]
    det = a * d - b * b
    ok = det > NEWTON_MIN_JACOBIAN
    inv = 1.0 / wp.where(ok, det, 1.0)
    ia = wp.where(ok, d * inv, 1.0)
    ib = wp.where(ok, -b * inv, 0.0)
    id = wp.where(ok, a * inv, 1.0)
    dgx = ia * rx + ib * rz
    dgz = ib * rx + id * rz
    hx = s[F_HX]
    hz = s[F_HZ]
    return (s[F_H] + hx * dgx + hz * dgz, gx + dgx, gz + dgz, ia * hx + ib * hz,
            ib * hx + id * hz)


@wp.func
def surface_newton(fields: wp.array3d(dtype=Vec8), scale: wp.vec4, count: int, px: float,
                   pz: float, gx: float, gz: float):
    """Sample the first ``count`` cascades at grid point (gx, gz) and take one Newton step.

    Returns (H, new gx, new gz, dH/dx, dH/dz, 0, 0, 0) as a vec8 (see `newton_surface`);
    ``scale`` holds N / patch of each cascade.
    """
    mask = fields.shape[1] - 1
    sm = Vec8()
    for c in range(count):
        i0, i1, j0, j1, au, av = texel_weights(gx, gz, scale[c], mask)
        bu = 1.0 - au
        bv = 1.0 - av
        sm = (sm + fields[c, j0, i0] * (bu * bv) + fields[c, j0, i1] * (au * bv)
              + fields[c, j1, i0] * (bu * av) + fields[c, j1, i1] * (au * av))
    h, ngx, ngz, hx, hz = newton_surface(sm, px, pz, gx, gz)
    return Vec8(h, ngx, ngz, hx, hz, 0.0, 0.0, 0.0)


@wp.func
def march_scale(fields: wp.array3d(dtype=Vec8), mp: MarchParams):
    """Texels per metre (N / patch) of each cascade."""
    n = float(fields.shape[1])
    return wp.vec4(n / mp.patches[0], n / mp.patches[1], n / mp.patches[2], n / mp.patches[3])


@wp.func
def pixel_ray(cam: CameraParams, sp: SampleParams, col: int, row: int, sample: int):
    """Unit direction of sample ``sample`` of pixel (col, row)."""
    px, py, _w = pixel_sample(sp, col, row, sample)
    return primary_ray(cam, px, py)


@wp.func
def step_length(budget: float, closing: float, k: float):
    """The step s whose worst-case gap loss closing s + k s^2 / 2 equals ``budget``."""
    return 2.0 * budget / wp.max(closing + wp.sqrt(wp.max(closing * closing + 2.0 * k * budget,
                                                          0.0)), 1.0e-20)


@wp.func
def relaxed_curvature(mp: MarchParams, eps: float, h2: float, kh: float):
    """The curvature bound along a ray (times |d_xz|^2 = ``h2``) once it may pass ``eps``
    into crests: that of the coarsest pyramid level within eps of the surface, else
    ``kh``. A fixed-length loop of selects, which vectorizes across lanes."""
    for lv in range(1, wp.static(MAX_LOD)):
        kh = wp.where((int(lv < mp.lod_count) & int(mp.lod_residual[lv] <= eps)) != 0,
                      mp.lod_curvature[lv] * h2, kh)
    return kh


@functools.cache
def masked_sample_func(cascades: int):
    """``masked_sample(fields, scale, mp, gx, gz, t)`` for ``cascades`` march cascades.

    The summed bilinear sample of the march cascades at grid point (gx, gz) for a ray at
    ``t``, and the height range of the finer cascades in it: a finer cascade weighs
    nothing beyond its fade distance, where it is below a pixel. Unrolled over the
    cascades and branch-free, so the lanes of a thread share its arithmetic.
    """

    @wp.func
    def masked_sample(fields: wp.array3d(dtype=Vec8), scale: wp.vec4, mp: MarchParams,
                      gx: float, gz: float, t: float):
        mask = fields.shape[1] - 1
        sm = Vec8()
        ripple = wp.float32(0.0)
        for c in range(wp.static(cascades)):
            i0, i1, j0, j1, au, av = texel_weights(gx, gz, scale[c], mask)
            bu = 1.0 - au
            bv = 1.0 - av
            if wp.static(c > 0):
                on = wp.where(t < mp.fade[c], 1.0, 0.0)
                ripple += mp.ranges[c] * on
                bu = bu * on
                au = au * on
            sm = (sm + fields[c, j0, i0] * (bu * bv) + fields[c, j0, i1] * (au * bv)
                  + fields[c, j1, i0] * (bu * av) + fields[c, j1, i1] * (au * av))
        return sm, ripple

    return masked_sample


@wp.func
def far_plane(o: wp.vec3, d: wp.vec3, side: float, max_distance: float):
    """t of the mean plane y = 0 beyond max_distance, or -1 (see the module docstring)."""
    if side > 0.0 and d[1] < 0.0:
        t = -o[1] / d[1]
        if t > max_distance:
            return t
    return -1.0


@functools.cache
def beam_kernel(lanes: int, cascades: int):
    """The CPU beams of the march: ``BEAMS`` neighbouring groups of ``lanes`` rays per thread.

    Each group's middle ray marches for all its lanes while the surface is far: its gap is
    lowered by a margin that covers every lane (at t the lanes lie within
    r = spread_xz t sideways and spread_y t vertically of the middle ray, where the
    surface can be higher by at most |grad H| r + k r^2 / 2), so one sample per step
    serves the whole group. A beam stops near the surface (where the probes start), when
    the margin eats the budget, or at the slab's end. The beams of a thread march in
    lock-step through branch-free passes (vector instructions, like the lanes of
    `march_kernel`). Thread ``tid`` covers row ``row0 + (tid // blocks) row_step``
    (blocks = ceil(groups / BEAMS)). Writes ``beams[row, group]`` (`BeamVec`: where the
    beam stopped, its last sample, its step count, -1 steps where there was no beam) and,
    with objects, ``object_hits`` for every pixel, which `march_kernel` then reads.
    """
    BeamF = wp.types.vector(length=BEAMS, dtype=wp.float32)
    BeamI = wp.types.vector(length=BEAMS, dtype=wp.int32)
    masked_sample = masked_sample_func(cascades)
    LaneF = wp.types.vector(length=lanes, dtype=wp.float32)
    LaneI = wp.types.vector(length=lanes, dtype=wp.int32)

    @wp.kernel(module="unique", enable_backward=False,
               module_options={"cpu_compiler_flags": CPU_FLAGS})
    def beam(
        cam: CameraParams,
        sp: SampleParams,
        mp: MarchParams,
        fields: wp.array3d(dtype=Vec8),
        objects: wp.array(dtype=ObjectParams),
        object_count: int,
        row0: int,
        row_step: int,
        sample: int,
        sky_rows: wp.array(dtype=wp.int32),
        beams: wp.array2d(dtype=BeamVec),
        object_hits: wp.array2d(dtype=wp.vec2),
    ):
        tid = wp.tid()
        groups = (cam.width + wp.static(lanes) - 1) // wp.static(lanes)
        blocks = (groups + wp.static(BEAMS) - 1) // wp.static(BEAMS)
        row = row0 + (tid // blocks) * row_step
        if sky_rows[row] != 0:
            return
        g0 = (tid % blocks) * wp.static(BEAMS)
        o = cam.origin
        side = mp.side
        scale = march_scale(fields, mp)
        k_big = mp.curvature
        footprint = cam.pixel_angle

        # Set-up, a group at a time: the lanes' rays and slab intervals, the middle ray
        # and the lanes' spread around it (written out, read back below as vectors).
        for g in range(g0, wp.min(g0 + wp.static(BEAMS), groups)):
            dx = LaneF()
            dy = LaneF()
            dz = LaneF()
            on = LaneI()
            t_first = wp.float32(1.0e30)
            t_last = wp.float32(1.0e30)
            mid = wp.int32(-1)
            active = wp.int32(0)
            for k in range(wp.static(lanes)):
                col = g * wp.static(lanes) + k
                if col < cam.width:
                    d = pixel_ray(cam, sp, col, row, sample)
                    dx[k] = d[0]
                    dy[k] = d[1]
                    dz[k] = d[2]
                    tmax = mp.max_distance
                    if object_count > 0:
                        t_obj, obj_id = trace_objects(objects, object_count, o, d, tmax)
                        object_hits[row, col] = wp.vec2(t_obj, float(obj_id))
                        tmax = t_obj
                    t_in, t_out, _cross = slab_interval(o[1], d[1], side, mp.h_min, mp.h_max,
                                                        tmax)
                    if t_out >= t_in:
                        on[k] = 1
                        active += 1
                        t_first = wp.min(t_first, t_in)
                        t_last = wp.min(t_last, t_out)
                        if mid < 0 or k <= wp.static(lanes // 2):
                            mid = k
            out = BeamVec()
            out[B_T] = -1.0
            out[B_STEPS] = -1.0  # no beam
            if mid >= 0 and active > 1:
                dc = wp.vec3(dx[mid], dy[mid], dz[mid])
                spread_xz = wp.float32(0.0)
                spread_y = wp.float32(0.0)
                for k in range(wp.static(lanes)):
                    if on[k] != 0:
                        spread_xz = wp.max(spread_xz, wp.length(wp.vec2(dx[k] - dc[0],
                                                                         dz[k] - dc[2])))
                        spread_y = wp.max(spread_y, wp.abs(dy[k] - dc[1]))
                out[B_T] = t_first
                out[B_STEPS] = 0.0
                out[B_TQ] = -1.0
                out[B_DX] = dc[0]
                out[B_DY] = dc[1]
                out[B_DZ] = dc[2]
                out[B_T_END] = t_last
                out[B_SPREAD_XZ] = spread_xz
                out[B_SPREAD_Y] = spread_y
            beams[row, g] = out

        # The beams' state as vectors (lanes past the row's end stay idle).
        live = BeamI()
        t_b = BeamF()
        t_end = BeamF()
        cx = BeamF()
        cy = BeamF()
        cz = BeamF()
        sxz = BeamF()
        sy = BeamF()
        h2 = BeamF()  # |d_xz|^2 of the middle ray
        for j in range(wp.static(BEAMS)):
            b = beams[row, wp.min(g0 + j, groups - 1)]
            live[j] = int(g0 + j < groups) & int(b[B_STEPS] >= 0.0)
            t_b[j] = b[B_T]
            t_end[j] = b[B_T_END]
            cx[j] = b[B_DX]
            cy[j] = b[B_DY]
            cz[j] = b[B_DZ]
            sxz[j] = b[B_SPREAD_XZ]
            sy[j] = b[B_SPREAD_Y]
            h2[j] = b[B_DX] * b[B_DX] + b[B_DZ] * b[B_DZ]
        kh = h2 * k_big
        ubx = BeamF()
        ubz = BeamF()
        t_q = BeamF(-1.0)
        h_q = BeamF()
        gx_q = BeamF()
        gz_q = BeamF()
        ux_q = BeamF()
        uz_q = BeamF()
        steps = BeamI()
        for _b in range(mp.max_steps // 2):
            any_live = wp.int32(0)
            for j in range(wp.static(BEAMS)):
                any_live = any_live | live[j]
            if any_live == 0:
                break
            for j in range(wp.static(BEAMS)):
                lj = live[j]
                tb = t_b[j]
                px = o[0] + tb * cx[j]
                pz = o[2] + tb * cz[j]
                gbx = px - ubx[j]
                gbz = pz - ubz[j]
                sm, ripple = masked_sample(fields, scale, mp, gbx, gbz, tb)
                hq, qgx, qgz, qhx, qhz = newton_surface(sm, px, pz, gbx, gbz)
                fb = side * (o[1] + tb * cy[j] - hq)
                t_q[j] = wp.where(lj != 0, tb, t_q[j])
                h_q[j] = wp.where(lj != 0, hq, h_q[j])
                gx_q[j] = wp.where(lj != 0, qhx, gx_q[j])
                gz_q[j] = wp.where(lj != 0, qhz, gz_q[j])
                ux_q[j] = wp.where(lj != 0, px - qgx, ux_q[j])
                uz_q[j] = wp.where(lj != 0, pz - qgz, uz_q[j])
                slope = wp.sqrt(qhx * qhx + qhz * qhz)
                r = sxz[j] * tb
                margin = slope * r + 0.5 * k_big * r * r + sy[j] * tb
                closing = side * (qhx * cx[j] + qhz * cz[j] - cy[j])
                c_b = closing + slope * sxz[j] + k_big * r * sxz[j] + sy[j]
                budget = mp.safety * fb - margin
                near = int(closing > 0.0) & int(kh[j] * fb < 2.0 * PROBE_FLATNESS
                                                * closing * closing)
                go = lj & int(budget > margin) & (1 - near)
                ubx[j] = wp.where(go != 0, px - qgx, ubx[j])
                ubz[j] = wp.where(go != 0, pz - qgz, ubz[j])
                # The relaxed far-field allowance, as for the lanes (`march_kernel`).
                relax = int(steps[j] >= RELAX_AFTER)
                eps = mp.crest_tolerance * footprint * tb
                budget = budget + wp.where(relax != 0, mp.safety * eps, 0.0)
                kb = wp.where(relax != 0, relaxed_curvature(mp, eps, h2[j], kh[j]), kh[j])
                bud = wp.where(budget > 2.0 * ripple, budget - ripple, budget)
                sb = step_length(bud, c_b, kb)
                go = go & int(tb + sb < t_end[j])
                t_b[j] = wp.where(go != 0, tb + sb, tb)
                steps[j] = steps[j] + go
                live[j] = go

        for j in range(wp.static(BEAMS)):
            if g0 + j < groups:
                b = beams[row, g0 + j]
                if b[B_STEPS] >= 0.0:
                    b[B_T] = t_b[j]
                    b[B_UX] = ubx[j]
                    b[B_UZ] = ubz[j]
                    b[B_TQ] = t_q[j]
                    b[B_HQ] = h_q[j]
                    b[B_GXQ] = gx_q[j]
                    b[B_GZQ] = gz_q[j]
                    b[B_UXQ] = ux_q[j]
                    b[B_UZQ] = uz_q[j]
                    b[B_STEPS] = float(steps[j])
                    beams[row, g0 + j] = b

    return beam


@functools.cache
def march_kernel(lanes: int, cascades: int):
    """The primary-ray kernel marching ``lanes`` neighbouring pixels per thread.

    Specialised at compile time for the lane count and the number of march cascades.
    Thread ``tid`` covers row ``row0 + (tid // groups) row_step``, columns
    ``lanes * (tid % groups)`` onward (groups = ceil(width / lanes)). Writes
    ``hits[row, col]`` = (t, x0, z0, status) with (x0, z0) the grid point of the hit,
    ``object_hits[row, col]`` = (t, id) of the nearest object (id -1 for none; written only
    when there are objects), and
    ``steps[row, col]`` = march steps + 2^16 x refinement steps + 2^24 x the group's beam
    steps (statistics for tests and benchmarks).

    One loop serves marching and refining: in every iteration each lane evaluates the
    surface once, at its march position or at its bracket's refinement point, and
    then updates its state through selects. On the CPU the iteration is three passes over
    the lanes: the evaluation and the state update are straight-line code (0/1 masks and
    selects, no branches), so the compiler's SLP vectorizer runs the lanes side by side
    in vector registers and the core overlaps their sample latencies; between them, a
    branchy pass confirms the rare crossings. A lane that brackets early refines while
    the others still march.
    """
    LaneF = wp.types.vector(length=lanes, dtype=wp.float32)
    LaneI = wp.types.vector(length=lanes, dtype=wp.int32)
    masked_sample = masked_sample_func(cascades)

    @wp.kernel(module="unique", enable_backward=False,
               module_options={"cpu_compiler_flags": CPU_FLAGS})
    def march(
        cam: CameraParams,
        sp: SampleParams,
        mp: MarchParams,
        fields: wp.array3d(dtype=Vec8),
        objects: wp.array(dtype=ObjectParams),
        object_count: int,
        row0: int,
        row_step: int,
        sample: int,
        sky_rows: wp.array(dtype=wp.int32),
        beams: wp.array2d(dtype=BeamVec),
        hits: wp.array2d(dtype=wp.vec4),
        object_hits: wp.array2d(dtype=wp.vec2),
        steps: wp.array2d(dtype=wp.int32),
    ):
        tid = wp.tid()
        groups = (cam.width + wp.static(lanes) - 1) // wp.static(lanes)
        row = row0 + (tid // groups) * row_step
        if sky_rows[row] != 0:
            return  # every ray of the row points up from above the slab: no hit
        col0 = (tid % groups) * wp.static(lanes)
        o = cam.origin
        side = mp.side
        scale = march_scale(fields, mp)
        k_big = mp.curvature
        k_all = mp.curvature_all
        footprint = cam.pixel_angle

        # Per lane: the ray, its slab interval and its state.
        dx = LaneF()
        dy = LaneF()
        dz = LaneF()
        horiz = LaneF()
        t = LaneF()
        t_end = LaneF()
        t_lo = LaneF()
        f_lo = LaneF()
        t_hi = LaneF()
        f_hi = LaneF()
        ux_lo = LaneF()  # displacement at the bracket's ends (the lower end is the last
        uz_lo = LaneF()  # sample above the surface: the march's warm start)
        ux_hi = LaneF()
        uz_hi = LaneF()
        state = LaneI()
        crosses = LaneI()
        open_end = LaneI()
        last = LaneI()
        t_newton = LaneF()
        marched = LaneI()
        refined = LaneI()
        active = wp.int32(0)
        beam = wp.int32(0)

        for k in range(wp.static(lanes)):
            col = col0 + k
            state[k] = _DONE
            if col < cam.width:
                d = pixel_ray(cam, sp, col, row, sample)
                dx[k] = d[0]
                dy[k] = d[1]
                dz[k] = d[2]
                horiz[k] = wp.sqrt(d[0] * d[0] + d[2] * d[2])
                tmax = mp.max_distance
                if object_count > 0:
                    if wp.static(lanes > 1):
                        tmax = object_hits[row, col][0]  # traced by the beam kernel
                    else:
                        t_obj, obj_id = trace_objects(objects, object_count, o, d, tmax)
                        object_hits[row, col] = wp.vec2(t_obj, float(obj_id))
                        tmax = t_obj
                open_end[k] = int(tmax >= mp.max_distance)
                t_in, t_out, cross = slab_interval(o[1], d[1], side, mp.h_min, mp.h_max, tmax)
                if t_out >= t_in:
                    t[k] = t_in
                    t_end[k] = t_out
                    t_lo[k] = t_in
                    f_lo[k] = 0.0  # a crossing at the first sample brackets [t_in, t_in]
                    crosses[k] = cross
                    state[k] = _MARCHING
                    active += 1

        if wp.static(lanes > 1):
            # The group's beam (`beam_kernel`, marched before this kernel): the lanes
            # that it passed start where it stopped.
            bm = beams[row, tid % groups]
            t_b = bm[B_T]
            beam = wp.max(int(bm[B_STEPS]), 0)
            if bm[B_STEPS] >= 0.0:
                ubx = bm[B_UX]
                ubz = bm[B_UZ]
                t_q = bm[B_TQ]
                h_q = bm[B_HQ]
                gx_q = bm[B_GXQ]
                gz_q = bm[B_GZQ]
                pc = o + t_b * wp.vec3(bm[B_DX], bm[B_DY], bm[B_DZ])
                for k in range(wp.static(lanes)):
                    if state[k] == _MARCHING and t_b > t[k]:
                        t[k] = t_b
                        t_lo[k] = t_b
                        ux_lo[k] = ubx
                        uz_lo[k] = ubz
                        if t_q == t_b:
                            # Each lane's gap at t_b from the beam's tangent plane (the
                            # margin covers the error): where a probe is due, take it now
                            # instead of evaluating t_b first.
                            pk = o + t_b * wp.vec3(dx[k], dy[k], dz[k])
                            hk = h_q + gx_q * (pk[0] - pc[0]) + gz_q * (pk[2] - pc[2])
                            fk = side * (pk[1] - hk)
                            ck = side * (gx_q * dx[k] + gz_q * dz[k] - dy[k])
                            if fk > 0.0 and ck > 0.0 and (k_big * horiz[k] * horiz[k] * fk
                                                          < 2.0 * PROBE_FLATNESS * ck * ck):
                                t[k] = wp.min(t_b + PROBE_OVERSHOOT * fk / ck, t_end[k])
                                f_lo[k] = fk
                                ux_lo[k] = bm[B_UXQ]
                                uz_lo[k] = bm[B_UZQ]

        for _it in range(mp.max_steps + mp.refine_steps + 1):
            if active == 0:
                break
            active = 0
            # Phase 1, every lane: evaluate the surface once (straight-line code, no
            # branches, so the lanes' arithmetic can share vector instructions).
            te_v = LaneF()
            f_v = LaneF()
            nux_v = LaneF()
            nuz_v = LaneF()
            ghx_v = LaneF()
            ghz_v = LaneF()
            dg2_v = LaneF()
            ripple_v = LaneF()
            for k in range(wp.static(lanes)):
                # Conditions are 0/1 ints combined with & and |: Python's `and`/`or` would
                # compile to branches, which mispredict across lanes and split the pass.
                marching = int(state[k] == _MARCHING)
                a = t_lo[k]
                b = t_hi[k]
                fa = f_lo[k]
                fb = f_hi[k]
                # Where this lane evaluates: its march position, or in its bracket the
                # Newton point from the last evaluation where that stays inside, else
                # false position (Illinois), else bisection.
                tm = (a * (-fb) + b * fa) / wp.max(fa - fb, 1.0e-30)
                tm = wp.where((int(tm > a) & int(tm < b)) != 0, tm, 0.5 * (a + b))
                tn_k = t_newton[k]
                tm = wp.where((int(tn_k > a) & int(tn_k < b)) != 0, tn_k, tm)
                te = wp.where(marching != 0, t[k], tm)
                w = (te - a) / wp.max(b - a, 1.0e-20)
                wx = wp.where(marching != 0, ux_lo[k], wp.lerp(ux_lo[k], ux_hi[k], w))
                wz = wp.where(marching != 0, uz_lo[k], wp.lerp(uz_lo[k], uz_hi[k], w))
                px = o[0] + te * dx[k]
                pz = o[2] + te * dz[k]
                gx = px - wx
                gz = pz - wz
                sm, ripple_here = masked_sample(fields, scale, mp, gx, gz, te)
                # One Newton step of the displacement inversion (newton_surface, inlined).
                rx = px - (gx + sm[F_DX])
                rz = pz - (gz + sm[F_DZ])
                ja = 1.0 + sm[F_DXX]
                jb = sm[F_DXZ]
                jd = 1.0 + sm[F_DZZ]
                det = ja * jd - jb * jb
                ok = det > NEWTON_MIN_JACOBIAN
                inv = 1.0 / wp.where(ok, det, 1.0)
                ia = wp.where(ok, jd * inv, 1.0)
                ib = wp.where(ok, -jb * inv, 0.0)
                id = wp.where(ok, ja * inv, 1.0)
                dgx = ia * rx + ib * rz
                dgz = ib * rx + id * rz
                te_v[k] = te
                ghx_v[k] = ia * sm[F_HX] + ib * sm[F_HZ]
                ghz_v[k] = ib * sm[F_HX] + id * sm[F_HZ]
                f_v[k] = side * (o[1] + te * dy[k] - (sm[F_H] + sm[F_HX] * dgx + sm[F_HZ] * dgz))
                nux_v[k] = wx - dgx
                nuz_v[k] = wz - dgz
                dg2_v[k] = dgx * dgx + dgz * dgz
                ripple_v[k] = ripple_here
            # Phase 2, rare: a crossing ends the march; confirm it with a second Newton
            # step (the first may start far from the warm start of a long step).
            for k in range(wp.static(lanes)):
                if f_v[k] <= 0.0 and state[k] == _MARCHING:
                    te = te_v[k]
                    p = o + te * wp.vec3(dx[k], dy[k], dz[k])
                    count_c = wp.int32(1)
                    for c in range(1, wp.static(cascades)):
                        if te < mp.fade[c]:
                            count_c = c + 1
                    q = surface_newton(fields, scale, count_c, p[0], p[2], p[0] - nux_v[k],
                                       p[2] - nuz_v[k])
                    f_v[k] = side * (p[1] - q[0])
                    nux_v[k] = p[0] - q[1]
                    nuz_v[k] = p[2] - q[2]
            # Phase 3, every lane: march step, bracket and convergence (straight-line).
            for k in range(wp.static(lanes)):
                marching = int(state[k] == _MARCHING)
                refining = int(state[k] == _BRACKET)
                a = t_lo[k]
                b = t_hi[k]
                fa = f_lo[k]
                fb = f_hi[k]
                te = te_v[k]
                f = f_v[k]
                nux = nux_v[k]
                nuz = nuz_v[k]
                ghx = ghx_v[k]
                ghz = ghz_v[k]
                # The far side of the slab is below the surface whatever a first-order
                # evaluation after a long step says.
                at_end = marching & crosses[k] & int(t[k] >= t_end[k])
                f = wp.where(at_end != 0, wp.min(f, 0.0), f)
                below = int(f <= 0.0)

                # March: the longest step s over which the gap cannot shrink by more than
                # march_safety f: the root of budget = c s + k s^2 / 2 with c = -df/dt here
                # and k the curvature bound along the ray (module docstring).
                tk = t[k]
                closing = side * (ghx * dx[k] + ghz * dz[k] - dy[k])
                h2 = horiz[k] * horiz[k]
                # A ray still marching after RELAX_AFTER steps (a grazing ray far away) may
                # pass within crest_tolerance pixel footprints of the surface: a crest that
                # pokes less than that above it is below what its pixel can show.
                eps = (wp.float32(marched[k] + beam >= RELAX_AFTER) * mp.crest_tolerance
                       * footprint * tk)
                budget = mp.safety * (f + eps)
                # ... and the waves that fit in that allowance do not bound its steps: the
                # curvature is that of the coarsest pyramid level within eps of the surface
                # (a fixed-length loop of selects, which vectorizes).
                kh = relaxed_curvature(mp, eps, h2, k_big * h2)
                # Far from the surface the finer cascades are budgeted by their height range.
                ripple_here = ripple_v[k]
                bud = wp.where(budget > 2.0 * ripple_here, budget - ripple_here, budget)
                step = step_length(bud, closing, kh)
                # Where the largest cascade is flat at the scale of the crossing predicted
                # from c (k f < 2 PROBE_FLATNESS c^2), a Newton probe past it brackets it.
                near = int(closing > 0.0) & int(k_big * h2 * f < 2.0 * PROBE_FLATNESS
                                                * closing * closing)
                probe = PROBE_OVERSHOOT * f / wp.max(closing, 1.0e-6)
                step = wp.where(near != 0, wp.max(step, probe), step)
                step = wp.max(step, FOOTPRINT_STEP * footprint * tk + MIN_STEP)
                tn = tk + step
                beyond = int(tn >= t_end[k]) | int(marched[k] + 2 >= mp.max_steps)
                to_end = beyond & int(crosses[k] != 0) & int(tk < t_end[k])
                m_up = marching & (1 - below)
                t[k] = wp.where(m_up != 0, wp.where(to_end != 0, t_end[k], tn), tk)
                marched[k] = marched[k] + marching

                # Bracket ends, and Illinois false position while refining: the end that
                # survives a second time has its value halved.
                live = marching | refining
                up = live & (1 - below)
                down = live & below
                stale_lo = refining & below & int(last[k] == 2)
                stale_hi = refining & (1 - below) & int(last[k] == 1)
                t_lo[k] = wp.where(up != 0, te, a)
                f_lo[k] = wp.where(up != 0, f, wp.where(stale_lo != 0, 0.5 * fa, fa))
                t_hi[k] = wp.where(down != 0, te, b)
                f_hi[k] = wp.where(down != 0, f, wp.where(stale_hi != 0, 0.5 * fb, fb))
                ux_lo[k] = wp.where(up != 0, nux, ux_lo[k])
                uz_lo[k] = wp.where(up != 0, nuz, uz_lo[k])
                ux_hi[k] = wp.where(down != 0, nux, ux_hi[k])
                uz_hi[k] = wp.where(down != 0, nuz, uz_hi[k])
                last[k] = wp.where(refining != 0, 1 + below, last[k])
                t_newton[k] = wp.where(closing > CLOSING_MIN, te + f / wp.max(closing, 1.0e-6),
                                       -1.0)
                refined[k] = refined[k] + refining
                # Converged when the distance to the crossing along the ray, |f| / |df/dt|,
                # is below the tolerance: that evaluation is the hit (both ends there).
                tol = wp.max(REFINE_TOLERANCE, REFINE_PIXELS * footprint * te)
                # Either test trusts f only where the inversion step was short: the first-
                # order inversion leaves a height error of about k |dg|^2 / 2, which must
                # be below the tolerance too (a long step's warm start can be far off).
                exact = int(k_all * dg2_v[k] < tol * wp.max(closing, CLOSING_MIN))
                close = refining & exact & int(wp.abs(f) < tol * wp.max(closing, CLOSING_MIN))
                # ... or when the Newton step from it is certain to land within the
                # tolerance: its error is at most k (f / c)^2 / (2 c) for curvature k.
                dt_n = f / wp.max(closing, CLOSING_MIN)
                newton_ok = refining & exact & (1 - close) & int(closing > CLOSING_MIN) & int(
                    k_all * h2 * dt_n * dt_n < 2.0 * tol * closing * closing) & int(
                    te + dt_n > a) & int(te + dt_n < b)
                t_fin = wp.where(newton_ok != 0, te + dt_n, te)
                close = close | newton_ok
                t_lo[k] = wp.where(close != 0, t_fin, t_lo[k])
                t_hi[k] = wp.where(close != 0, t_fin, t_hi[k])
                ux_lo[k] = wp.where(close != 0, nux, ux_lo[k])
                uz_lo[k] = wp.where(close != 0, nuz, uz_lo[k])
                ux_hi[k] = wp.where(close != 0, nux, ux_hi[k])
                uz_hi[k] = wp.where(close != 0, nuz, uz_hi[k])
                converged = close | int(refined[k] >= mp.refine_steps)

                nstate = state[k]
                nstate = wp.where((marching & below) != 0, _BRACKET, nstate)
                nstate = wp.where((m_up & beyond & (1 - to_end)) != 0, _DONE, nstate)
                nstate = wp.where((refining & converged) != 0, _HIT, nstate)
                state[k] = nstate
                active += int(nstate == _MARCHING) + int(nstate == _BRACKET)

        for k in range(wp.static(lanes)):
            col = col0 + k
            if col < cam.width:
                steps[row, col] = marched[k] + (refined[k] << 16) + (wp.min(beam, 255) << 24)
                hit = wp.vec4(-1.0, 0.0, 0.0, float(HIT_NONE))
                d = wp.vec3(dx[k], dy[k], dz[k])
                if state[k] == _HIT or state[k] == _BRACKET:
                    a = t_lo[k]
                    b = t_hi[k]
                    fa = f_lo[k]
                    fb = f_hi[k]
                    th = b
                    if fa - fb > 0.0:
                        th = wp.clamp((a * (-fb) + b * fa) / (fa - fb), a, b)
                    w = (th - a) / wp.max(b - a, 1.0e-20)
                    p = o + th * d
                    hit = wp.vec4(th, p[0] - wp.lerp(ux_lo[k], ux_hi[k], w),
                                  p[2] - wp.lerp(uz_lo[k], uz_hi[k], w), float(HIT_SURFACE))
                elif open_end[k] != 0:
                    tf = far_plane(o, d, side, mp.max_distance)
                    if tf > 0.0:
                        p = o + tf * d
                        hit = wp.vec4(tf, p[0], p[2], float(HIT_FAR))
                hits[row, col] = hit

    return march


def lanes_for(device) -> int:
    """Pixels per Warp thread of the march on ``device``."""
    return CUDA_LANES if wp.get_device(device).is_cuda else CPU_LANES


def march_params(frame: OceanFrame, render, bounds: SurfaceBounds, side: float,
                 pixel_angle: float | None = None) -> MarchParams:
    """The kernel-side march settings for one frame.

    With ``pixel_angle`` [rad], each cascade after the first is left out of the march
    beyond the distance where its height range spans ``FADE_PIXELS`` pixels.
    """
    count = min(int(render.march_cascades), frame.fields.shape[0])
    mp = MarchParams()
    mp.patches = patch_vector(frame)
    mp.cascades = count
    mp.max_distance = float(render.max_distance)
    mp.max_steps = int(render.max_steps)
    mp.safety = float(render.march_safety)
    mp.refine_steps = int(render.refine_steps)
    mp.crest_tolerance = float(render.crest_tolerance)
    mp.side = float(side)
    mp.h_min, mp.h_max = bounds.slab(count)
    mp.curvature = float(bounds.curvature[0])
    mp.curvature_all = float(np.sum(bounds.curvature[:count]))
    ranges = np.zeros(4)
    ranges[:count] = bounds.h_max[:count] - bounds.h_min[:count]
    mp.ranges = wp.vec4(*ranges.astype(np.float32))
    fade = np.full(4, 1.0e30)
    if pixel_angle is not None and pixel_angle > 0.0:
        fade[1:count] = ranges[1:count] / (FADE_PIXELS * pixel_angle)
    mp.fade = wp.vec4(*fade.astype(np.float32))
    residual = np.full(MAX_LOD, 1.0e30)
    curvature = np.full(MAX_LOD, mp.curvature)
    mp.lod_count = 1
    if bounds.lod_residual is not None:
        m = len(bounds.lod_residual)
        residual[:m] = bounds.lod_residual
        curvature[:m] = bounds.lod_curvature
        mp.lod_count = m
    mp.lod_residual = LodVec(*residual.astype(np.float32))
    mp.lod_curvature = LodVec(*curvature.astype(np.float32))
    return mp


def launch_march(cam, sp, mp, fields, objects, object_count, hits, object_hits, steps,
                 row0: int, rows: int, sample: int, *, device, lanes: int | None = None,
                 row_step: int = 1, sky_rows=None, beams=None):
    """March rows row0 + i row_step, i < rows, of one sample into ``hits``, ``object_hits``
    and ``steps``.

    ``sky_rows`` (int32 per image row, optional) marks rows the kernel skips, leaving
    their outputs untouched: only for rows whose every ray points up from above the slab
    with no scene objects (`Renderer` computes them with `camera.rows_looking_up`), where
    the march would find nothing. ``beams``: the `BeamVec` buffer of `beam_kernel`
    (height x groups; with one lane per thread any array, which is not read), allocated
    per call when None.
    """
    if rows <= 0:
        return
    lanes = lanes_for(device) if lanes is None else lanes
    groups = (cam.width + lanes - 1) // lanes
    if sky_rows is None:
        sky_rows = wp.zeros(int(cam.height), dtype=wp.int32, device=device)
    common = [cam, sp, mp, fields, objects, int(object_count), int(row0), int(row_step),
              int(sample), sky_rows]
    if lanes > 1:
        if beams is None:
            beams = wp.empty((int(cam.height), groups), dtype=BeamVec, device=device)
        blocks = (groups + BEAMS - 1) // BEAMS
        wp.launch(beam_kernel(lanes, int(mp.cascades)), dim=rows * blocks,
                  inputs=[*common, beams, object_hits], device=device)
    elif beams is None:
        beams = wp.empty((1, 1), dtype=BeamVec, device=device)  # unread without beams
    wp.launch(march_kernel(lanes, int(mp.cascades)), dim=rows * groups,
              inputs=[*common, beams, hits, object_hits, steps], device=device)
