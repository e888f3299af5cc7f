"""Frames/s of a sequence with 1 core vs all cores, and the scaling efficiency.

    python bench/bench_scaling.py [--json PATH]

Renders the same sequence of configs/default.yaml (48 frames at 1280x720, the issue's
measure; --quick: 8 frames at 640x360) three ways, each in a fresh `oceanwarp render`
process (so process start and kernel loading count, as for a user): 1 worker x 1
thread, 1 worker x all threads (the row bands of each frame), and all workers x 1
thread (frames across processes, the default for a sequence).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _render(frames: int, workers: int, threads: int, out: Path, size) -> float:
    cmd = [sys.executable, "-m", "oceanwarp", "render", str(ROOT / "configs" / "default.yaml"),
           "-o", str(out), "-q", "--workers", str(workers), "--threads", str(threads),
           "--set", f"render.width={size[0]}", "--set", f"render.height={size[1]}",
           "--set", f"animation.frames={frames}", "--set", "output.exr=false"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    return time.perf_counter() - t


def run(quick: bool = False) -> dict:
    cores = os.cpu_count() or 1
    frames = 8 if quick else 48
    size = (640, 360) if quick else (1280, 720)
    res = {"frames": frames, "cores": cores, "width": size[0], "height": size[1]}
    with tempfile.TemporaryDirectory() as tmp:
        for label, w, t in (("1 worker x 1 thread", 1, 1),
                            (f"1 worker x {cores} threads", 1, cores),
                            (f"{cores} workers x 1 thread", cores, 1)):
            _render(w, w, t, Path(tmp) / "warm", size)  # compile outside the timing
            s = _render(frames, w, t, Path(tmp) / label.replace(" ", "_"), size)
            res[label] = {"seconds": s, "fps": frames / s}
    base = res["1 worker x 1 thread"]["fps"]
    print(f"{frames} frames {size[0]}x{size[1]}, configs/default.yaml, {cores} cores")
    for k, v in res.items():
        if isinstance(v, dict):
            eff = v["fps"] / base / (1 if k.startswith("1 worker x 1") else cores)
            v["speedup"] = v["fps"] / base
            v["efficiency"] = eff
            print(f"  {k:24s} {v['fps']:6.2f} frames/s  speed-up {v['speedup']:.2f}  "
                  f"efficiency {eff:.2f}")
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    r = run(a.quick)
    if a.json:
        a.json.write_text(json.dumps(r, indent=2))
