"""A sequence in a fresh process, as a user runs it: frames/s of `oceanwarp render`.

    python bench/bench_sequence.py [--quick] [--rounds R] [--json PATH]

The issue's measure (#17): 48 frames of configs/default.yaml at 1280x720 (--quick: 8
frames at 640x360), each run a fresh `oceanwarp render` process, so process start,
imports, the sky and LUT tables and kernel loading count. Variants, round robin so
that load from other processes hits them alike (one warm-up run of each first, which
fills the kernel cache outside the timing):

- default: the plan `oceanwarp render` picks by itself;
- 1 process x N threads, writer thread: frames in turn in this process, each frame's
  rows on every core, frame i written while frame i + 1 renders (`--workers 1`);
- N processes x 1 thread: frames in parallel in spawned worker processes
  (`--workers N --threads 1`), each process with its own start-up;
- and the start-up alone: one frame with the tables kept between processes
  (`util.table_cache`) against one with none kept.

Besides wall time it reports the CPU seconds of the process and its children (user +
system) per frame, less sensitive to other load than wall time, and the load average
before and after, so a number measured on a busy machine says so. Target: 4 frames/s
or more for the 48 frames at 1280x720 on 2 cores (2.57 before this work).
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import timing

ROOT = Path(__file__).resolve().parent.parent
TARGET_FPS = 4.0
"""Frames/s the issue asks for: 48 frames at 1280x720 in a fresh process on 2 cores."""


def _render(frames: int, size, out: Path, extra: list[str]) -> dict:
    cmd = [sys.executable, "-m", "oceanwarp", "render", str(ROOT / "configs" / "default.yaml"),
           "-o", str(out), "-q", "--set", f"render.width={size[0]}",
           "--set", f"render.height={size[1]}", "--set", f"animation.frames={frames}", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"seconds": wall, "fps": frames / wall, "cpu_s": cpu, "cpu_s_per_frame": cpu / frames,
            "load_before": load, "load_after": os.getloadavg()[0]}


def variants(cores: int) -> dict[str, list[str]]:
    return {"default": [],
            f"1 process x {cores} threads, writer thread": ["--workers", "1"],
            f"{cores} processes x 1 thread": ["--workers", str(cores), "--threads", "1"]}


def run(quick: bool = False, rounds: int | None = None) -> dict:
    cores = os.cpu_count() or 1
    frames = 8 if quick else 48
    size = (640, 360) if quick else (1280, 720)
    rounds = rounds or (1 if quick else 2)
    res = {"frames": frames, "cores": cores, "width": size[0], "height": size[1],
           "rounds": rounds, "target_fps": TARGET_FPS, "variants": {}}
    runs: dict[str, list[dict]] = {k: [] for k in variants(cores)}
    with tempfile.TemporaryDirectory() as tmp:
        for extra in variants(cores).values():  # warm the kernel cache
            _render(2, size, Path(tmp) / "warm", extra)
        for r in range(rounds):
            for label, extra in variants(cores).items():
                runs[label].append(_render(frames, size, Path(tmp) / f"r{r}", extra))
    print(f"{frames} frames {size[0]}x{size[1]} of configs/default.yaml, fresh process each, "
          f"{cores} cores, best of {rounds} round(s)")
    for label, rs in runs.items():
        best = max(rs, key=lambda x: x["fps"])
        entry = {**best, "all_fps": [x["fps"] for x in rs],
                 "median_cpu_s_per_frame": statistics.median(x["cpu_s_per_frame"] for x in rs)}
        res["variants"][label] = entry
        print(f"  {label:36s} {best['fps']:5.2f} frames/s ({best['seconds']:5.1f} s), "
              f"CPU {entry['median_cpu_s_per_frame']:.2f} s/frame, load average "
              f"{best['load_before']:.1f} -> {best['load_after']:.1f}")
    d = res["variants"]["default"]["fps"]
    print(f"  target {TARGET_FPS} frames/s: {'met' if d >= TARGET_FPS else 'not met'} "
          f"by the default ({d:.2f})" + ("" if frames == 48 else " (quick: not the measure)"))
    res["startup"] = startup(size, 2 if quick else 3)
    return res


def startup(size, rounds: int) -> dict:
    """One frame in a fresh process with the tables kept between processes
    (`util.table_cache`) against the same with none kept (the tables folder deleted
    before each such run, which then writes them all again), round robin."""
    import shutil

    from oceanwarp.util import table_cache, warp_runtime

    folder = Path(warp_runtime.init().config.kernel_cache_dir) / table_cache.FOLDER
    times = {"kept": [], "none kept": []}
    with tempfile.TemporaryDirectory() as tmp:
        _render(1, size, Path(tmp) / "warm", [])
        for r in range(rounds):
            for label in times:
                if label == "none kept":
                    shutil.rmtree(folder, ignore_errors=True)
                times[label].append(_render(1, size, Path(tmp) / f"s{r}", [])["seconds"])
    kept, cold = min(times["kept"]), min(times["none kept"])
    print(f"  start-up, 1 frame {size[0]}x{size[1]} in a fresh process: {kept:.2f} s with the "
          f"tables kept, {cold:.2f} s with none kept (ratio {kept / cold:.2f}, best of {rounds})")
    return {"kept_s": kept, "none_kept_s": cold, "ratio": kept / cold, "all": times}


def main(argv=None) -> int:
    rounds = ("--rounds", {"type": int, "help": "round-robin rounds (default 2, quick 1)"})
    return timing.standalone(run, __doc__, "8 frames at 640x360, 1 round", argv, [rounds])


if __name__ == "__main__":
    sys.exit(main())
