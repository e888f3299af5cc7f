"""Benchmark of `export-usd`: time and bytes per frame, single file vs value clips, and
peak memory of long clip exports.

    python bench/bench_usd.py [--quick] [--json PATH]

configs/default.yaml (3 cascades of 256^2) on a 512 x 512 vertex grid, on the CPU:

1. Per frame, in this process: the ocean sampled on the grid alone (three ocean
   frames for positions, normals, foam and central-difference velocities; no USD),
   then whole exports of the same frames as one .usdc, as clips, and as .usda, and
   as a peer the same arrays written with numpy.savez (the raw-bytes floor of a
   frame). Time per frame is the export's wall time less its one-off setup (ocean
   spectrum, allocations; reported apart), divided by its frames, so it includes the
   sampling; bytes per frame is the output size (clips: every layer) over the frames.
2. Peak RSS (VmHWM) of a clips export of few and of many frames, each in a fresh
   subprocess, against a single-file export of the few: clips must stay flat in the
   number of frames (and under 1 GB), a single file grows with it.

`run(quick=False) -> dict` is what bench/run.py calls. Quick: 8 frames, and the
memory runs at 30 / 120 frames; full: 24 frames, memory at 60 / 240 frames.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import timing

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "default.yaml"
GRID = 512


def _cfg(frames: int):
    from oceanwarp import config

    return config.load(CONFIG, [f"animation.frames={frames}"])


def _size(paths) -> int:
    return sum(Path(p).stat().st_size for p in paths)


def per_frame(frames: int, grid: int = GRID) -> dict:
    from oceanwarp.io import usd
    from oceanwarp.pipeline import usd as pipeline_usd

    cfg = _cfg(frames)
    out = {"frames": frames, "grid": grid, "vertices": grid * grid}
    options = usd.ExportOptions.from_config(cfg, grid=grid)
    source = pipeline_usd.FrameSource(cfg, options)
    source.sample(0)  # compile and warm up
    t = time.perf_counter()
    samples = [source.sample(f) for f in range(frames)]
    out["sample_ms"] = (time.perf_counter() - t) * 1e3 / frames

    with tempfile.TemporaryDirectory(prefix="bench_usd.") as d:
        d = Path(d)
        t = time.perf_counter()
        for s in samples:
            np.savez(d / f"raw.{s.frame:04d}.npz", points=s.points, normals=s.normals,
                     velocities=s.velocities, foam=s.foam, extent=s.extent)
        out["numpy_savez"] = {"ms": (time.perf_counter() - t) * 1e3 / frames,
                              "bytes": _size(d.glob("raw.*.npz")) / frames}
        del samples
        for name, kw, ext in (("single_usdc", {}, ".usdc"), ("clips_usdc", {"clips": True},
                                                              ".usd")):
            opts = usd.ExportOptions.from_config(cfg, grid=grid, **kw)
            r = pipeline_usd.export_usd(cfg, d / f"{name}{ext}", range(frames), opts, verbosity=-1)
            out[name] = {"ms": (r.seconds - r.setup_seconds) * 1e3 / frames,
                         "setup_ms": r.setup_seconds * 1e3, "bytes": r.bytes / frames}
        few = min(frames, 2)
        opts = usd.ExportOptions.from_config(cfg, grid=grid)
        r = pipeline_usd.export_usd(cfg, d / "single.usda", range(few), opts, verbosity=-1)
        out["single_usda"] = {"ms": (r.seconds - r.setup_seconds) * 1e3 / few,
                              "setup_ms": r.setup_seconds * 1e3, "bytes": r.bytes / few,
                              "frames": few}
    return out


_CHILD = """
import sys, time
from pathlib import Path
from oceanwarp import config
from oceanwarp.io import usd
from oceanwarp.pipeline import usd as pipeline_usd
cfg = config.load(sys.argv[1], [f"animation.frames={sys.argv[3]}"])
opts = usd.ExportOptions.from_config(cfg, grid=int(sys.argv[4]), clips=sys.argv[5] == "1")
r = pipeline_usd.export_usd(cfg, sys.argv[2], range(int(sys.argv[3])), opts, verbosity=-1)
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM:")][0].split()[1]
print("RESULT", int(hwm) * 1024, r.seconds, r.bytes)
"""


def peak_rss(frames: int, grid: int, clips: bool) -> dict:
    """Peak resident memory [bytes] of one export in a fresh interpreter."""
    with tempfile.TemporaryDirectory(prefix="bench_usd_rss.") as d:
        out = Path(d) / ("ocean.usd" if clips else "ocean.usdc")
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        r = subprocess.run([sys.executable, "-c", _CHILD, str(CONFIG), str(out), str(frames),
                            str(grid), "1" if clips else "0"], capture_output=True,
                           text=True, env=env, check=True)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT")][-1].split()
    return {"frames": frames, "grid": grid, "clips": clips, "peak_rss_bytes": int(line[1]),
            "seconds": float(line[2]), "bytes": int(line[3])}


def run(quick: bool = False) -> dict:
    from oceanwarp.util import warp_runtime

    warp_runtime.init()
    frames = 8 if quick else 24
    few, many = (30, 120) if quick else (60, 240)
    mem_grid = 256 if quick else GRID
    res = {"per_frame": per_frame(frames)}
    pf = res["per_frame"]
    print(f"{GRID}x{GRID} vertices, {frames} frames (.usda: {pf['single_usda']['frames']}); "
          f"sampling alone {pf['sample_ms']:.0f} ms/frame")
    print(f"{'writer':<14}{'ms/frame':>10}{'write ms':>10}{'MB/frame':>10}")
    for name in ("numpy_savez", "single_usdc", "clips_usdc", "single_usda"):
        r = pf[name]
        write = r["ms"] - (0 if name == "numpy_savez" else pf["sample_ms"])
        print(f"{name:<14}{r['ms']:>10.0f}{write:>10.0f}{r['bytes'] / 1e6:>10.2f}")
    print("(ms/frame: export less setup; write ms: less the sampling, for savez the "
          "write alone)")
    mem = [peak_rss(few, mem_grid, True), peak_rss(many, mem_grid, True),
           peak_rss(few, mem_grid, False)]
    res["memory"] = mem
    print(f"peak RSS, {mem_grid}x{mem_grid} grid:")
    for m in mem:
        kind = "clips" if m["clips"] else "single"
        print(f"  {kind:<7}{m['frames']:>4} frames: {m['peak_rss_bytes'] / 2**20:7.0f} MiB "
              f"({m['seconds']:.1f} s, {m['bytes'] / 1e6:.0f} MB written)")
    growth = mem[1]["peak_rss_bytes"] / mem[0]["peak_rss_bytes"]
    res["clips_rss_growth"] = growth
    print(f"  clips {many}/{few} frames peak RSS ratio: {growth:.2f}")
    return res


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, 'fewer sizes and repeats', argv)


if __name__ == "__main__":
    sys.exit(main())
