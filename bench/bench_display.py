"""Display transform benchmark: ms per 1920x1080 frame, scene-linear -> display values.

Usage: python bench/bench_display.py [--quick] [--json PATH]

The frame is configs/default.yaml rendered at 1920x1080 (a real frame: the LUT's
memory access follows the image). Timed, each the median of repeats after a warm-up
(the LUT bake and the kernel compile excluded), with min and max:

- the OCIO display transform as oceanwarp applies it: the baked 65^3 LUT in a Warp
  kernel (`oceanwarp.render.colour.Display`), with the ACES 2.0 SDR view and with
  Un-tone-mapped, at the renderer's default thread count;
- peers in the same run: OCIO itself on every pixel (OpenImageIO's
  ``ImageBufAlgo.ociodisplay``, ``render.ocio.lut_size: 0``), and the built-in ACES fit
  of `oceanwarp.render.tonemap` (the display of ``render.ocio.config: null``);
- the one-off bake of each LUT (first use in a process), and the LUT's largest
  difference from OCIO on this frame in 8-bit codes.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import timing
from timing import timed

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

WIDTH, HEIGHT = 1920, 1080
VIEWS = ("ACES 2.0 - SDR 100 nits (Rec.709)", "Un-tone-mapped")


def _frame() -> tuple[np.ndarray, float]:
    import oceanwarp

    cfg = oceanwarp.load_config(ROOT / "configs" / "default.yaml",
                                [f"render.width={WIDTH}", f"render.height={HEIGHT}"])
    r = oceanwarp.Renderer(cfg)
    return r.render(0), r.renderer.display_exposure_ev


def run(quick: bool = False) -> dict:
    from oceanwarp.util.warp_runtime import init

    init()
    from oceanwarp.render import colour, tonemap
    from oceanwarp.util import ocio

    repeats = 5 if quick else 15
    threads = os.cpu_count() or 1
    linear, ev = _frame()
    out: dict = {"size": f"{WIDTH}x{HEIGHT}", "threads": threads, "lut_size": colour.LUT_SIZE}
    rows = []
    for view in VIEWS:
        t = ocio.resolve(ocio.STUDIO_CONFIG, None, view, "", "aces")
        t0 = time.perf_counter()
        colour.bake(t, colour.LUT_SIZE)
        bake_s = time.perf_counter() - t0
        d = colour.Display(t, colour.LUT_SIZE, threads=threads)
        lut = timed(lambda d=d: d.apply(linear, ev), repeats)
        exact = colour.Display(t, 0)
        ocio_t = timed(lambda e=exact: e.apply(linear, ev), 1 if quick else 2)
        codes = [np.rint(x * 255).astype(int)
                 for x in (d.apply(linear, ev), exact.apply(linear, ev))]
        worst = int(np.abs(codes[0] - codes[1]).max())
        share = float(np.mean(codes[0] != codes[1]))
        out[view] = {"lut": lut, "ocio_per_pixel": ocio_t, "bake_s": bake_s,
                     "max_code_difference": worst, "share_of_codes_off_by_one": share}
        rows.append((view, lut, ocio_t, bake_s, worst, share))
    builtin = timed(lambda: tonemap.display_encode(linear, ev, tonemap.Tonemap.aces),
                     repeats)
    out["builtin_aces_fit"] = builtin
    print(f"display transform, {WIDTH}x{HEIGHT}, {threads} thread(s), "
          f"{colour.LUT_SIZE}^3 LUT (median [min, max] ms)")
    for view, lut, ocio_t, bake_s, worst, share in rows:
        print(f"  {view:36s} LUT {lut['median_ms']:7.1f} [{lut['min_ms']:.1f}, "
              f"{lut['max_ms']:.1f}]   OCIO per pixel {ocio_t['median_ms']:8.0f}   "
              f"ratio {lut['median_ms'] / ocio_t['median_ms']:.3f}   bake {bake_s:.2f} s   "
              f"max diff {worst} code(s) ({share:.1%} off by one)")
    print(f"  built-in ACES fit (no OCIO)          {builtin['median_ms']:7.1f} "
          f"[{builtin['min_ms']:.1f}, {builtin['max_ms']:.1f}]")
    return out


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, 'fewer sizes and repeats', argv)


if __name__ == "__main__":
    sys.exit(main())
