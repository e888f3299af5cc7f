"""The CUDA path: frame time on a GPU, and agreement of CUDA and CPU images.

    python bench/bench_gpu.py [--device cuda:0] [--quick] [--no-reference] [--json PATH]

Times, on the device, a 1920x1080 frame of configs/default.yaml including the ocean
at N = 512 (3 cascades, foam history) with full shading at 1 and 4 samples per pixel
(median of several frames after warm-up, data staying on the device until the
frame is copied back), 3840x2160 at 4 samples (4 spp adaptive, the default, and
uniform), the reference integrator
(render/reference.py) converging a 1080p frame at 256 samples, and renders one 320x180
frame on both the device and the CPU to report their SSIM. Needs only warp, numpy,
pydantic, PyYAML, colour-science and scikit-image: no OpenImageIO or USD.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _time_frames(fr, frames, sync):
    times = []
    for f in frames:
        t = time.perf_counter()
        fr.linear(f)  # includes the copy of the finished image to the host
        sync()
        times.append((time.perf_counter() - t) * 1000.0)
    return times


def _reference(config, FrameRenderer, base, device, sync) -> float:
    """Seconds for one converged 1080p frame of the reference integrator (256 spp)."""
    cfg = config.load(base, ["render.width=1920", "render.height=1080",
                             "render.integrator=reference", "render.reference_samples=256",
                             "ocean.resolution=512"])
    fr = FrameRenderer(cfg, device=device)
    cfg_small = config.load(base, ["render.width=64", "render.height=36",
                                   "render.integrator=reference", "ocean.resolution=512"])
    FrameRenderer(cfg_small, device=device).linear(0)  # compile the module first
    sync()
    t = time.perf_counter()
    fr.linear(1)
    sync()
    s = time.perf_counter() - t
    print(f"{device} reference integrator 1920x1080 at 256 spp: {s:.2f} s")
    return s


def run(quick: bool = False, device: str = "cuda:0", reference: bool = True) -> dict:
    from oceanwarp import config
    from oceanwarp.pipeline.render import FrameRenderer
    from oceanwarp.util import warp_runtime

    wp = warp_runtime.init()
    if not any(d.alias == device or (device == "cuda" and d.is_cuda) for d in wp.get_devices()):
        print(f"no {device} here; skipped")
        return {"skipped": f"no {device}"}
    base = ROOT / "configs" / "default.yaml"
    out = {"device": wp.get_device(device).name}
    n = 5 if quick else 20
    # (width, height, spp, adaptive): the default (adaptive at 4 spp) and uniform 4 spp,
    # whose ratio says what adaptive sampling gains on this device.
    sizes = [(1920, 1080, 1, True), (1920, 1080, 4, True), (1920, 1080, 4, False),
             (3840, 2160, 4, True), (3840, 2160, 4, False)]
    for w, h, spp, adaptive in sizes:
        cfg = config.load(base, [f"render.width={w}", f"render.height={h}",
                                 f"render.samples={spp}", "ocean.resolution=512",
                                 f"render.adaptive={str(adaptive).lower()}"])
        fr = FrameRenderer(cfg, device=device)
        fr.linear(0)  # compile and warm up
        sync = lambda: wp.synchronize_device(device)  # noqa: E731
        resident = []
        for f in range(1, n + 1):  # ocean + render, image left on the device
            sync()
            t0 = time.perf_counter()
            tt = cfg.frame_time(f)
            fr.renderer.render_device(fr.ocean.frame(tt), tt)
            sync()
            resident.append((time.perf_counter() - t0) * 1000.0)
        times = _time_frames(fr, range(1, n + 1), sync)  # plus the copy to the host
        for label, ts in (("on device", resident), ("with copy to host", times)):
            med = statistics.median(ts)
            mode = "" if adaptive or spp == 1 else "_uniform"
            key = f"{h}p_{spp}spp{mode}_ms" + ("" if label == "on device" else "_to_host")
            out[key] = {"median": med, "min": min(ts), "max": max(ts), "fps": 1000.0 / med}
            kind = "" if spp == 1 else (" adaptive" if adaptive else " uniform")
            print(f"{device} {w}x{h} {spp} spp{kind}, ocean N=512, {label}: median {med:.2f} ms "
                  f"(min {min(ts):.2f}, max {max(ts):.2f}) = {1000 / med:.0f} frames/s")
    if reference and not quick:
        out["reference_1080p_256spp_s"] = _reference(config, FrameRenderer, base, device, sync)
    from skimage.metrics import structural_similarity

    cfg = config.load(base, ["render.width=320", "render.height=180"])
    imgs = {}
    for dev in (device, "cpu"):
        fr = FrameRenderer(cfg, device=dev)
        imgs[dev] = fr.display(fr.linear(3))
    s = float(structural_similarity(imgs["cpu"], imgs[device], data_range=1.0, channel_axis=-1,
                                    gaussian_weights=True, sigma=1.5,
                                    use_sample_covariance=False))
    out["ssim_cuda_vs_cpu"] = s
    print(f"SSIM {device} vs cpu at 320x180: {s:.5f}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-reference", action="store_true",
                    help="skip the reference integrator's 256-path frame (about a minute)")
    a = ap.parse_args()
    res = run(a.quick, a.device, reference=not a.no_reference)
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
