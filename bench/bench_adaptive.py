"""Adaptive sampling benchmark (#17): configs/default.yaml at 1920x1080, 4 spp, uniform
against adaptive (`render.adaptive`): time, the fraction of pixels refined, the time of
each stage of the adaptive frame, and the quality of both against a 64-spp uniform frame
(mean absolute error of the display values and mean LDR-FLIP, as `regress` computes it).

Usage: python bench/bench_adaptive.py [--quick] [--json PATH]

Every timing is the median of the repeats (uniform and adaptive alternating, after a
warm-up render each), wall and CPU (process) time, with the 1-minute load average
before and after: on a shared host the wall times say little without it. ``--quick``
renders 960x540 and a 16-spp reference.
"""

from __future__ import annotations

import functools
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import timing

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _time(fn) -> tuple[float, float]:
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _stages(r, frame) -> dict:
    """Wall seconds of the adaptive frame's stages: centres, flags, refinement."""
    import warp as wp

    from oceanwarp.render import adaptive, camera, march
    from oceanwarp.util import parallel

    cam, mp, sh = r._prepare(frame, 0.0)
    fields = frame.fields

    def run(method, *args):
        parallel.run_all([functools.partial(method, *args, *b) for b in r._bands], "render",
                         inline=False)

    footprint = sh.footprint_px
    sh.footprint_px = camera.sample_footprint(r.cfg.render.model_copy(update={"samples": 1}))
    centre, _ = _time(lambda: run(r._centre_band, cam, mp, sh, fields))
    sh.footprint_px = footprint

    def flags():
        run(r._contrast_band)
        run(r._groups_band)
        r._refined_host = np.array(r._refined.numpy(), copy=True)

    mask, _ = _time(flags)
    entries = adaptive.group_list(r._refined_host)
    lists = [wp.array(p, dtype=wp.int32, device=r.device)
             for p in adaptive.split_groups(entries, r.threads, march.BEAMS)]
    refine, _ = _time(lambda: parallel.run_all(
        [functools.partial(r._refine, cam, mp, sh, fields, g) for g in lists], "render",
        inline=False))
    return {"centre_s": centre, "flags_s": mask, "refine_s": refine}


def run(quick: bool = False) -> dict:
    from oceanwarp.util.warp_runtime import init

    init()
    from oceanwarp.config import load
    from oceanwarp.ocean.simulate import make_ocean
    from oceanwarp.regress.compare import flip
    from oceanwarp.render.renderer import Renderer

    w, h = (960, 540) if quick else (1920, 1080)
    ref_spp = 16 if quick else 64
    repeats = 2 if quick else 5

    def cfg(samples, *extra):
        return load(ROOT / "configs" / "default.yaml",
                    [f"render.width={w}", f"render.height={h}", f"render.samples={samples}",
                     *extra])

    frame = make_ocean(cfg(1)).frame(0.0)
    uniform = Renderer(cfg(4, "render.adaptive=false"))
    adaptive = Renderer(cfg(4))
    load0 = os.getloadavg()[0]
    img_u = uniform.render(frame, 0.0)
    img_a = adaptive.render(frame, 0.0)
    times = {"uniform": [], "adaptive": []}
    for _ in range(repeats):
        times["uniform"].append(_time(lambda: uniform.render(frame, 0.0)))
        times["adaptive"].append(_time(lambda: adaptive.render(frame, 0.0)))
    stages = _stages(adaptive, frame)
    load1 = os.getloadavg()[0]

    reference = Renderer(cfg(ref_spp, "render.adaptive=false")).render(frame, 0.0)
    display = adaptive.display
    d_ref = display(reference)
    quality = {}
    for name, img in (("uniform", img_u), ("adaptive", img_a)):
        d = display(img)
        quality[name] = {"mae": float(np.abs(d - d_ref).mean()),
                         "mae_linear": float(np.abs(img - reference).mean()),
                         "flip": float(flip(d_ref, d)[0])}
    res = {"width": w, "height": h, "samples": 4, "reference_samples": ref_spp,
           "threads": adaptive.threads, "threshold": adaptive.cfg.render.adaptive_threshold,
           "refined_fraction": adaptive.refined_fraction(), "load_before": load0,
           "load_after": load1, "stages": stages, "quality": quality}
    for name in times:
        wall = [t[0] for t in times[name]]
        cpu = [t[1] for t in times[name]]
        res[name] = {"median_s": statistics.median(wall), "min_s": min(wall),
                     "cpu_median_s": statistics.median(cpu)}
    res["ratio"] = res["adaptive"]["median_s"] / res["uniform"]["median_s"]
    print(f"configs/default.yaml {w}x{h}, 4 spp, {adaptive.threads} threads, load average "
          f"{load0:.1f} -> {load1:.1f}; reference {ref_spp} spp")
    print(f"{'':>9} {'median s':>9} {'min s':>7} {'cpu s':>7} {'MAE':>8} {'FLIP':>8}")
    for name in ("uniform", "adaptive"):
        t, q = res[name], quality[name]
        print(f"{name:>9} {t['median_s']:>9.3f} {t['min_s']:>7.3f} {t['cpu_median_s']:>7.3f} "
              f"{q['mae']:>8.5f} {q['flip']:>8.5f}")
    print(f"adaptive / uniform {res['ratio']:.3f}; refined {res['refined_fraction']:.1%} of "
          f"the pixels (threshold {res['threshold']}); stages: centres "
          f"{stages['centre_s']:.3f} s, flags {stages['flags_s']:.3f} s, refinement "
          f"{stages['refine_s']:.3f} s")
    return res


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, '960x540, 16-spp reference', argv)


if __name__ == "__main__":
    sys.exit(main())
