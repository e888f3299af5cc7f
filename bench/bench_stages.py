"""Where the time of one CPU frame goes, stage by stage, and its physical limit.

    python bench/bench_stages.py [--quick] [--json PATH]

Renders configs/default.yaml at 1920x1080 (--quick: 640x360) with 1 and 4 samples per
pixel, every core, and times each stage of a frame through public entry points, with
no kernel edited:

- ocean: `OceanSimulation.frame(t)` (spectrum, FFTs, fields, foam history);
- bounds: the renderer's per-frame preparation (`Renderer._prepare`: surface bounds
  and LOD tables, camera, march parameters, sky rows), timed by wrapping the method;
  render_rest is the rest of `Renderer.render` (band dispatch, the image's copy);
- march and shading: every `wp.launch` is timed (a wrapper of `warp.launch`; CPU
  launches are synchronous, so a launch's wall time is its work), summed per kernel
  over the band threads (thread-seconds) and shown as that sum over the thread count,
  the stage's share of the frame's wall time;
- passes: the light passes (sky, reflection, specular, transmission, foam, objects,
  fog) of a `PassRenderer` on top of the beauty, the extra time per frame;
- display: exposure and the OCIO display LUT (`FrameRenderer.display`);
- write: the EXR and the PNG of the frame (`FRAME_OUTPUTS`, atomic, read back whole).

Every pixel gets every sample here (``render.adaptive: false`` where the schema has it):
the breakdown is of the uniform frame, the baseline adaptive sampling is held to.
The physical limit: march steps per pixel (`Renderer.march_steps()`, the last sample's
march + refinement steps; beam steps apart), ns per step per core (march thread-seconds
over those steps), and the part of a 4-spp frame spent where a second sample was not
needed: pixels whose 4-spp display value differs from the 1-spp frame's (the first
sample an adaptive renderer would take) by less than one 8-bit code (1/255) in every
channel. Their samples 2-4 are costed per pixel as (its march steps x ns per step +
shading per pixel sample), so the fraction is the saving an ideal adaptive sampler
could make. `run(quick) -> dict` is what bench/run.py calls.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import timing

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SAME_SAMPLE = 1.0 / 255.0
"""Largest display-referred difference (every channel) between a pixel's 4-spp value and
its first sample for which a second sample counts as not needed [1]: one 8-bit code."""

LIGHT_PASSES = ["sky", "reflection", "specular", "transmission", "foam", "objects", "fog"]


class LaunchTimer:
    """Wraps `warp.launch`: thread-seconds per kernel key while `active`."""

    def __init__(self):
        import warp as wp

        self.wp = wp
        self.original = wp.launch
        self.lock = threading.Lock()
        self.seconds: dict[str, float] = defaultdict(float)
        self.active = False

        def launch(kernel, *args, **kwargs):
            if not self.active:
                return self.original(kernel, *args, **kwargs)
            t0 = time.perf_counter()
            try:
                return self.original(kernel, *args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                with self.lock:
                    self.seconds[getattr(kernel, "key", str(kernel))] += dt

        self.wrapper = launch

    def __enter__(self):
        self.wp.launch = self.wrapper
        return self

    def __exit__(self, *exc):
        self.wp.launch = self.original

    @contextmanager
    def measure(self):
        self.seconds.clear()
        self.active = True
        try:
            yield self.seconds
        finally:
            self.active = False


def kernel_stage(key: str) -> str:
    """Which stage a kernel belongs to, by its name (kernels are named after the maths)."""
    k = key.lower()
    if "beam" in k or "march" in k:
        return "march"
    if "pass" in k:
        return "passes"
    if "shade" in k:
        return "shading"
    if "lut" in k or "tonemap" in k or "display" in k:
        return "display"
    return "other"


def _median(xs):
    return float(statistics.median(xs))


def _timed_method(obj, name: str, store: list):
    """Replace bound method `name` of `obj` by one that appends its wall time [s]."""
    inner = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            store.append(time.perf_counter() - t0)

    setattr(obj, name, wrapper)


def stage_breakdown(cfg, repeats: int, timer: LaunchTimer, tmp: Path) -> dict:
    """Median per-stage wall times [ms] of frames of `cfg` (after one warm-up frame)."""
    from oceanwarp.pipeline.render import FRAME_OUTPUTS, FrameRenderer, frame_paths

    fr = FrameRenderer(cfg, device="cpu")
    r = fr.renderer
    threads = r.threads
    fr.linear(0)  # compile / load, tables
    prepare: list[float] = []
    _timed_method(r, "_prepare", prepare)
    rows = defaultdict(list)
    for i in range(repeats):
        frame = i + 1
        t = cfg.frame_time(frame)
        t0 = time.perf_counter()
        ocean = fr.ocean.frame(t)
        rows["ocean"].append(time.perf_counter() - t0)
        prepare.clear()
        with timer.measure() as kernels:
            t0 = time.perf_counter()
            linear = r.render(ocean, t)
            render_s = time.perf_counter() - t0
            by_stage = defaultdict(float)
            for key, s in kernels.items():
                by_stage[kernel_stage(key)] += s
        rows["render"].append(render_s)
        rows["bounds"].append(sum(prepare))
        for stage in ("march", "shading"):
            rows[f"{stage}_thread_s"].append(by_stage[stage])
            rows[stage].append(by_stage[stage] / threads)
        # other kernels (pyramid, bounds) run inside _prepare, whose wall time has them
        rows["bounds_kernels"].append(by_stage["other"])
        t0 = time.perf_counter()
        display = fr.display(linear)
        rows["display"].append(time.perf_counter() - t0)
        meta = fr.metadata(frame)
        paths = frame_paths(cfg, tmp, frame)
        for out in FRAME_OUTPUTS:
            t0 = time.perf_counter()
            out.write(cfg, paths[out.key], linear, display, meta, None)
            rows[f"write_{out.key}"].append(time.perf_counter() - t0)
    res = {k: 1e3 * _median(v) for k, v in rows.items()}
    res["threads"] = threads
    # the rest of the render call: band dispatch, host copies, what no kernel shows
    res["render_rest"] = res["render"] - res["bounds"] - res["march"] - res["shading"]
    res["write"] = res["write_exr"] + res["write_png"]
    res["frame"] = res["ocean"] + res["render"] + res["display"] + res["write"]
    steps = r.march_steps()
    res["march_steps_per_pixel"] = float(steps[..., 0].mean())
    res["refine_steps_per_pixel"] = float(steps[..., 1].mean())
    res["beam_steps_per_pixel"] = float(steps[..., 2].mean())
    total = float(steps[..., 0].sum() + steps[..., 1].sum()) * cfg.render.samples
    res["ns_per_step_per_core"] = (1e9 * res["march_thread_s"] / 1e3 / total
                                   if total else float("nan"))
    res["shading_ns_per_pixel_sample"] = 1e9 * res["shading_thread_s"] / 1e3 / (
        cfg.render.width * cfg.render.height * cfg.render.samples)
    return {"stages": res, "renderer": fr, "steps": steps}


def passes_cost(overrides: list[str], repeats: int) -> float:
    """Extra ms per frame of the light passes over the beauty alone (same frame)."""
    from oceanwarp.config import load
    from oceanwarp.pipeline.render import FrameRenderer

    renderers = {}
    for label, extra in (("beauty", []), ("passes", LIGHT_PASSES)):
        c = load(ROOT / "configs" / "default.yaml",
                 [*overrides, f"render.passes=[{', '.join(extra)}]"])
        renderers[label] = FrameRenderer(c, device="cpu")
        renderers[label].linear(0)
    ts = defaultdict(list)
    for i in range(max(repeats, 5)):  # round robin: load from other processes hits both
        for label, fr in renderers.items():
            t0 = time.perf_counter()
            fr.linear(i + 1)
            fr.passes(i + 1)
            ts[label].append(time.perf_counter() - t0)
    return 1e3 * (_median(ts["passes"]) - _median(ts["beauty"]))


def second_sample_saving(one: dict, four: dict, cfg1, cfg4) -> dict:
    """The part of the 4-spp frame spent where a second sample was not needed."""
    f1, f4 = one["renderer"], four["renderer"]
    frame = 1
    d1 = f1.display(f1.linear(frame))
    d4 = f4.display(f4.linear(frame))
    same = np.max(np.abs(d4 - d1), axis=-1) < SAME_SAMPLE
    st = four["stages"]
    steps = f4.renderer.march_steps()
    per_pixel_steps = (steps[..., 0] + steps[..., 1]).astype(np.float64)
    ns_step = st["ns_per_step_per_core"]
    ns_shade = st["shading_ns_per_pixel_sample"]
    cost = per_pixel_steps * ns_step + ns_shade  # ns per pixel sample, one core
    extra = cfg4.render.samples - 1
    wasted_core_ns = extra * float(cost[same].sum())
    frame_core_ns = st["render"] * 1e6 * st["threads"]
    return {"pixels_not_needing_a_second_sample": float(same.mean()),
            "fraction_of_4spp_render_spent_there": wasted_core_ns / frame_core_ns,
            "threshold": SAME_SAMPLE}


STAGES = ["ocean", "bounds", "march", "shading", "render_rest", "display",
          "write_exr", "write_png"]


def run(quick: bool = False) -> dict:
    from oceanwarp.config import load
    from oceanwarp.util.warp_runtime import init

    init()
    w, h = (640, 360) if quick else (1920, 1080)
    repeats = 3 if quick else 5
    results = {"width": w, "height": h, "repeats": repeats, "spp": {}}
    size = [f"render.width={w}", f"render.height={h}"]
    from oceanwarp.schema import Render

    if "adaptive" in Render.model_fields:  # the uniform frame: every pixel every sample
        size.append("render.adaptive=false")
    cfgs = {spp: load(ROOT / "configs" / "default.yaml", [*size, f"render.samples={spp}"])
            for spp in (1, 4)}
    with LaunchTimer() as timer, tempfile.TemporaryDirectory() as tmp:
        runs = {spp: stage_breakdown(cfgs[spp], repeats, timer, Path(tmp))
                for spp in (1, 4)}
    for spp, r in runs.items():
        results["spp"][str(spp)] = r["stages"]
    results["passes_extra_ms"] = passes_cost(size, repeats)
    results["second_sample"] = second_sample_saving(runs[1], runs[4], cfgs[1], cfgs[4])

    print(f"configs/default.yaml {w}x{h}, {runs[1]['stages']['threads']} threads, "
          f"median of {repeats} frames [ms] (march/shading: thread-seconds / threads)")
    print(f"{'stage':>12} " + " ".join(f"{f'{s} spp':>9}" for s in (1, 4)))
    for stage in STAGES + ["frame"]:
        print(f"{stage:>12} " + " ".join(
            f"{runs[s]['stages'][stage]:>9.1f}" for s in (1, 4)))
    print(f"{'passes':>12} {results['passes_extra_ms']:>9.1f}  (the 7 light passes, extra)")
    for s in (1, 4):
        st = runs[s]["stages"]
        print(f"{s} spp: march {st['march_steps_per_pixel']:.1f} + refine "
              f"{st['refine_steps_per_pixel']:.1f} steps/pixel (beam "
              f"{st['beam_steps_per_pixel']:.1f}), {st['ns_per_step_per_core']:.1f} ns/step "
              f"per core, shading {st['shading_ns_per_pixel_sample']:.0f} ns per pixel "
              "sample per core")
    ss = results["second_sample"]
    print(f"pixels whose 4-spp value is within 1/255 of the first sample: "
          f"{100 * ss['pixels_not_needing_a_second_sample']:.1f} %; their samples 2-4 are "
          f"{100 * ss['fraction_of_4spp_render_spent_there']:.1f} % of the 4-spp render")
    return results


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, '640x360, 3 frames', argv)


if __name__ == "__main__":
    sys.exit(main())
