"""Render passes for compositing: light passes that sum to the beauty, and data passes.

`render.passes` names the EXR layers a frame carries beside its beauty (``R G B``);
`PASSES` gives each one's channels, as Nuke and Blender read them. Nothing here runs
unless a pass is requested: `PassRenderer` is a `Renderer` whose beauty kernel is the
very same (so the beauty is bit-identical with and without passes); after each sample's
shading it launches `pass_kernel`, a second module that re-shades the same hits with the
shade kernel's accumulation split into named terms.

Light passes (scene-linear RGB, half float, accumulated over the samples with the
beauty's filter weights and divided by the same weight sum), so that per pixel
sky + reflection + specular + transmission + foam + objects + fog = beauty:

- ``sky``: what rays that leave the scene see (the sky model and the sun disk).
- ``reflection``: the sky reflected by the water (F x sky in the mirror direction);
  seen from below, the water's own light reflected by the underside (totally beyond
  Snell's window).
- ``specular``: the sun's specular lobe on the water.
- ``transmission``: light refracted out of the water toward the eye, (1 - F) x the body
  (subsurface scattering and the seabed through the water column); seen from below,
  the sky and the sun through Snell's window.
- ``foam``: the foam layer (coverage x its diffuse look).
- ``objects``: the scene objects.
- ``fog``: aerial perspective, the air's in-scattered light (every other term is
  multiplied by the air's transmittance, `environment.aerial_lookup`); under
  water, the water's own light along the view ray and the sun's glow
  (`renderer.water_view_below`), and where nothing is hit all of what is seen: that,
  and at a finite depth the seabed a ray looking down ends on (`renderer.water_view_miss`).

Every term except ``fog`` is multiplied by the extinction of its path, as the beauty is.

Data passes (float32, not filtered: each pixel's data come from its one sample nearest
the pixel centre, which is the centre itself at ``render.samples: 1``):

- ``depth`` ``Z``: camera-space depth, the distance of the visible point along the
  camera's forward axis [m] (not the ray length); 1e10 where nothing is hit (Blender).
- ``position`` ``P.X P.Y P.Z``: world position of the visible point [m]; 0 on the sky.
- ``normal`` ``N.X N.Y N.Z``: world-space unit shading normal, facing the camera; 0 on
  the sky.
- ``motion`` ``forward.u forward.v``: screen-space displacement [px] of the visible point
  from this frame to the next frame time t + 1 / fps (Nuke's forward vectors: u to the
  right, v up). It holds the camera's motion (``camera.keys``), the water's own motion
  (a surface point moves with its grid point's displacement, D(x0, t + 1/fps) - D(x0, t),
  all cascades) and floating objects riding the waves; the sky moves with the camera's
  rotation only.
- ``foam_coverage`` ``foam_coverage.X``: foam coverage in [0, 1] of the water hit.
- ``object_id`` ``object_id.X``: 0 for the sea and the sky, i + 1 for the i-th object
  of ``scene.objects``.
- ``samples`` ``samples.X``: the samples that make the pixel [1]: ``render.samples``; with
  adaptive sampling (`adaptive`) 1 for a pixel shaded at its centre only and
  ``render.samples`` + 1 for a refined one (its centre and the full pattern).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.ocean.frame import F_DX, F_DZ, F_H, OceanFrame, vec8
from oceanwarp.ocean.sampling import sample_normal, sample_ocean, world_slope_covariance
from oceanwarp.render import brdf, camera, lobes, march, scene, sky
from oceanwarp.render.renderer import (
    CPU_FLAGS,
    FOAM_MIN,
    GRAZING_MIN,
    Renderer,
    ShadeParams,
    _body,
    _face,
    _filtered_surface,
    _ipow,
    _sea_blocking,
    _seabed,
    _slope_cov_above,
    _transmittance,
    aerial_lookup,
    foam_radiance,
    horizon_far_sea,
    shade_object,
    sky_view,
    water_below_terms,
    water_view_below,
    water_view_miss,
)
from oceanwarp.schema import Config, RenderPass

# The shade kernel's flags: the same maths compiled the same way (FMA contraction moves
# the objects' finite-difference normals by more than rounding otherwise).
wp.set_module_options({"enable_backward": False, "cpu_compiler_flags": CPU_FLAGS})


@dataclass(frozen=True)
class Pass:
    """One EXR layer: its name in ``render.passes``, its channels, and whether it is a
    light pass (summing to the beauty, half float) or a data pass (float32)."""

    name: str
    channels: tuple[str, ...]
    light: bool


def _rgb(layer: str) -> tuple[str, ...]:
    return (f"{layer}.R", f"{layer}.G", f"{layer}.B")


PASSES: dict[str, Pass] = {p.name: p for p in (
    Pass("sky", _rgb("sky"), True),
    Pass("reflection", _rgb("reflection"), True),
    Pass("specular", _rgb("specular"), True),
    Pass("transmission", _rgb("transmission"), True),
    Pass("foam", _rgb("foam"), True),
    Pass("objects", _rgb("objects"), True),
    Pass("fog", _rgb("fog"), True),
    Pass("depth", ("Z",), False),
    Pass("position", ("P.X", "P.Y", "P.Z"), False),
    Pass("normal", ("N.X", "N.Y", "N.Z"), False),
    Pass("motion", ("forward.u", "forward.v"), False),
    Pass("foam_coverage", ("foam_coverage.X",), False),
    Pass("object_id", ("object_id.X",), False),
    Pass("samples", ("samples.X",), False),
)}
"""Every pass, in the order of `schema.RenderPass`; the light ones first."""
LIGHT_PASSES = tuple(n for n, p in PASSES.items() if p.light)
"""The light passes, in the order of the pass kernel's terms."""

NO_HIT_DEPTH = wp.constant(1.0e10)
"""``Z`` where a ray hits nothing [m] (Blender's convention)."""
KIND_SKY = wp.constant(-2)
KIND_WATER = wp.constant(-1)
"""Motion anchors: what a pixel saw (an object index >= 0, the water or the sky)."""


def pass_names(names) -> list[str]:
    """The pass names in `names` (strings or `RenderPass`), checked: ValueError naming the
    valid ones for an unknown name."""
    out = []
    for n in names:
        n = n.value if isinstance(n, RenderPass) else str(n)
        if n not in PASSES:
            raise ValueError(f"unknown render pass {n!r}; valid: {', '.join(PASSES)}")
        if n not in out:
            out.append(n)
    return out


def bytes_per_pixel(names, samples: int = 1) -> int:
    """Device memory the passes `names` add per pixel [bytes] (a `PassRenderer`'s
    buffers; the host copies `passes()` returns and the EXR's are about as much again)."""
    names = pass_names(names)
    light = sum(PASSES[n].light for n in names)
    # (the samples pass has no buffer of its own: it is the renderer's refined groups)
    data = sum(len(PASSES[n].channels) for n in names
               if not PASSES[n].light and n != "samples")
    size = 12 * light + (4 if light and samples > 1 else 0)  # vec3 sums, weight sums
    size += 4 * data + (4 if data else 0)  # channels, nearest sample
    return size + (28 if "motion" in names else 0)  # anchors: vec4 + vec3


@wp.struct
class PassParams:
    """Where the pass kernel writes each term: a slot of ``light`` / ``data``, or -1."""

    light_slot: wp.types.vector(length=7, dtype=wp.int32)
    """Per term in `LIGHT_PASSES` order: its slot in the light array, or -1."""
    z_slot: int
    p_slot: int
    """First of three channels."""
    n_slot: int
    coverage_slot: int
    id_slot: int
    data: int
    """1 when any data pass (or motion) is requested."""
    motion: int


# ----------------------------------------------------------------------------- device


@wp.func
def water_terms(sh: ShadeParams, sky_table: wp.array2d(dtype=wp.vec3),
                data: wp.array(dtype=vec8), offsets: wp.array(dtype=wp.int32),
                table: wp.array(dtype=float), objects: wp.array(dtype=scene.ObjectParams),
                object_count: int, p: wp.vec3, x0: float, z0: float, d: wp.vec3, t: float,
                pixel_angle: float):
    """`renderer.shade_water` split into (specular, reflection, transmission, foam,
    coverage, n): the same maths, the sum of the four terms is its radiance."""
    v = -d
    footprint = sh.normal_filter * t * pixel_angle / wp.max(wp.abs(d[1]), GRAZING_MIN)
    s, foam = _filtered_surface(data, offsets, sh, x0, z0, footprint)
    k_cut = sh.k_grid
    if footprint > 0.0:
        k_cut = wp.min(wp.pi / footprint, sh.k_grid)
    grid_cov = _slope_cov_above(sh, k_cut)
    cov = world_slope_covariance(s, grid_cov)
    n = _face(sample_normal(s), v)
    alpha = wp.sqrt(cov[0] + cov[1])

    l = sh.sun_dir
    e_sun = sh.sun_irradiance
    nl = wp.dot(n, l)
    nv = wp.dot(n, v)
    vis = wp.float32(1.0)
    if sh.shadows != 0 and object_count > 0:
        vis = scene.sun_visibility(objects, object_count, p, l, sh.tan_sun_radius, -1)
    e = e_sun * vis

    spec = lobes.glitter(n, v, l, cov, sh.sun_sigma2, sh.ior) * e
    env, fresnel = lobes.reflected_sky(sh.lobes, n, v, cov, sh.ior)
    env = wp.cw_mul(env, _sea_blocking(sh, grid_cov, n, v, p[1]))

    height = wp.clamp(p[1] * sh.height_scale, 0.0, 1.0)
    toward_sun = wp.max(wp.dot(l, d), 0.0)
    back = 0.5 - 0.5 * nl
    crest = _ipow(toward_sun, sh.crest_power) * _ipow(back, sh.back_power)
    lobe = sh.k_crest * height * crest + sh.k_view * _ipow(nv, sh.view_power)
    wt, ok = brdf.refract(v, n, sh.ior)
    w_up = wp.vec3(0.0, 1.0, 0.0)
    if ok:
        w_up = -wt
    body = _body(sh, e, l[1], w_up) + wp.cw_mul(
        sh.scatter, lobe * e / (1.0 + brdf.smith_lambda(nl, alpha))
        + sh.k_ambient * (wp.max(nl, 0.0) * e + sh.sky_irradiance))
    if sh.depth > 0.0:
        if ok and wt[1] < 0.0:
            depth = wp.max(p[1] + sh.depth, 0.0)
            path = depth / wp.max(-wt[1], 1.0e-3)
            bed = _seabed(sh, depth)
            tr = _transmittance(sh.attenuation, path)
            body = wp.cw_mul(body, wp.vec3(1.0) - tr) + wp.cw_mul(bed, tr)

    refl = env
    trans = body * (1.0 - fresnel)
    foam_term = wp.vec3(0.0)
    if foam > FOAM_MIN:
        # water + (foam_lit - water) foam = water (1 - foam) + foam_lit foam
        foam_lit = foam_radiance(sh, n, v, l, e)
        keep = 1.0 - foam
        spec = spec * keep
        refl = refl * keep
        trans = trans * keep
        foam_term = foam_lit * foam
    return spec, refl, trans, foam_term, foam, n


@wp.func
def project_point(cam: camera.CameraParams, q: wp.vec3, at_infinity: int):
    """Continuous pixel (column, row, 1) of world point ``q``, or of direction ``q`` when
    ``at_infinity``; (0, 0, 0) behind the camera. Inverse of `camera.primary_ray`."""
    rel = q
    if at_infinity == 0:
        rel = q - cam.origin
    zc = wp.dot(rel, cam.forward)
    if zc <= 0.0:
        return wp.vec3(0.0)
    xn = wp.dot(rel, cam.right) / (zc * cam.tan_half_fov * cam.aspect)
    yn = wp.dot(rel, cam.up) / (zc * cam.tan_half_fov)
    return wp.vec3((xn + 1.0) * 0.5 * float(cam.width), (1.0 - yn) * 0.5 * float(cam.height),
                   1.0)


@wp.func
def _add_light(light: wp.array3d(dtype=wp.vec3), slot: int, row: int, col: int, value: wp.vec3,
               w: float, first: int):
    if slot >= 0:
        if first != 0:
            light[slot, row, col] = value * w
        else:
            light[slot, row, col] = light[slot, row, col] + value * w


@wp.kernel
def pass_kernel(
    cam: camera.CameraParams,
    sp: camera.SampleParams,
    sh: ShadeParams,
    sp_sky: sky.SkyParams,
    pp: PassParams,
    sky_table: wp.array2d(dtype=wp.vec3),
    fields: wp.array3d(dtype=vec8),
    data: wp.array(dtype=vec8),
    offsets: wp.array(dtype=wp.int32),
    table: wp.array(dtype=float),
    objects: wp.array(dtype=scene.ObjectParams),
    object_count: int,
    hits: wp.array2d(dtype=wp.vec4),
    object_hits: wp.array2d(dtype=wp.vec2),
    sky_rows: wp.array(dtype=wp.int32),
    row0: int,
    row_step: int,
    sample: int,
    light: wp.array3d(dtype=wp.vec3),
    weights: wp.array2d(dtype=float),
    data_out: wp.array3d(dtype=float),
    nearest: wp.array2d(dtype=float),
    anchor: wp.array2d(dtype=wp.vec4),
    anchor_vec: wp.array2d(dtype=wp.vec3),
    group_list: wp.array(dtype=wp.int32),
    lanes: int,
):
    """One sample of the passes of rows row0 + i row_step, from the hits the beauty's
    shade kernel used (`renderer.shade_kernel`, term by term); with ``lanes`` > 0 of the
    lane groups of ``group_list`` instead (adaptive sampling's refined groups)."""
    i, col = wp.tid()
    row = row0 + i * row_step
    if lanes > 0:
        e = group_list[i]
        groups = (cam.width + lanes - 1) // lanes
        row = e // groups
        col = (e % groups) * lanes + col
        if col >= cam.width:
            return
    px, py, w = camera.pixel_sample(sp, col, row, sample)
    d = camera.primary_ray(cam, px, py)
    o = cam.origin
    hit = wp.vec4(-1.0, 0.0, 0.0, float(march.HIT_NONE))
    if sky_rows[row] == 0:
        hit = hits[row, col]
    t = hit[0]
    status = int(hit[3])
    oh = wp.vec2(t, -1.0)
    if object_count > 0:
        oh = object_hits[row, col]
    oid = int(oh[1])

    c_sky = wp.vec3(0.0)
    c_refl = wp.vec3(0.0)
    c_spec = wp.vec3(0.0)
    c_trans = wp.vec3(0.0)
    c_foam = wp.vec3(0.0)
    c_obj = wp.vec3(0.0)
    c_fog = wp.vec3(0.0)
    n = wp.vec3(0.0)
    coverage = wp.float32(0.0)
    kind = int(KIND_SKY)
    solid = True
    # As the shade kernel: a footprint that straddles the horizon mixes the far sea and
    # the sky by its coverage. Its data passes stay the sample's own ray's (its hit, the
    # far sea's normal and foam, or the sky).
    cover = wp.float32(0.0)
    sea_at = wp.vec2(px, py)
    sky_at = wp.vec2(px, py)
    if sh.horizon != 0:
        cover, sea_at, sky_at = camera.horizon_split_in_pixel(cam, sp, col, row, px, py,
                                                              sh.footprint_px)
    split = int(cover > 0.0) & int(cover < 1.0) & (int(sh.horizon == 2)
                                                   | int(status != march.HIT_SURFACE))
    dv = d  # the view direction and distance of the solid part (the far sea's if split)
    t_split = wp.float32(0.0)
    if oid >= 0 and (status == march.HIT_NONE or oh[0] < t):
        split = 0
        t = oh[0]
        kind = oid
        c_obj = shade_object(sh, sky_table, objects, object_count, oid, o + t * d, d)
        n = scene.object_normal(objects[oid], o + t * d)
    elif split != 0:
        dv = camera.primary_ray(cam, sea_at[0], sea_at[1])
        t_sea, p_sea = horizon_far_sea(sh, o, dv)
        t_split = t_sea
        c_sky = sky_view(sky_table, sp_sky, sh.cos_sun_radius,
                         camera.primary_ray(cam, sky_at[0], sky_at[1]))
        c_spec, c_refl, c_trans, c_foam, coverage, n = water_terms(
            sh, sky_table, data, offsets, table, objects, object_count, p_sea, p_sea[0],
            p_sea[2], dv, t_sea, cam.pixel_angle)
        if status != march.HIT_NONE:
            kind = int(KIND_WATER)
        else:
            coverage = 0.0
            n = wp.vec3(0.0)
    elif status == march.HIT_NONE:
        solid = False
        if sh.side > 0.0:
            c_sky = sky_view(sky_table, sp_sky, sh.cos_sun_radius, d)
        else:
            c_fog = water_view_miss(sh, o[1], d)
    elif sh.side > 0.0:
        kind = int(KIND_WATER)
        c_spec, c_refl, c_trans, c_foam, coverage, n = water_terms(
            sh, sky_table, data, offsets, table, objects, object_count, o + t * d, hit[1],
            hit[2], d, t, cam.pixel_angle)
    else:
        kind = int(KIND_WATER)
        c_refl, c_trans, coverage, n = water_below_terms(
            sh, sky_table, data, offsets, hit[1], hit[2], d, t, cam.pixel_angle, o[1])
    tv = wp.where(split != 0, t_split, t)
    if solid:
        if sh.side > 0.0:
            if sh.aerial.enabled != 0:  # as renderer._fog (environment.aerial_apply)
                haze, tr = aerial_lookup(sh.aerial, dv, tv)
                c_spec = wp.cw_mul(c_spec, tr)
                c_refl = wp.cw_mul(c_refl, tr)
                c_trans = wp.cw_mul(c_trans, tr)
                c_foam = wp.cw_mul(c_foam, tr)
                c_obj = wp.cw_mul(c_obj, tr)
                c_fog = haze
        else:
            trv, path = water_view_below(sh, o[1], d, t)
            c_spec = wp.cw_mul(c_spec, trv)
            c_refl = wp.cw_mul(c_refl, trv)
            c_trans = wp.cw_mul(c_trans, trv)
            c_foam = wp.cw_mul(c_foam, trv)
            c_obj = wp.cw_mul(c_obj, trv)
            c_fog = path
    if split != 0:
        c_spec = c_spec * cover
        c_refl = c_refl * cover
        c_trans = c_trans * cover
        c_foam = c_foam * cover
        c_fog = c_fog * cover
        c_sky = c_sky * (1.0 - cover)

    # Light passes: the beauty's accumulation, per term.
    first = wp.int32(0)
    if sample == 0 and lanes == 0:  # (refined groups add to their centre sample)
        first = 1
    wk = w
    if sp.samples == 1:
        wk = 1.0
    _add_light(light, pp.light_slot[0], row, col, c_sky, wk, first)
    _add_light(light, pp.light_slot[1], row, col, c_refl, wk, first)
    _add_light(light, pp.light_slot[2], row, col, c_spec, wk, first)
    _add_light(light, pp.light_slot[3], row, col, c_trans, wk, first)
    _add_light(light, pp.light_slot[4], row, col, c_foam, wk, first)
    _add_light(light, pp.light_slot[5], row, col, c_obj, wk, first)
    _add_light(light, pp.light_slot[6], row, col, c_fog, wk, first)
    # (``weights`` is a whole image only with light passes: data passes alone have none)
    if sp.samples > 1 and weights.shape[0] == cam.height and weights.shape[1] == cam.width:
        wsum = w
        if sample > 0:
            wsum = wsum + weights[row, col]
        elif lanes > 0:
            wsum = wsum + 1.0  # the centre sample's weight
        weights[row, col] = wsum
        if sample == sp.samples - 1:
            inv = 1.0 / wp.max(wsum, 1.0e-30)
            for k in range(7):
                slot = pp.light_slot[k]
                if slot >= 0:
                    light[slot, row, col] = light[slot, row, col] * inv

    # Data passes: the sample nearest the pixel centre.
    if pp.data != 0:
        dx = px - (float(col) + 0.5)
        dy = py - (float(row) + 0.5)
        dist2 = dx * dx + dy * dy
        if (sample == 0 and lanes == 0) or dist2 < nearest[row, col]:
            nearest[row, col] = dist2
            p = wp.vec3(0.0)
            z = wp.float32(NO_HIT_DEPTH)
            oid_out = wp.float32(0.0)
            if kind != KIND_SKY:
                p = o + t * d
                z = t * wp.dot(d, cam.forward)
            if kind >= 0:
                oid_out = float(kind + 1)
            if pp.z_slot >= 0:
                data_out[pp.z_slot, row, col] = z
            if pp.p_slot >= 0:
                for k in range(3):
                    data_out[pp.p_slot + k, row, col] = p[k]
            if pp.n_slot >= 0:
                for k in range(3):
                    data_out[pp.n_slot + k, row, col] = n[k]
            if pp.coverage_slot >= 0:
                data_out[pp.coverage_slot, row, col] = coverage
            if pp.id_slot >= 0:
                data_out[pp.id_slot, row, col] = oid_out
            if pp.motion != 0:
                # What moves: the sky's direction, the water's grid point (its position
                # less its displacement now), an object's local point.
                q = project_point(cam, d, 1)
                a = d
                if kind == KIND_WATER:
                    q = project_point(cam, p, 0)
                    s = sample_ocean(fields, sh.patches, sh.cascades, hit[1], hit[2])
                    a = p - wp.vec3(s[F_DX], s[F_H], s[F_DZ])
                elif kind >= 0:
                    q = project_point(cam, p, 0)
                    obj = objects[kind]
                    a = wp.transpose(obj.rotation) * (p - obj.center)
                anchor[row, col] = wp.vec4(float(kind), hit[1], hit[2], q[2])
                anchor_vec[row, col] = a
                data_out[0, row, col] = q[0]  # motion slots: 0 and 1 (see PassRenderer)
                data_out[1, row, col] = q[1]


@wp.kernel
def motion_kernel(cam_next: camera.CameraParams, fields_next: wp.array3d(dtype=vec8),
                  patches: wp.vec4, cascades: int,
                  objects_next: wp.array(dtype=scene.ObjectParams),
                  anchor: wp.array2d(dtype=wp.vec4), anchor_vec: wp.array2d(dtype=wp.vec3),
                  data_out: wp.array3d(dtype=float)):
    """forward.u, forward.v [px] (u right, v up) of each pixel's anchor, from its
    projection now (data_out slots 0, 1) to the next frame's."""
    row, col = wp.tid()
    an = anchor[row, col]
    kind = int(an[0])
    a = anchor_vec[row, col]
    q = wp.vec3(0.0)
    if kind == KIND_SKY:
        q = project_point(cam_next, a, 1)
    elif kind == KIND_WATER:
        s = sample_ocean(fields_next, patches, cascades, an[1], an[2])
        q = project_point(cam_next, a + wp.vec3(s[F_DX], s[F_H], s[F_DZ]), 0)
    else:
        obj = objects_next[kind]
        q = project_point(cam_next, obj.rotation * a + obj.center, 0)
    u = wp.float32(0.0)
    v = wp.float32(0.0)
    if q[2] > 0.0 and an[3] > 0.0:  # in front of the camera then and now
        u = q[0] - data_out[0, row, col]
        v = data_out[1, row, col] - q[1]
    data_out[0, row, col] = u
    data_out[1, row, col] = v


# ----------------------------------------------------------------------------- host


class PassRenderer(Renderer):
    """A `Renderer` that also renders the passes ``passes`` (default: the config's
    ``render.passes``). `render` returns the beauty, bit-identical to `Renderer`'s;
    `motion(next_frame, t_next)` completes the motion vectors; `passes()` returns the
    layers of the last frame."""

    def __init__(self, cfg: Config, device: str = "cpu", threads: int | None = None,
                 passes=None):
        super().__init__(cfg, device=device, threads=threads)
        self.pass_names = pass_names(cfg.render.passes if passes is None else passes)
        h, w = self.height, self.width
        dev = self.device
        light = [n for n in self.pass_names if PASSES[n].light]
        pp = PassParams()
        slots = [light.index(n) if n in light else -1 for n in LIGHT_PASSES]
        pp.light_slot = wp.types.vector(length=7, dtype=wp.int32)(*slots)
        # Data channels: motion (if any) takes slots 0 and 1, the rest follow.
        self._data_slots: dict[str, int] = {}
        nxt = 0
        for name in ["motion"] + [n for n in self.pass_names if n not in ("motion", "samples")]:
            if name in self.pass_names and not PASSES[name].light:
                self._data_slots[name] = nxt
                nxt += len(PASSES[name].channels)
        pp.z_slot = self._data_slots.get("depth", -1)
        pp.p_slot = self._data_slots.get("position", -1)
        pp.n_slot = self._data_slots.get("normal", -1)
        pp.coverage_slot = self._data_slots.get("foam_coverage", -1)
        pp.id_slot = self._data_slots.get("object_id", -1)
        pp.motion = int("motion" in self.pass_names)
        pp.data = int(nxt > 0)
        self._pp = pp
        self._light = wp.zeros((max(len(light), 1), h, w) if light else (1, 1, 1),
                               dtype=wp.vec3, device=dev)
        self._weights = wp.zeros((h, w) if light and self.sample_params.samples > 1
                                 else (1, 1), dtype=float, device=dev)
        self._data = wp.zeros((nxt, h, w) if nxt else (1, 1, 1), dtype=float, device=dev)
        self._nearest = wp.zeros((h, w) if nxt else (1, 1), dtype=float, device=dev)
        motion_shape = (h, w) if pp.motion else (1, 1)
        self._anchor = wp.zeros(motion_shape, dtype=wp.vec4, device=dev)
        self._anchor_vec = wp.zeros(motion_shape, dtype=wp.vec3, device=dev)
        self._objects_next = (scene.SceneObjects(cfg.scene.objects, device=dev)
                              if pp.motion else None)
        self._light_names = light
        self._motion_done = False

    def _extra_kernels(self) -> list:
        return [pass_kernel, motion_kernel] if self.pass_names else []

    def _shade_passes(self, cam, sp, sh, fields, sample: int, rows, groups) -> None:
        if not self.pass_names or self.pass_names == ["samples"]:
            return
        self._last_sh = sh
        objs = self.objects
        if groups is None:  # rows row0 + i row_step of a band
            row0, count, row_step = rows
            dim, group_list, lanes = (count, self.width), self._no_list, 0
        else:  # adaptive sampling's refined lane groups
            row0, row_step = 0, 1
            dim, group_list, lanes = (groups.shape[0], self.lanes), groups, self.lanes
        wp.launch(pass_kernel, dim=dim,
                  inputs=[cam, sp, sh, self.sky, self._pp, self.sky_table,
                          fields, self._pyramid.data, self._pyramid.offsets,
                          self._variance[0], objs.array, objs.count, self._hits,
                          self._object_hits, self._sky_rows, row0, row_step, sample,
                          self._light, self._weights, self._data, self._nearest,
                          self._anchor, self._anchor_vec, group_list, lanes],
                  device=self.device)

    def render_device(self, frame: OceanFrame, t: float) -> wp.array:
        self._motion_done = False
        return super().render_device(frame, t)

    def motion(self, next_frame: OceanFrame, t_next: float) -> None:
        """Turn the anchors of the frame rendered last into motion vectors toward
        ``next_frame`` at ``t_next`` (the next frame time); call once after `render`."""
        if "motion" not in self.pass_names or self._motion_done:
            return
        cam = camera.camera_params(self.cfg.camera, self.width, self.height, t_next)
        self._objects_next.update(next_frame)
        sh = self._last_sh
        wp.launch(motion_kernel, dim=(self.height, self.width),
                  inputs=[cam, next_frame.fields, sh.patches, sh.cascades,
                          self._objects_next.array, self._anchor, self._anchor_vec,
                          self._data], device=self.device)
        self._motion_done = True

    def passes(self) -> dict[str, np.ndarray]:
        """Pass name -> H x W x C float32 (channels as `PASSES`) of the last frame, in
        the order requested. Motion needs `motion()` first (ValueError otherwise)."""
        if "motion" in self.pass_names and not self._motion_done:
            raise ValueError("the motion pass needs motion(next_frame, t_next) after render")
        out: dict[str, np.ndarray] = {}
        light = self._light.numpy() if self._light_names else None
        data = self._data.numpy() if self._data_slots else None
        for name in self.pass_names:
            if PASSES[name].light:
                a = light[self._light_names.index(name)]
            elif name == "samples":
                a = self.sample_counts()[..., None]
            else:
                k = self._data_slots[name]
                a = np.moveaxis(data[k:k + len(PASSES[name].channels)], 0, -1)
            out[name] = np.array(a, dtype=np.float32, copy=True)
        return out


__all__ = ["LIGHT_PASSES", "PASSES", "Pass", "PassRenderer", "bytes_per_pixel", "pass_names"]
