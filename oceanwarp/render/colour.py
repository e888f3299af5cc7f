"""The display transform through OpenColorIO: a scene-linear frame -> display PNG values.

Pipeline (`Display.apply`): the frame as the EXR stores it (each channel rounded to
half float, so a compositor reading the EXR starts from the same numbers) x 2^EV ->
OCIO display transform from the config's linear Rec.709 space (``working_space``)
through ``render.ocio.look`` to ``render.ocio.display`` / ``view`` -> float32 in [0, 1],
which the PNG writer quantises. This is what
``oiiotool FRAME.exr --mulc 2^EV --colorconfig CONFIG --ociodisplay DISPLAY VIEW``
does to the EXR (README, Colour).

OCIO itself (OpenImageIO's ``ImageBufAlgo.ociodisplay``) takes about 2.4 s for a 1080p
frame with the ACES 2.0 view on 2 cores, so the transform is baked once per
(config, display, view, look, size) and process -- for OCIO's built-in ``ocio://``
configs once per machine, kept in the kernel cache (`bake`) -- into a 3D LUT that a Warp
kernel applies (`LUT_SIZE`^3 lattice points, tetrahedral interpolation):

- Shaper: each channel x >= 0 indexes the lattice at a piecewise-linear log2 of
  x + `SHAPER_OFFSET` (the float's bits, `Shaper`): node 0 is x = 0 (black exact), the
  middle node is x = 1 (the Un-tone-mapped view clips there, so the clip is exact), the
  last x ~ 258 (the ACES 2.0 SDR view is white from about 128), four nodes per octave
  at 65^3. Inputs above the last node are clamped to it; NaN and negatives are 0.
- Accuracy, 65^3 (measured in tests/test_ocio.py and bench/bench_display.py): every
  frame of the shipped configs within one 8-bit code of OCIO on every pixel; random
  colours of moderate saturation also within one code. Strongly saturated colours
  (one channel 100x the others) can differ by up to 15 codes with the ACES 2.0 view,
  whose gamut compression bends sharply there. ``render.ocio.lut_size: 0`` runs OCIO on
  every pixel instead (exact, slow).

Without an OCIO config (``render.ocio.config: null``), or for ``render.tonemap: agx``
with a config that has no AgX view, `Display` runs the built-in approximations of
`oceanwarp.render.tonemap` instead.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import numpy as np
import warp as wp

from oceanwarp.render import tonemap
from oceanwarp.util import ocio, parallel, table_cache, warp_runtime

CPU_FLAGS = warp_runtime.cpu_flags("-march=native -ffp-contract=fast")
"""CPU compiler flags of the LUT kernel (those of the shading kernels)."""
wp.set_module_options({"enable_backward": False, "cpu_compiler_flags": CPU_FLAGS})

SCENE_LINEAR = "lin_rec709_scene"
"""OpenImageIO's (and the ASWF colour interop) name of the renderer's scene-linear space,
linear Rec.709 / sRGB primaries with D65 white: the EXR's ``oiio:ColorSpace`` without
an OCIO config."""
LUT_SIZE = 65
"""Default lattice points per axis (``render.ocio.lut_size``)."""
LUT_SIZES = (0, 17, 33, 65, 129)
"""``render.ocio.lut_size`` choices: 2^k + 1, so that x = 1 is a node (`Shaper`); 0 is
no LUT (OCIO on every pixel)."""
SHAPER_OFFSET = 2.0**-8
"""c of the shaper's log2(x + c): below about c the lattice is linear in x."""


def float_bits(x) -> np.ndarray:
    """The IEEE bits of float32 `x` as int64 (what the kernel's ``wp.cast`` gives)."""
    return np.asarray(x, dtype=np.float32).view(np.int32).astype(np.int64)


@dataclass(frozen=True)
class Shaper:
    """Where the lattice nodes are: each channel x >= 0 indexes the lattice at
    (bits(x + c) - bits(c)) / H, bits the IEEE float32 bit pattern: the exponent and
    mantissa of x + c as one fixed-point number, a piecewise-linear log2 (linear within
    each octave, the same node count per octave) for the cost of an integer convert
    (libm's log2 cost 2.5x the whole LUT lookup). Node 0 is x = 0, node (size - 1) / 2
    is x = 1 exactly (H divides bits(1 + c) - bits(c)), the last x ~ 258."""

    size: int

    offset = np.float32(SHAPER_OFFSET)

    @property
    def step(self) -> int:
        """H: bit-pattern distance between nodes."""
        span = int(float_bits(np.float32(1.0) + self.offset) - float_bits(self.offset))
        half = (self.size - 1) // 2
        if self.size not in LUT_SIZES[1:] or span % half:
            raise ValueError(f"LUT size must be one of {LUT_SIZES[1:]}, got {self.size}")
        return span // half

    @property
    def origin(self) -> float:
        return float(float_bits(self.offset))

    def nodes(self) -> np.ndarray:
        b = float_bits(self.offset) + np.arange(self.size) * self.step
        x = b.astype(np.int32).view(np.float32) - self.offset
        x[0] = 0.0
        return x.astype(np.float32)


def ocio_apply(rgb: np.ndarray, t: ocio.DisplayTransform) -> np.ndarray:
    """OCIO's display transform `t` on (..., 3) scene-linear float32 (OpenImageIO's
    ``ImageBufAlgo.ociodisplay``, as oiiotool runs it): display values, float32."""
    import OpenImageIO as oiio

    rgb = np.asarray(rgb, dtype=np.float32)
    flat = np.ascontiguousarray(rgb.reshape(-1, 1, 3))
    if flat.size == 0:
        return rgb.copy()
    buf = oiio.ImageBuf(flat)
    out = oiio.ImageBufAlgo.ociodisplay(buf, t.display, t.view, fromspace=t.working_space,
                                        looks=t.look, colorconfig=t.config)
    if out.has_error:
        raise ocio.OcioError(f"OCIO display transform failed: {out.geterror()}")
    return np.asarray(out.get_pixels(oiio.FLOAT), dtype=np.float32).reshape(rgb.shape)


_BAKE_LOCK = threading.Lock()


LUT_FORMAT_VERSION = 1
"""Layout of a kept LUT (the `Shaper` lattice, [r, g, b] -> rgb float32); part of its key."""
BUILTIN_CONFIG_PREFIX = "ocio://"
"""OCIO's built-in configs (``ocio://...``): fixed for an OCIO release, so their LUTs are
kept between processes; a config file (which may name LUT files of its own) is baked
anew by every process."""


def _bake_now(t: ocio.DisplayTransform, size: int) -> np.ndarray:
    x = Shaper(size).nodes()
    grid = np.stack(np.meshgrid(x, x, x, indexing="ij"), axis=-1)  # [r, g, b] -> rgb
    return np.clip(ocio_apply(grid, t), 0.0, 1.0).astype(np.float32)


@functools.cache
def _baked(t: ocio.DisplayTransform, size: int) -> np.ndarray:
    if not (t.config or "").startswith(BUILTIN_CONFIG_PREFIX):
        return _bake_now(t, size)
    import OpenImageIO as oiio

    key = (LUT_FORMAT_VERSION, oiio.__version__, oiio.get_string_attribute(
        "opencolorio_version"), table_cache.source_digest(__file__), t.config, t.display,
        t.view, t.look, t.working_space, size)
    return table_cache.kept("ocio-lut", key, lambda: {"lut": _bake_now(t, size)})["lut"]


def bake(t: ocio.DisplayTransform, size: int = LUT_SIZE) -> np.ndarray:
    """The (size, size, size, 3) LUT of `t` on the `Shaper` lattice, indexed [r, g, b]:
    OCIO's output at each node, clipped to [0, 1]. Made once per process (0.2-0.4 s at
    65^3 for the ACES 2.0 view on 2 cores), and for OCIO's built-in configs once per
    machine: kept in the kernel cache (`oceanwarp.util.table_cache`)."""
    with _BAKE_LOCK:
        return _baked(t, size)


@wp.func
def _lattice(v: float, origin: float, inv_step: float, offset: float, top: float) -> float:
    """The lattice coordinate of channel value `v` (`Shaper`)."""
    x = v
    if not (x >= 0.0):  # negative or NaN
        x = 0.0
    bits = wp.cast(x + offset, wp.int32)
    return wp.min((float(bits) - origin) * inv_step, top)


@wp.kernel
def lut_kernel(
    src: wp.array(dtype=wp.vec3),
    scale: float,
    half_input: int,
    lut: wp.array(dtype=wp.vec3),
    n: int,
    origin: float,
    inv_step: float,
    offset: float,
    first: int,
    dst: wp.array(dtype=wp.vec3),
):
    """dst[i] = LUT(src[i] (rounded to half with `half_input`) x scale): tetrahedral
    interpolation in the n^3 lattice `lut` (flat, index (r n + g) n + b)."""
    i = wp.tid() + first
    c = src[i]
    if half_input != 0:
        c = wp.vec3(wp.float32(wp.float16(c[0])), wp.float32(wp.float16(c[1])),
                    wp.float32(wp.float16(c[2])))
    c = c * scale
    top = float(n - 1)
    fr = _lattice(c[0], origin, inv_step, offset, top)
    fg = _lattice(c[1], origin, inv_step, offset, top)
    fb = _lattice(c[2], origin, inv_step, offset, top)
    r0 = wp.min(int(fr), n - 2)
    g0 = wp.min(int(fg), n - 2)
    b0 = wp.min(int(fb), n - 2)
    dr = fr - float(r0)
    dg = fg - float(g0)
    db = fb - float(b0)
    sr = n * n  # index strides of r, g, b
    sg = n
    base = r0 * sr + g0 * sg + b0
    # The tetrahedron of the cube that holds the point: walk from corner 000 to 111 along
    # the axes in order of decreasing fraction (d1 >= d2 >= d3), offsets s1, s2.
    s1 = sr
    s2 = sr + sg
    d1 = dr
    d2 = dg
    d3 = db
    if dr >= dg:
        if dg >= db:  # r g b
            pass
        elif dr >= db:  # r b g
            s2 = sr + 1
            d2 = db
            d3 = dg
        else:  # b r g
            s1 = 1
            s2 = sr + 1
            d1 = db
            d2 = dr
            d3 = dg
    else:
        if db >= dg:  # b g r
            s1 = 1
            s2 = sg + 1
            d1 = db
            d2 = dg
            d3 = dr
        elif db >= dr:  # g b r
            s1 = sg
            s2 = sg + 1
            d1 = dg
            d2 = db
            d3 = dr
        else:  # g r b
            s1 = sg
            d1 = dg
            d2 = dr
    c0 = lut[base]
    c1 = lut[base + s1]
    c2 = lut[base + s2]
    c3 = lut[base + sr + sg + 1]
    out = c0 + (c1 - c0) * d1 + (c2 - c1) * d2 + (c3 - c2) * d3
    dst[i] = wp.vec3(wp.clamp(out[0], 0.0, 1.0), wp.clamp(out[1], 0.0, 1.0),
                     wp.clamp(out[2], 0.0, 1.0))


def half_rounded(linear: np.ndarray) -> np.ndarray:
    """The values a half-float EXR of `linear` holds, as float32."""
    return np.asarray(linear, dtype=np.float32).astype(np.float16).astype(np.float32)


class Display:
    """The display transform of one render config on one device: ``apply(linear,
    exposure_ev)`` -> display-referred float32 in [0, 1] (H x W x 3 in, same shape out).

    `transform` is the resolved `ocio.DisplayTransform`; `lut_size` 0 runs OCIO on every
    pixel, else the baked LUT; `threads` CPU threads split the pixels.
    """

    def __init__(self, transform: ocio.DisplayTransform, lut_size: int = LUT_SIZE,
                 device="cpu", threads: int = 1):
        self.transform = transform
        self.lut_size = int(lut_size)
        self.device = wp.get_device(device)
        self.threads = 1 if self.device.is_cuda else max(1, int(threads))
        self._lut = None
        self._arrays: dict[int, tuple[wp.array, wp.array]] = {}

    @classmethod
    def from_config(cls, render_cfg, device="cpu", threads: int = 1) -> Display:
        """The `Display` of a config's ``render`` section (``ocio`` and ``tonemap``)."""
        o = render_cfg.ocio
        t = ocio.resolve(o.config, o.display, o.view, o.look, render_cfg.tonemap.value)
        return cls(t, o.lut_size, device, threads)

    def lut(self) -> wp.array:
        """The baked LUT on this display's device (baked on first use)."""
        if self._lut is None:
            flat = bake(self.transform, self.lut_size).reshape(-1, 3)
            with _BAKE_LOCK:  # one compile, before threads launch it at once
                wp.load_module(lut_kernel.module, device=self.device)
            self._lut = wp.array(flat, dtype=wp.vec3, device=self.device)
        return self._lut

    def apply(self, linear: np.ndarray, exposure_ev: float) -> np.ndarray:
        t = self.transform
        if not t.is_ocio:
            return tonemap.display_encode(linear, exposure_ev, tonemap.Tonemap(t.builtin),
                                          device=self.device)
        linear = np.asarray(linear, dtype=np.float32)
        if linear.shape[-1:] != (3,):
            raise ValueError(f"linear must be (..., 3), got {linear.shape}")
        scale = np.float32(2.0**exposure_ev)
        if self.lut_size == 0:
            out = ocio_apply(half_rounded(linear) * scale, t)
            return np.clip(out, 0.0, 1.0)
        return self._apply_lut(linear, float(scale))

    def _apply_lut(self, linear: np.ndarray, scale: float) -> np.ndarray:
        flat = np.ascontiguousarray(linear.reshape(-1, 3))
        count = flat.shape[0]
        if count == 0:
            return np.zeros(linear.shape, dtype=np.float32)
        lut = self.lut()
        out = np.empty_like(flat)
        if self.device.is_cpu:  # the kernel reads and writes the numpy arrays in place
            src = wp.array(flat, dtype=wp.vec3, device=self.device, copy=False)
            dst = wp.array(out, dtype=wp.vec3, device=self.device, copy=False)
        else:
            if count not in self._arrays:  # one pair per image size, reused
                self._arrays = {count: (wp.empty(count, dtype=wp.vec3, device=self.device),
                                        wp.empty(count, dtype=wp.vec3, device=self.device))}
            src, dst = self._arrays[count]
            src.assign(flat)
        sh = Shaper(self.lut_size)

        def part(first: int, n: int) -> None:
            wp.launch(lut_kernel, dim=n, inputs=[src, scale, 1, lut, self.lut_size, sh.origin,
                                                 1.0 / sh.step, float(sh.offset), first],
                      outputs=[dst], device=self.device)

        parallel.for_blocks(part, count, self.threads, "display")
        if not self.device.is_cpu:
            out = dst.numpy()
        return out.reshape(linear.shape)


def display_metadata(d: Display, exposure_ev: float) -> dict:
    """What frame files say about the display transform of `d` (EXR ``oiio:ColorSpace``:
    the config's name of the scene-linear space; ``oceanwarp:*`` the rest)."""
    t = d.transform
    meta = {"display_exposure_ev": float(exposure_ev), "display_transform": t.describe(),
            "oiio:ColorSpace": SCENE_LINEAR}
    if t.config is not None:
        meta["oiio:ColorSpace"] = t.working_space
        meta.update(ocio_config=t.config, ocio_display=t.display, ocio_view=t.view,
                    ocio_look=t.look)
        if t.is_ocio:
            meta["display_lut_size"] = d.lut_size
    return meta
