"""Primary rays against the displaced ocean surface: slab clip, safe march, bracket, refine.

The surface the rays see is the sum of the first ``render.march_cascades`` cascades
(shading uses all of them). Along a ray the signed gap is f(t) = side (y(t) - H(x(t), z(t)))
with side = +1 for a camera above the water and -1 below it, so f > 0 before the hit.

1. **Slab clip.** The surface lies in [h_min, h_max] (sums over the march cascades of
   each cascade's extremes, `bounds.SurfaceBounds`). The march starts where the ray enters the
   slab and ends where it leaves it, at ``render.max_distance`` or at the nearest scene
   object. A ray above the slab going up (below it going down, under water) never hits.
   Leaving through the far side of the slab guarantees a crossing.
2. **Step.** The height difference alone overshoots steep waves (the seed's holes); the
   slope bound 1/sqrt(1 + max|grad H|^2) is safe but slow. The step here uses what the
   sample knows exactly -- the closing rate c = -df/dt from the local slope of the
   displaced surface -- plus the frame's curvature bound k of the first cascade
   (`bounds.SurfaceBounds.curvature`, the largest change of slope per metre between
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
Jacobian (`inversion_step`): one sample per evaluation, quadratic convergence. A march
sample that reports a crossing is confirmed with a second Newton step (`surface_above`).
``render.displacement_iterations`` is the fixed-point count where a height is needed
from scratch (the renderer's eye-above-water test).

Rays that go below the horizon but find no surface before ``max_distance`` are given
the mean plane y = 0 beyond it (status ``HIT_FAR``): there the waves are far below a
pixel and the shading treats the sea as a BRDF (`renderer`).

On the CPU each Warp thread marches ``CPU_LANES`` neighbouring pixels of a row in
lock-step (independent dependency chains that the core overlaps; the loop body is
branch-free across lanes); on CUDA one pixel per thread. The kernels and the device
functions that depend on the lane count or the march cascades are generated per
(lane count, march cascades). The host-side bounds and LOD tables are `bounds`.
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DXX, F_DXZ, F_DZ, F_DZZ, F_H, F_HX, F_HZ, OceanFrame
from oceanwarp.ocean.frame import vec8 as Vec8
from oceanwarp.ocean.sampling import patch_vector, texel_weights
from oceanwarp.render.bounds import MAX_LOD, LodVec, SurfaceBounds
from oceanwarp.render.camera import CameraParams, SampleParams, pixel_sample, primary_ray
from oceanwarp.render.scene import ObjectParams, trace_objects
from oceanwarp.util import warp_runtime

wp.set_module_options({"enable_backward": False})

CPU_FLAGS = warp_runtime.cpu_flags("-march=native -ffp-contract=fast -mllvm=-inline-threshold=9000"
             " -mllvm=-inline-cold-callsite-threshold=3000 -mllvm=-slp-recursion-max-depth=24")
"""CPU compiler flags of the march kernels: Warp's high inlining thresholds (every device
function of the passes, `surface_above` and the slab test are inlined), fused
multiply-adds, and a deep SLP vectorizer search (24; Warp's default of 4 leaves the lanes'
arithmetic scalar). With the lane loop split into branch-free phases, the vectorizer puts
the lanes' arithmetic in shared vector instructions: the 1080p march took 40 % less time
than with Warp's default flags. The shading module keeps LLVM's default inlining, which
measured about 10 % faster there."""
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


# ----------------------------------------------------------------------------- rays


@wp.func
def pixel_ray(cam: CameraParams, sp: SampleParams, col: int, row: int, sample: int):
    """Unit direction of sample ``sample`` of pixel (col, row)."""
    px, py, _w = pixel_sample(sp, col, row, sample)
    return primary_ray(cam, px, py)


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
def ray_slab(cam: CameraParams, sp: SampleParams, mp: MarchParams,
             objects: wp.array(dtype=ObjectParams), object_count: int,
             object_hits: wp.array2d(dtype=wp.vec2), col: int, row: int, sample: int,
             trace: int):
    """The ray of a pixel sample and where its march may run: (d, tmax, t_in, t_out, crosses).

    tmax is ``max_distance`` or the nearest scene object: with ``trace`` the objects are
    traced here and the hit written to ``object_hits[row, col]`` (t, id), else that hit is
    read from there. (t_in, t_out, crosses) is the ray's `slab_interval` up to tmax.
    """
    d = pixel_ray(cam, sp, col, row, sample)
    tmax = mp.max_distance
    if object_count > 0:
        if trace != 0:
            t_obj, obj_id = trace_objects(objects, object_count, cam.origin, d, tmax)
            object_hits[row, col] = wp.vec2(t_obj, float(obj_id))
            tmax = t_obj
        else:
            tmax = object_hits[row, col][0]
    t_in, t_out, crosses = slab_interval(cam.origin[1], d[1], mp.side, mp.h_min, mp.h_max,
                                         tmax)
    return d, tmax, t_in, t_out, crosses


@wp.func
def far_plane(o: wp.vec3, d: wp.vec3, side: float, max_distance: float):
    """t of the mean plane y = 0 beyond max_distance, or -1 (see the module docstring)."""
    if side > 0.0 and d[1] < 0.0:
        t = -o[1] / d[1]
        if t > max_distance:
            return t
    return -1.0


# ----------------------------------------------------------------------------- surface


@wp.func
def march_scale(fields: wp.array3d(dtype=Vec8), mp: MarchParams):
    """Texels per metre (N / patch) of each cascade."""
    n = float(fields.shape[1])
    return wp.vec4(n / mp.patches[0], n / mp.patches[1], n / mp.patches[2], n / mp.patches[3])


@wp.func
def add_bilinear(sm: Vec8, fields: wp.array3d(dtype=Vec8), c: int, scale: float, mask: int,
                 gx: float, gz: float, on: float):
    """``sm`` plus ``on`` (0 or 1) times the bilinear sample of cascade ``c`` at grid point
    (gx, gz): `texel_weights`' four texels, each added to the running sum in turn."""
    i0, i1, j0, j1, au, av = texel_weights(gx, gz, scale, mask)
    bu = (1.0 - au) * on
    bv = 1.0 - av
    au = au * on
    return (sm + fields[c, j0, i0] * (bu * bv) + fields[c, j0, i1] * (au * bv)
            + fields[c, j1, i0] * (bu * av) + fields[c, j1, i1] * (au * av))


@wp.func
def inversion_step(s: Vec8, px: float, pz: float, gx: float, gz: float):
    """One Newton step of the displacement inversion on a field sample ``s`` at grid point
    (gx, gz), towards the grid point under world (px, pz): (H, dgx, dgz, gx + dgx,
    gz + dgz, dH/dx, dH/dz).

    The residual r = (px, pz) - (g + D(g)) is mapped back through the sample's 2x2 Jacobian
    A = I + grad D, dg = A^-1 r, and the height is extrapolated along the grid slope:
    H = h(g) + grad h . dg. The world-space gradient of H is A^-T grad h (A is symmetric).
    Where the surface nearly folds (det A < NEWTON_MIN_JACOBIAN) the step falls back to
    the fixed-point step dg = r.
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
    return (s[F_H] + hx * dgx + hz * dgz, dgx, dgz, gx + dgx, gz + dgz, ia * hx + ib * hz,
            ib * hx + id * hz)


@wp.func
def surface_above(fields: wp.array3d(dtype=Vec8), scale: wp.vec4, count: int, px: float,
                  pz: float, gx: float, gz: float):
    """The surface of the first ``count`` cascades above world (px, pz), from the guess
    (gx, gz) of its grid point: the sample there and one `inversion_step`.

    Returns (H, the new grid point x, z); ``scale`` holds N / patch of each cascade.
    """
    mask = fields.shape[1] - 1
    sm = Vec8()
    for c in range(count):
        sm = add_bilinear(sm, fields, c, scale[c], mask, gx, gz, 1.0)
    h, _dgx, _dgz, ngx, ngz, _hx, _hz = inversion_step(sm, px, pz, gx, gz)
    return h, ngx, ngz


@functools.cache
def march_surface_func(cascades: int):
    """``march_surface_above(fields, scale, mp, px, pz, t, wx, wz)`` for ``cascades`` march
    cascades: the march surface above world (px, pz) for a ray at ``t``, from the
    displacement guess (wx, wz).

    The summed bilinear sample at grid point (px - wx, pz - wz) -- a finer cascade weighs
    nothing beyond its fade distance, where it is below a pixel -- and one
    `inversion_step` from it. Returns (H, gx, gz, dgx, dgz, dH/dx, dH/dz, ripple): the
    new grid point g + dg, the step dg, and the height range of the finer cascades in the
    sample. Unrolled over the cascades and branch-free, so the lanes of a thread share its
    arithmetic.
    """

    @wp.func
    def march_surface_above(fields: wp.array3d(dtype=Vec8), scale: wp.vec4, mp: MarchParams,
                            px: float, pz: float, t: float, wx: float, wz: float):
        gx = px - wx
        gz = pz - wz
        mask = fields.shape[1] - 1
        sm = add_bilinear(Vec8(), fields, 0, scale[0], mask, gx, gz, 1.0)
        ripple = wp.float32(0.0)
        for c in range(1, wp.static(cascades)):
            on = wp.where(t < mp.fade[c], 1.0, 0.0)
            ripple += mp.ranges[c] * on
            sm = add_bilinear(sm, fields, c, scale[c], mask, gx, gz, on)
        h, dgx, dgz, ngx, ngz, hx, hz = inversion_step(sm, px, pz, gx, gz)
        return h, ngx, ngz, dgx, dgz, hx, hz, ripple

    return march_surface_above


@functools.cache
def confirm_crossing_func(cascades: int):
    """``confirm_crossing(fields, scale, mp, o, d, t, ux, uz)``: the gap at ray point
    o + t d again with the cascades not yet faded there, by `surface_above` from the
    displacement (ux, uz) of the march sample: (f, ux, uz) of that second Newton step."""

    @wp.func
    def confirm_crossing(fields: wp.array3d(dtype=Vec8), scale: wp.vec4, mp: MarchParams,
                         o: wp.vec3, d: wp.vec3, t: float, ux: float, uz: float):
        p = o + t * d
        count = wp.int32(1)
        for c in range(1, wp.static(cascades)):
            if t < mp.fade[c]:
                count = c + 1
        h, gx, gz = surface_above(fields, scale, count, p[0], p[2], p[0] - ux, p[2] - uz)
        return mp.side * (p[1] - h), p[0] - gx, p[2] - gz

    return confirm_crossing


# ----------------------------------------------------------------------------- steps


@wp.func
def closing_rate(side: float, hx: float, hz: float, d: wp.vec3):
    """c = -df/dt: how fast the gap of a ray along ``d`` closes on a surface of world
    gradient (hx, hz)."""
    return side * (hx * d[0] + hz * d[2] - d[1])


@wp.func
def safe_step(budget: float, ripple: float, closing: float, k: float):
    """The step s whose worst-case gap loss closing s + k s^2 / 2 equals ``budget``; far
    from the surface (budget > 2 ripple) the finer cascades' height range ``ripple``
    comes off the budget first."""
    bud = wp.where(budget > 2.0 * ripple, budget - ripple, budget)
    return 2.0 * bud / wp.max(closing + wp.sqrt(wp.max(closing * closing + 2.0 * k * bud,
                                                       0.0)), 1.0e-20)


@wp.func
def probe_due(kh: float, f: float, closing: float):
    """1 where the surface is flat at the scale of the crossing predicted from the closing
    rate c (kh f < 2 PROBE_FLATNESS c^2, kh the curvature along the ray), so that a Newton
    probe past it brackets it."""
    return int(closing > 0.0) & int(kh * f < 2.0 * PROBE_FLATNESS * closing * closing)


@wp.func
def relaxed_curvature(mp: MarchParams, eps: float, h2: float, kh: float):
    """The curvature bound along a ray (times |d_xz|^2 = ``h2``) once it may pass ``eps``
    into crests: that of the coarsest pyramid level within eps of the surface, else
    ``kh``. A fixed-length loop of selects, which vectorizes across lanes."""
    for lv in range(1, wp.static(MAX_LOD)):
        kh = wp.where((int(lv < mp.lod_count) & int(mp.lod_residual[lv] <= eps)) != 0,
                      mp.lod_curvature[lv] * h2, kh)
    return kh


@wp.func
def lane_step(mp: MarchParams, f: float, closing: float, h2: float, t: float, t_end: float,
              crosses: int, marched: int, relax_steps: int, ripple: float, footprint: float):
    """A lane's next march position: (t + s, beyond, to_end).

    s is the longest step over which the gap f cannot shrink by more than march_safety f
    (`safe_step` with c = -df/dt = ``closing`` and the curvature bound along the ray), or
    a Newton probe past the predicted crossing where `probe_due`, and at least
    ``FOOTPRINT_STEP`` pixel footprints. After ``RELAX_AFTER`` steps (``relax_steps``,
    the beam's included) the ray may pass within crest_tolerance pixel footprints of the
    surface: that allowance joins the budget, and the curvature is that of the coarsest
    pyramid level within it (`relaxed_curvature`). ``beyond``: the step leaves the slab
    interval or the step count; ``to_end``: then a crossing is certain at t_end.
    """
    k_big = mp.curvature
    eps = wp.float32(relax_steps >= RELAX_AFTER) * mp.crest_tolerance * footprint * t
    budget = mp.safety * (f + eps)
    kh = relaxed_curvature(mp, eps, h2, k_big * h2)
    step = safe_step(budget, ripple, closing, kh)
    probe = PROBE_OVERSHOOT * f / wp.max(closing, 1.0e-6)
    step = wp.where(probe_due(k_big * h2, f, closing) != 0, wp.max(step, probe), step)
    step = wp.max(step, FOOTPRINT_STEP * footprint * t + MIN_STEP)
    tn = t + step
    beyond = int(tn >= t_end) | int(marched + 2 >= mp.max_steps)
    to_end = beyond & int(crosses != 0) & int(t < t_end)
    return tn, beyond, to_end


@wp.func
def bracket_point(marching: int, t: float, a: float, b: float, fa: float, fb: float,
                  t_newton: float, ux_a: float, ux_b: float, uz_a: float, uz_b: float):
    """Where a lane evaluates and its displacement guess there: (t_e, ux, uz).

    Marching: its march position t with the last sample's displacement. In its bracket
    [a, b]: the Newton point from the last evaluation where that stays inside, else false
    position (Illinois), else bisection, with the ends' displacements interpolated.
    """
    tm = (a * (-fb) + b * fa) / wp.max(fa - fb, 1.0e-30)
    tm = wp.where((int(tm > a) & int(tm < b)) != 0, tm, 0.5 * (a + b))
    tm = wp.where((int(t_newton > a) & int(t_newton < b)) != 0, t_newton, tm)
    te = wp.where(marching != 0, t, tm)
    w = (te - a) / wp.max(b - a, 1.0e-20)
    wx = wp.where(marching != 0, ux_a, wp.lerp(ux_a, ux_b, w))
    wz = wp.where(marching != 0, uz_a, wp.lerp(uz_a, uz_b, w))
    return te, wx, wz


@wp.func
def lane_hit(o: wp.vec3, d: wp.vec3, state: int, a: float, b: float, fa: float, fb: float,
             ux_a: float, ux_b: float, uz_a: float, uz_b: float, open_end: int, side: float,
             max_distance: float):
    """A lane's result (t, x0, z0, status): its bracket's false-position point and the
    grid point there (interpolated displacement), the mean plane beyond max_distance
    (`far_plane`) for an open-ended miss, else none."""
    hit = wp.vec4(-1.0, 0.0, 0.0, float(HIT_NONE))
    if state == _HIT or state == _BRACKET:
        th = b
        if fa - fb > 0.0:
            th = wp.clamp((a * (-fb) + b * fa) / (fa - fb), a, b)
        w = (th - a) / wp.max(b - a, 1.0e-20)
        p = o + th * d
        hit = wp.vec4(th, p[0] - wp.lerp(ux_a, ux_b, w), p[2] - wp.lerp(uz_a, uz_b, w),
                      float(HIT_SURFACE))
    elif open_end != 0:
        tf = far_plane(o, d, side, max_distance)
        if tf > 0.0:
            p = o + tf * d
            hit = wp.vec4(tf, p[0], p[2], float(HIT_FAR))
    return hit


# ----------------------------------------------------------------------------- beams


@wp.func
def beam_step(mp: MarchParams, f: float, hx: float, hz: float, d: wp.vec3, spread_xz: float,
              spread_y: float, t: float, h2: float, kh: float, steps: int, ripple: float,
              footprint: float):
    """A beam's step from its middle ray's sample (gap f, world gradient (hx, hz)):
    (keep, s).

    The gap is lowered by a margin covering every lane of the group (within r =
    spread_xz t sideways and spread_y t vertically of the middle ray, where the surface
    can be higher by |grad H| r + k r^2 / 2), and the closing rate raised by that
    margin's growth. ``keep`` is 0 where the probes are due or the margin eats the
    budget (the lanes take over); the relaxed far-field allowance is as in `lane_step`.
    """
    k_big = mp.curvature
    slope = wp.sqrt(hx * hx + hz * hz)
    r = spread_xz * t
    margin = slope * r + 0.5 * k_big * r * r + spread_y * t
    closing = closing_rate(mp.side, hx, hz, d)
    c_b = closing + slope * spread_xz + k_big * r * spread_xz + spread_y
    budget = mp.safety * f - margin
    keep = int(budget > margin) & (1 - probe_due(kh, f, closing))
    relax = int(steps >= RELAX_AFTER)
    eps = mp.crest_tolerance * footprint * t
    budget = budget + wp.where(relax != 0, mp.safety * eps, 0.0)
    kb = wp.where(relax != 0, relaxed_curvature(mp, eps, h2, kh), kh)
    return keep, safe_step(budget, ripple, c_b, kb)


@functools.cache
def group_beam_func(lanes: int):
    """``group_beam(cam, sp, mp, objects, object_count, object_hits, row, g, sample)``:
    the set-up of group ``g``'s beam, a `BeamVec`.

    Traces its ``lanes`` rays (objects written to ``object_hits``) and clips them to the
    slab; the middle ray of those that can hit, their nearest entry and exit, and the
    lanes' spread around it. B_STEPS is -1 (no beam) for fewer than two such lanes.
    """
    LaneF = wp.types.vector(length=lanes, dtype=wp.float32)
    LaneI = wp.types.vector(length=lanes, dtype=wp.int32)

    @wp.func
    def group_beam(cam: CameraParams, sp: SampleParams, mp: MarchParams,
                   objects: wp.array(dtype=ObjectParams), object_count: int,
                   object_hits: wp.array2d(dtype=wp.vec2), row: int, g: int, sample: int):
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
                d, _tmax, t_in, t_out, _cross = ray_slab(cam, sp, mp, objects, object_count,
                                                         object_hits, col, row, sample, 1)
                dx[k] = d[0]
                dy[k] = d[1]
                dz[k] = d[2]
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
        return out

    return group_beam


# ----------------------------------------------------------------------------- kernels


@functools.cache
def beam_kernel(lanes: int, cascades: int, listed: bool = False):
    """The CPU beams of the march: ``BEAMS`` neighbouring groups of ``lanes`` rays per thread.

    Each group's middle ray marches for all its lanes while the surface is far: its gap is
    lowered by a margin that covers every lane (`beam_step`), so one sample per step
    serves the whole group. A beam stops near the surface (where the probes start), when
    the margin eats the budget, or at the slab's end. The beams of a thread march in
    lock-step through branch-free passes (vector instructions, like the lanes of
    `march_kernel`). Thread ``tid`` covers row ``row0 + (tid // blocks) row_step``
    (blocks = ceil(groups / BEAMS)). Writes ``beams[row, group]`` (`BeamVec`: where the
    beam stopped, its last sample, its step count, -1 steps where there was no beam) and,
    with objects, ``object_hits`` for every pixel, which `march_kernel` then reads.

    ``listed``: the groups are not whole rows but the entries row * groups + group of
    ``group_list`` (sorted, adaptive sampling's refined groups), ``BEAMS`` consecutive
    entries per thread, each beam with its own row; every beam's arithmetic is the same
    as in the rows' kernel, so a listed group's beam is bit-identical to its row's.
    """
    BeamF = wp.types.vector(length=BEAMS, dtype=wp.float32)
    BeamI = wp.types.vector(length=BEAMS, dtype=wp.int32)
    march_surface_above = march_surface_func(cascades)
    group_beam = group_beam_func(lanes)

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
        group_list: wp.array(dtype=wp.int32),
    ):
        tid = wp.tid()
        groups = (cam.width + wp.static(lanes) - 1) // wp.static(lanes)
        blocks = (groups + wp.static(BEAMS) - 1) // wp.static(BEAMS)
        row = row0 + (tid // blocks) * row_step
        if wp.static(not listed):
            if sky_rows[row] != 0:
                return
        g0 = (tid % blocks) * wp.static(BEAMS)
        o = cam.origin
        side = mp.side
        scale = march_scale(fields, mp)
        footprint = cam.pixel_angle
        # Each beam's row and group, and whether it is one (a group of the row, or an
        # entry of the list outside the rows that only see the sky).
        b_row = BeamI()
        b_g = BeamI()
        b_on = BeamI()
        for j in range(wp.static(BEAMS)):
            if wp.static(listed):
                n_list = group_list.shape[0]
                idx = tid * wp.static(BEAMS) + j
                e = group_list[wp.min(idx, n_list - 1)]
                b_row[j] = e // groups
                b_g[j] = e % groups
                b_on[j] = int(idx < n_list) & int(sky_rows[e // groups] == 0)
            else:
                b_row[j] = row
                b_g[j] = wp.min(g0 + j, groups - 1)
                b_on[j] = int(g0 + j < groups)

        # Set-up, a group at a time (written out, read back below as vectors).
        for j in range(wp.static(BEAMS)):
            if b_on[j] != 0:
                beams[b_row[j], b_g[j]] = group_beam(cam, sp, mp, objects, object_count,
                                                     object_hits, b_row[j], b_g[j], sample)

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
            b = beams[b_row[j], b_g[j]]
            live[j] = b_on[j] & int(b[B_STEPS] >= 0.0)
            t_b[j] = b[B_T]
            t_end[j] = b[B_T_END]
            cx[j] = b[B_DX]
            cy[j] = b[B_DY]
            cz[j] = b[B_DZ]
            sxz[j] = b[B_SPREAD_XZ]
            sy[j] = b[B_SPREAD_Y]
            h2[j] = b[B_DX] * b[B_DX] + b[B_DZ] * b[B_DZ]
        kh = h2 * mp.curvature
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
                hq, gx, gz, _dgx, _dgz, qhx, qhz, ripple = march_surface_above(
                    fields, scale, mp, px, pz, tb, ubx[j], ubz[j])
                fb = side * (o[1] + tb * cy[j] - hq)
                ux = px - gx
                uz = pz - gz
                t_q[j] = wp.where(lj != 0, tb, t_q[j])
                h_q[j] = wp.where(lj != 0, hq, h_q[j])
                gx_q[j] = wp.where(lj != 0, qhx, gx_q[j])
                gz_q[j] = wp.where(lj != 0, qhz, gz_q[j])
                ux_q[j] = wp.where(lj != 0, ux, ux_q[j])
                uz_q[j] = wp.where(lj != 0, uz, uz_q[j])
                keep, sb = beam_step(mp, fb, qhx, qhz, wp.vec3(cx[j], cy[j], cz[j]), sxz[j],
                                     sy[j], tb, h2[j], kh[j], steps[j], ripple, footprint)
                go = lj & keep
                ubx[j] = wp.where(go != 0, ux, ubx[j])
                ubz[j] = wp.where(go != 0, uz, ubz[j])
                go = go & int(tb + sb < t_end[j])
                t_b[j] = wp.where(go != 0, tb + sb, tb)
                steps[j] = steps[j] + go
                live[j] = go

        for j in range(wp.static(BEAMS)):
            if b_on[j] != 0:
                b = beams[b_row[j], b_g[j]]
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
                    beams[b_row[j], b_g[j]] = b

    return beam


@functools.cache
def march_kernel(lanes: int, cascades: int, listed: bool = False):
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

    ``listed``: thread ``tid`` marches the group ``group_list[tid]`` (row * groups + group;
    adaptive sampling's refined groups), with the same arithmetic as the rows' kernel.
    """
    LaneF = wp.types.vector(length=lanes, dtype=wp.float32)
    LaneI = wp.types.vector(length=lanes, dtype=wp.int32)
    march_surface_above = march_surface_func(cascades)
    confirm_crossing = confirm_crossing_func(cascades)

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
        group_list: wp.array(dtype=wp.int32),
    ):
        tid = wp.tid()
        groups = (cam.width + wp.static(lanes) - 1) // wp.static(lanes)
        row = row0 + (tid // groups) * row_step
        g = tid % groups
        if wp.static(listed):
            e = group_list[tid]
            row = e // groups
            g = e % groups
        if sky_rows[row] != 0:
            return  # every ray of the row points up from above the slab: no hit
        col0 = g * wp.static(lanes)
        o = cam.origin
        scale = march_scale(fields, mp)
        footprint = cam.pixel_angle
        # Per lane: the ray (d, |d_xz|), its slab interval, march position and bracket
        # [t_lo, t_hi] with the displacements at its ends (the lower end is the last
        # sample above the surface: the march's warm start) and its state.
        dx, dy, dz, horiz, t, t_end = LaneF(), LaneF(), LaneF(), LaneF(), LaneF(), LaneF()
        t_lo, f_lo, t_hi, f_hi = LaneF(), LaneF(), LaneF(), LaneF()
        ux_lo, uz_lo, ux_hi, uz_hi, t_newton = LaneF(), LaneF(), LaneF(), LaneF(), LaneF()
        state, crosses, open_end, last = LaneI(), LaneI(), LaneI(), LaneI()
        marched, refined = LaneI(), LaneI()
        active = wp.int32(0)
        beam = wp.int32(0)
        for k in range(wp.static(lanes)):
            col = col0 + k
            state[k] = _DONE
            if col < cam.width:
                # With beams the objects were traced by the beam kernel.
                d, tmax, t_in, t_out, cross = ray_slab(cam, sp, mp, objects, object_count,
                                                       object_hits, col, row, sample,
                                                       wp.static(int(lanes == 1)))
                dx[k] = d[0]
                dy[k] = d[1]
                dz[k] = d[2]
                horiz[k] = wp.sqrt(d[0] * d[0] + d[2] * d[2])
                open_end[k] = int(tmax >= mp.max_distance)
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
            # that it passed start where it stopped. (Written out: as a @wp.func this
            # hand-off changed the fused multiply-adds, see phase 3.)
            bm = beams[row, g]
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
                            pk = o + t_b * wp.vec3(dx[k], dy[k], dz[k])
                            hk = h_q + gx_q * (pk[0] - pc[0]) + gz_q * (pk[2] - pc[2])
                            fk = mp.side * (pk[1] - hk)
                            ck = mp.side * (gx_q * dx[k] + gz_q * dz[k] - dy[k])
                            if fk > 0.0 and ck > 0.0 and (mp.curvature * horiz[k] * horiz[k] * fk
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
            te_v, f_v, nux_v, nuz_v = LaneF(), LaneF(), LaneF(), LaneF()
            ghx_v, ghz_v, dg2_v, ripple_v = LaneF(), LaneF(), LaneF(), LaneF()
            for k in range(wp.static(lanes)):
                te, wx, wz = bracket_point(int(state[k] == _MARCHING), t[k], t_lo[k], t_hi[k],
                                           f_lo[k], f_hi[k], t_newton[k], ux_lo[k],
                                           ux_hi[k], uz_lo[k], uz_hi[k])
                h, _gx, _gz, dgx, dgz, ghx, ghz, ripple = march_surface_above(
                    fields, scale, mp, o[0] + te * dx[k], o[2] + te * dz[k], te, wx, wz)
                te_v[k] = te
                ghx_v[k] = ghx
                ghz_v[k] = ghz
                ripple_v[k] = ripple
                f_v[k] = mp.side * (o[1] + te * dy[k] - h)
                nux_v[k] = wx - dgx
                nuz_v[k] = wz - dgz
                dg2_v[k] = dgx * dgx + dgz * dgz
            # Phase 2, rare: a crossing ends the march; confirm it with a second Newton
            # step (the first may start far from the warm start of a long step).
            for k in range(wp.static(lanes)):
                if f_v[k] <= 0.0 and state[k] == _MARCHING:
                    fc, uxc, uzc = confirm_crossing(fields, scale, mp, o,
                                                    wp.vec3(dx[k], dy[k], dz[k]), te_v[k],
                                                    nux_v[k], nuz_v[k])
                    f_v[k] = fc
                    nux_v[k] = uxc
                    nuz_v[k] = uzc
            # Phase 3, every lane: march step, bracket and convergence (straight-line;
            # conditions are 0/1 ints combined with & and |: Python's `and`/`or` would
            # compile to branches, which mispredict across lanes and split the pass).
            # The bracket update and the convergence test stay written out here: moved
            # into a @wp.func (inlined all the same) they changed which multiply-adds
            # LLVM fuses under -ffp-contract=fast, and so the rounding of the hits.
            for k in range(wp.static(lanes)):
                marching = int(state[k] == _MARCHING)
                refining = int(state[k] == _BRACKET)
                te = te_v[k]
                # The far side of the slab is below the surface whatever a first-order
                # evaluation after a long step says.
                at_end = marching & crosses[k] & int(t[k] >= t_end[k])
                f = wp.where(at_end != 0, wp.min(f_v[k], 0.0), f_v[k])
                below = int(f <= 0.0)
                closing = closing_rate(mp.side, ghx_v[k], ghz_v[k], wp.vec3(dx[k], dy[k], dz[k]))
                h2 = horiz[k] * horiz[k]
                tn, beyond, to_end = lane_step(mp, f, closing, h2, t[k], t_end[k], crosses[k],
                                               marched[k], marched[k] + beam, ripple_v[k],
                                               footprint)
                m_up = marching & (1 - below)
                t[k] = wp.where(m_up != 0, wp.where(to_end != 0, t_end[k], tn), t[k])
                marched[k] = marched[k] + marching
                a = t_lo[k]
                b = t_hi[k]
                fa = f_lo[k]
                fb = f_hi[k]
                nux = nux_v[k]
                nuz = nuz_v[k]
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
                k_all = mp.curvature_all
                tol = wp.max(REFINE_TOLERANCE, REFINE_PIXELS * footprint * te)
                exact = int(k_all * dg2_v[k] < tol * wp.max(closing, CLOSING_MIN))
                close = refining & exact & int(wp.abs(f) < tol * wp.max(closing, CLOSING_MIN))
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
                hits[row, col] = lane_hit(o, wp.vec3(dx[k], dy[k], dz[k]), state[k], t_lo[k],
                                          t_hi[k], f_lo[k], f_hi[k], ux_lo[k], ux_hi[k],
                                          uz_lo[k], uz_hi[k], open_end[k], mp.side,
                                          mp.max_distance)

    return march


# ----------------------------------------------------------------------------- host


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
                 row_step: int = 1, sky_rows=None, beams=None, group_list=None):
    """March rows row0 + i row_step, i < rows, of one sample into ``hits``, ``object_hits``
    and ``steps``.

    ``sky_rows`` (int32 per image row, optional) marks rows the kernel skips, leaving
    their outputs untouched: only for rows whose every ray points up from above the slab
    with no scene objects (`Renderer` computes them with `camera.rows_looking_up`), where
    the march would find nothing. ``beams``: the `BeamVec` buffer of `beam_kernel`
    (height x groups; with one lane per thread any array, which is not read), allocated
    per call when None.

    ``group_list`` (int32 entries row * groups + group, groups = ceil(width / lanes),
    sorted; optional): march these groups of ``lanes`` pixels instead of rows (``row0``,
    ``rows``, ``row_step`` are then ignored); each group's hits are bit-identical to
    its row's. Adaptive sampling marches its refined groups so (`adaptive`).
    """
    listed = group_list is not None
    if listed:
        rows = group_list.shape[0]
    if rows <= 0:
        return
    lanes = lanes_for(device) if lanes is None else lanes
    groups = (cam.width + lanes - 1) // lanes
    if sky_rows is None:
        sky_rows = wp.zeros(int(cam.height), dtype=wp.int32, device=device)
    if group_list is None:
        group_list = _no_list(device)
    common = [cam, sp, mp, fields, objects, int(object_count), int(row0), int(row_step),
              int(sample), sky_rows]
    if lanes > 1:
        if beams is None:
            beams = wp.empty((int(cam.height), groups), dtype=BeamVec, device=device)
        blocks = (groups + BEAMS - 1) // BEAMS
        dim = (rows + BEAMS - 1) // BEAMS if listed else rows * blocks
        wp.launch(beam_kernel(lanes, int(mp.cascades), listed), dim=dim,
                  inputs=[*common, beams, object_hits, group_list], device=device)
    elif beams is None:
        beams = wp.empty((1, 1), dtype=BeamVec, device=device)  # unread without beams
    wp.launch(march_kernel(lanes, int(mp.cascades), listed), dim=rows if listed else rows * groups,
              inputs=[*common, beams, hits, object_hits, steps, group_list], device=device)


def _no_list(device) -> wp.array:
    """The empty group list of a rows launch (the kernels take the argument unread),
    one per device."""
    key = str(wp.get_device(device))
    if key not in _NO_LIST:
        _NO_LIST[key] = wp.zeros(1, dtype=wp.int32, device=device)
    return _NO_LIST[key]


_NO_LIST: dict = {}
