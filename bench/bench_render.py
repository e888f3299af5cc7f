"""Render benchmark: ms per frame at 640x360 and 1920x1080, 1 and 4 samples per pixel.

Usage: python bench/bench_render.py [--quick] [--json PATH]

Renders configs/default.yaml (the FFT ocean of `oceanwarp.ocean.simulate` when it is
importable, else an analytic frame) with the renderer's default thread count. Every
timing is the median of >= 3 renders after a warm-up render (compile and allocation
excluded), with min and max. The peer, measured in the same run at the same size and
samples per pixel: a Blender Cycles CPU frame of a comparable ocean (bench/blender_peer.py:
the Ocean modifier mesh, a glass water, a Nishita sky and a sun, every core), printed as
the ratio oceanwarp / Cycles; without Blender's Python module the peer is skipped with a
line saying how to get it (bench/peers.py). A minimal Warp kernel that writes every
pixel of the image is the floor. Absolute times on shared machines vary by ~30 %,
ratios to same-run peers less. --quick: 640x360 only, Cycles once per row.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import peers as peers_mod
import timing
from timing import timed

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SIZES = [(640, 360), (1920, 1080)]
SAMPLES = [1, 4]


def _frame(cfg):
    try:
        from oceanwarp.ocean.simulate import make_ocean
    except ImportError:
        make_ocean = None
    if make_ocean is not None:
        return make_ocean(cfg, device="cpu").frame(0.0), "fft ocean (simulate.make_ocean)"
    from oceanwarp.ocean.sampling import analytic_frame

    rng = np.random.default_rng(1)
    waves = [(0.6 / (1 + i), int(rng.integers(-12, 12)), int(rng.integers(1, 12)),
              rng.uniform(0, 2 * np.pi)) for i in range(16)]
    return analytic_frame(waves, patch_size=200.0, n=256), "analytic frame (16 sinusoids)"


def _touch(width: int, height: int, repeats: int) -> dict:
    import warp as wp

    @wp.kernel
    def touch(out: wp.array2d(dtype=wp.vec3)):
        j, i = wp.tid()
        out[j, i] = wp.vec3(float(i), float(j), 0.0)

    out = wp.empty((height, width), dtype=wp.vec3, device="cpu")
    touch_t = timed(lambda: wp.launch(touch, dim=(height, width), inputs=[out], device="cpu"),
                     max(repeats, 5))
    return {f"touch_{width}x{height}_ms": touch_t["median_ms"]}


def run(quick: bool = False) -> dict:
    from oceanwarp.util.warp_runtime import init

    init()
    from oceanwarp.config import load
    from oceanwarp.render.renderer import Renderer

    base = load(ROOT / "configs" / "default.yaml")
    frame, source = _frame(base)
    repeats = 3 if quick else 5
    cases = [(640, 360, 1), (640, 360, 4)] if quick else [
        (w, h, s) for (w, h) in SIZES for s in SAMPLES]
    peers = _touch(1920, 1080, repeats)
    results = {"frame": source, "threads": None, "cases": [], "peers": peers}
    skip = peers_mod.skipped_line()
    if skip:
        print(skip)
    print(f"frame: {source}; floor: a kernel touching 1920x1080 "
          f"{peers['touch_1920x1080_ms']:.2f} ms")
    print(f"{'size':>10} {'spp':>4} {'median ms':>10} {'min':>8} {'max':>8} {'ms/sample':>10} "
          f"{'Cycles ms':>10} {'ratio':>6} {'march':>6} {'refine':>6}")
    for w, h, spp in cases:
        cfg = load(ROOT / "configs" / "default.yaml",
                   [f"render.width={w}", f"render.height={h}", f"render.samples={spp}"])
        r = Renderer(cfg, device="cpu")
        results["threads"] = r.threads
        t = timed(lambda r=r: r.render(frame, 0.0), repeats)
        steps = r.march_steps()
        hits = r.hits()[..., 3] == 1
        march = float(steps[..., 0][hits].mean()) if hits.any() else 0.0
        refine = float(steps[..., 1][hits].mean()) if hits.any() else 0.0
        cycles = None if skip else peers_mod.cycles_frame(w, h, spp, 1 if quick else 3)
        row = {"width": w, "height": h, "samples": spp, **t,
               "ms_per_sample": t["median_ms"] / spp, "cycles": cycles,
               "ratio_to_cycles": t["median_ms"] / cycles["median_ms"] if cycles else None,
               "mean_march_steps": march, "mean_refine_steps": refine}
        results["cases"].append(row)
        peer = (f"{cycles['median_ms']:>10.0f} {row['ratio_to_cycles']:>6.3f}" if cycles
                else f"{'-':>10} {'-':>6}")
        print(f"{w:>5}x{h:<4} {spp:>4} {t['median_ms']:>10.1f} {t['min_ms']:>8.1f} "
              f"{t['max_ms']:>8.1f} {row['ms_per_sample']:>10.1f} {peer} "
              f"{march:>6.1f} {refine:>6.1f}")
    return results


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, '640x360 only, 3 repeats', argv)


if __name__ == "__main__":
    sys.exit(main())
