"""Adaptive sampling: which lane groups of a frame get ``render.samples`` more samples.

With ``render.adaptive`` (and ``render.samples`` > 1) the renderer first shades every
pixel once at its centre -- the 1-spp image, whose horizon is already integrated by
coverage over the whole pixel (`camera.horizon_split`) -- and then only the pixels where
that image is not smooth get the full sample pattern of ``render.samples`` samples on top
of their centre sample (weight 1, the filter's value at the centre). Keeping the centre
costs nothing and measured better than dropping it: at 1080p the flags' threshold for
FLIP parity with uniform 4 spp refines 29 % of the pixels instead of 39 %, with a 15 %
lower MAE; the uniform pattern's 4 samples alone, or the centre with 3 of them, are
worse estimates than the centre with 4. The decision, from the centre image only (so it
depends on neither the thread split nor the device):

1. `tonemapped_luminance`: each pixel's luminance in a display-like space,
   v = sqrt(y / (1 + y)), y = 2^EV Y with EV the display exposure and Y the Rec. 709
   luminance: a Reinhard curve (Reinhard et al. 2002, "Photographic tone reproduction
   for digital images") with a gamma of 2; on configs/default.yaml its correlation with
   the luminance of the real display transform (ACES through OCIO) is 0.9993.
2. `neighbour_laplacian_kernel`: a pixel is flagged where v differs from the mean of
   its 8 neighbours by more than ``render.adaptive_threshold`` -- the discrete Laplacian,
   the error a centre sample makes of a smooth image (a linear gradient, which the
   centre samples exactly, is not flagged; on the sky the centre frame is closer to a
   64-spp frame than uniform 4 spp is) -- or where a neighbour sees another scene object
   (silhouettes). Crest silhouettes, glints, foam edges and the sun's disk show as a
   Laplacian.
3. `flagged_groups_kernel`: a lane group (``lanes`` adjacent pixels of a row, the
   march's unit: `march.CPU_LANES` on the CPU, one pixel on CUDA) is refined where it
   holds a flagged pixel: the lanes march in lock-step, so its other pixels cost little
   more. (A 1-pixel dilation of the flags measured no better for its cost: at 1080p
   0.353 of the pixels refined for FLIP 0.00593 against 0.280 for 0.00613 without it,
   where the Laplacian gets 0.00562 at 0.394, before the centre was kept.)

The refined groups are marched and shaded as a list (`march.launch_march`'s
``group_list``, `renderer.shade_kernel`'s list mode; on the CPU dealt to the threads by
`split_groups`, on CUDA built on the device by `DeviceGroupList`), each group with the
same arithmetic as in a uniform render (its hits are the rows' bit for bit), so a refined
pixel is its centre and the uniform render's samples and an unrefined one the 1-spp
render's pixel exactly (tests/test_adaptive.py).

Measured (README, Rendering; bench/bench_adaptive.py): on configs/default.yaml at 4 spp
the adaptive frame's mean absolute error and FLIP against a 64-spp frame are no worse
than uniform 4 spp's with about 30 % of the pixels refined; those are the sea's, whose
waves vary at the pixel scale.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

LUMINANCE = wp.constant(wp.vec3(0.2126, 0.7152, 0.0722))
"""Rec. 709 / sRGB luminance weights of linear RGB (ITU-R BT.709-6)."""


@wp.func
def tonemapped_luminance(c: wp.vec3, exposure: float):
    """sqrt(y / (1 + y)) of the luminance y = exposure Y of linear RGB ``c`` [1]."""
    y = wp.max(wp.dot(c, LUMINANCE) * exposure, 0.0)
    return wp.sqrt(y / (1.0 + y))


CPU_SPAN = 16
"""Pixels of a row per thread of the per-pixel kernels here on the CPU (one on CUDA): a
Warp thread's own cost (unravelling its index by integer divisions) is paid once per
span; the Laplacian's launch over 320 x 180 measured 1.0 ms one pixel per thread."""


def span_for(device) -> int:
    """Pixels of a row per thread of this module's per-pixel kernels on ``device``."""
    return 1 if wp.get_device(device).is_cuda else CPU_SPAN


@wp.kernel
def tonemapped_luminance_kernel(image: wp.array2d(dtype=wp.vec3), exposure: float,
                                row0: int, row_step: int, span: int,
                                tone: wp.array2d(dtype=float)):
    """`tonemapped_luminance` of rows row0 + i row_step of ``image``, ``span`` pixels of a
    row per thread (i, j)."""
    i, j = wp.tid()
    row = row0 + i * row_step
    for col in range(j * span, wp.min(j * span + span, image.shape[1])):
        tone[row, col] = tonemapped_luminance(image[row, col], exposure)


@wp.func
def laplacian_flag(tone: wp.array2d(dtype=float), object_hits: wp.array2d(dtype=wp.vec2),
                   object_count: int, threshold: float, row: int, col: int):
    """`neighbour_laplacian_kernel`'s flag of pixel (col, row)."""
    h = tone.shape[0]
    w = tone.shape[1]
    v = tone[row, col]
    oid = wp.float32(-1.0)
    if object_count > 0:
        oid = object_hits[row, col][1]
    flag = wp.int32(0)
    total = wp.float32(0.0)
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            if dx != 0 or dy != 0:
                r = row + dy
                c = col + dx
                if r >= 0 and r < h and c >= 0 and c < w:
                    total += tone[r, c]
                    if object_count > 0:
                        if object_hits[r, c][1] != oid:
                            flag = 1
                else:
                    # Past the border: the opposite neighbour mirrored through the pixel
                    # (linear extrapolation, so a gradient is not an edge there either).
                    ro = wp.clamp(row - dy, 0, h - 1)
                    co = wp.clamp(col - dx, 0, w - 1)
                    total += 2.0 * v - tone[ro, co]
    if wp.abs(total * 0.125 - v) > threshold:
        flag = 1
    return flag


@wp.kernel
def neighbour_laplacian_kernel(tone: wp.array2d(dtype=float),
                               object_hits: wp.array2d(dtype=wp.vec2), object_count: int,
                               threshold: float, row0: int, row_step: int, span: int,
                               flags: wp.array2d(dtype=wp.int32)):
    """1 where a pixel's tone differs from the mean of its 8 neighbours by more than
    ``threshold`` -- the discrete Laplacian, the error of a centre sample of a smooth
    image; past the image's border the opposite neighbour is mirrored through the pixel --
    or where a neighbour sees another object, else 0 (rows row0 + i row_step, ``span``
    pixels of a row per thread (i, j))."""
    i, j = wp.tid()
    row = row0 + i * row_step
    w = tone.shape[1]
    for col in range(j * span, wp.min(j * span + span, w)):
        flags[row, col] = laplacian_flag(tone, object_hits, object_count, threshold, row, col)


@wp.kernel
def flagged_groups_kernel(flags: wp.array2d(dtype=wp.int32), lanes: int, row0: int,
                          row_step: int, groups: wp.array2d(dtype=wp.int32)):
    """1 for a group of ``lanes`` pixels of a row with a flagged pixel in it (rows
    row0 + i row_step; ``groups`` is height x ceil(width / lanes))."""
    i, g = wp.tid()
    row = row0 + i * row_step
    c1 = wp.min(g * lanes + lanes, flags.shape[1])
    any_flag = wp.int32(0)
    for c in range(g * lanes, c1):
        any_flag = any_flag | flags[row, c]
    groups[row, g] = any_flag


@wp.kernel
def scatter_flagged_kernel(flags: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32),
                           entries: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    """Entry ``offsets[i]`` of ``entries`` is i where ``flags[i]`` is set (``offsets`` the
    exclusive prefix sum of ``flags``); ``count[0]`` the number set."""
    i = wp.tid()
    if flags[i] != 0:
        entries[offsets[i]] = i
    last = flags.shape[0] - 1
    if i == last:
        count[0] = offsets[last] + wp.where(flags[last] != 0, 1, 0)


# ----------------------------------------------------------------------------- host


def tonemapped_luminance_rows(image: wp.array, exposure: float, tone: wp.array, row0: int,
                              rows: int, row_step: int, *, device) -> None:
    """`tonemapped_luminance_kernel` over rows row0 + i row_step, i < rows."""
    if rows > 0:
        span = span_for(device)
        wp.launch(tonemapped_luminance_kernel, dim=(rows, (image.shape[1] + span - 1) // span),
                  inputs=[image, float(exposure), int(row0), int(row_step), span, tone],
                  device=device)


def neighbour_laplacian_rows(tone: wp.array, object_hits: wp.array, object_count: int,
                             threshold: float, flags: wp.array, row0: int, rows: int,
                             row_step: int, *, device) -> None:
    """`neighbour_laplacian_kernel` over rows row0 + i row_step, i < rows."""
    if rows > 0:
        span = span_for(device)
        wp.launch(neighbour_laplacian_kernel, dim=(rows, (tone.shape[1] + span - 1) // span),
                  inputs=[tone, object_hits, int(object_count), float(threshold), int(row0),
                          int(row_step), span, flags], device=device)


def flagged_groups_rows(flags: wp.array, lanes: int, groups: wp.array, row0: int, rows: int,
                        row_step: int, *, device) -> None:
    """`flagged_groups_kernel` over rows row0 + i row_step, i < rows."""
    if rows > 0:
        wp.launch(flagged_groups_kernel, dim=(rows, groups.shape[1]),
                  inputs=[flags, int(lanes), int(row0), int(row_step), groups], device=device)


def group_list(groups: np.ndarray) -> np.ndarray:
    """The refined groups as sorted int32 entries row * groups + group."""
    return np.flatnonzero(np.asarray(groups).reshape(-1)).astype(np.int32)


class DeviceGroupList:
    """`group_list` built where the groups are, without their copy to the host: an
    exclusive prefix sum of the flags (`warp.utils.array_scan`) and a scatter of the
    flagged indices (ascending, so the same entries as `group_list`); only their count
    comes back. Used where one thread renders (always on CUDA, where the host's
    ``flatnonzero`` of a 1080p frame's per-pixel groups, 2 M flags and 8 MB copied back,
    took 5-6 ms of a 15 ms 4-spp frame on an H200)."""

    def __init__(self, shape: tuple[int, int], device):
        n = int(shape[0]) * int(shape[1])
        self.device = device
        self.offsets = wp.empty(n, dtype=wp.int32, device=device)
        self.entries = wp.empty(n, dtype=wp.int32, device=device)
        self.count = wp.zeros(1, dtype=wp.int32, device=device)

    def __call__(self, groups: wp.array) -> wp.array:
        """The refined groups of ``groups`` (2-D 0/1 flags) as sorted entries row *
        groups + group, a view of this list's buffer."""
        flat = groups.flatten()
        wp.utils.array_scan(flat, self.offsets, inclusive=False)
        wp.launch(scatter_flagged_kernel, dim=flat.shape[0],
                  inputs=[flat, self.offsets, self.entries, self.count], device=self.device)
        n = int(self.count.numpy()[0])
        return self.entries[:n]


def split_groups(entries: np.ndarray, parts: int, block: int) -> list[np.ndarray]:
    """``entries`` dealt to ``parts`` threads in blocks of ``block`` consecutive entries,
    round-robin (block b to thread b mod parts): the blocks are the same whatever the
    thread count (the beams of a block march together), and the costly groups near the
    horizon, adjacent in the list, are spread over the threads. Empty parts are dropped."""
    n = len(entries)
    blocks = (n + block - 1) // block
    out = []
    for p in range(max(1, int(parts))):
        mine = np.arange(p, blocks, max(1, int(parts)))
        if mine.size == 0:
            continue
        idx = (mine[:, None] * block + np.arange(block)[None, :]).reshape(-1)
        out.append(np.ascontiguousarray(entries[idx[idx < n]]))
    return out


def sample_counts(groups: np.ndarray, lanes: int, width: int, samples: int) -> np.ndarray:
    """Samples per pixel (H x W float32): ``samples`` in refined groups (the renderer passes
    its centre and the pattern, ``render.samples`` + 1), 1 elsewhere."""
    g = np.asarray(groups, dtype=bool)
    px = np.repeat(g, lanes, axis=1)[:, :width]
    return np.where(px, float(samples), 1.0).astype(np.float32)


__all__ = ["DeviceGroupList", "flagged_groups_rows", "group_list", "neighbour_laplacian_rows",
           "sample_counts", "split_groups", "tonemapped_luminance", "tonemapped_luminance_rows"]
