"""Benchmark of one ocean frame (`OceanSimulation.frame`) against numpy.fft.ifft2.

    python bench/bench_ocean.py [--quick] [--json PATH]

Times a full frame of ocean fields at N = 256 and 512 with 1 and 3 cascades, without
the foam history (`frame(t, history=False)`: spectrum evolution, the packed inverse
FFTs, assembly of the vec8 fields and the current-Jacobian foam) and with it (the
config's default 4 past times over 3 s), default threads (all cores). In the same run,
round-robin with the frames so that load from other processes hits them alike, it times
numpy.fft.ifft2 of a complex64 N x N array and reports each frame's cost in numpy ifft2
calls of that N (the target: a 1-cascade frame without history within 8 calls). Each
timing is the median, min and max of >= 5 runs, at a different t each run. The peer at
N = 256 and 1024: Blender's Ocean modifier evaluated with its mesh at the same N, in a
subprocess of Blender's Python (bench/blender_peer.py), against the 1-cascade frame
without history (displacement, normals, no foam, as the modifier computes), printed as
the ratio oceanwarp / Blender; skipped with a line saying how to get it without bpy.
`run(quick=False) -> dict` is what bench/run.py calls.
"""

import os
import sys
import time
from pathlib import Path

import numpy as np
import timing

sys.path.insert(0, str(Path(__file__).resolve().parent))
import peers  # noqa: E402  (bench/peers.py, beside this file)

ROOT = Path(__file__).resolve().parent.parent
SIZES = [256, 512, 1024]
BLENDER_SIZES = [256, 1024]
"""N of the rows with Blender's Ocean modifier beside them (its grid is resolution^2)."""
CASCADES = [1, 3]


def _stats(samples: list[float]) -> dict:
    return {"median_ms": float(np.median(samples)), "min_ms": float(np.min(samples)),
            "max_ms": float(np.max(samples)), "runs": len(samples)}


def _time_round_robin(methods: dict, rounds: int, warmup: int = 2) -> dict:
    """ms per call of each callable f(i) (i = the run index): median, min, max."""
    for i in range(warmup):
        for f in methods.values():
            f(i)
    samples = {name: [] for name in methods}
    for i in range(rounds):
        for name, f in methods.items():
            t = time.perf_counter()
            f(warmup + i)
            samples[name].append((time.perf_counter() - t) * 1e3)
    return {name: _stats(s) for name, s in samples.items()}


def run(quick: bool = False) -> dict:
    sys.path.insert(0, str(ROOT))
    from oceanwarp import config
    from oceanwarp.ocean.simulate import OceanSimulation
    from oceanwarp.util import warp_runtime

    warp_runtime.init()
    rounds = 5 if quick else 11
    results = {"threads": os.cpu_count(), "rounds": rounds, "sizes": {}}
    print(f"ms per frame, median [min, max] of {rounds} runs; threads = {os.cpu_count()}")
    print(f"{'N':>5} {'casc':>4} {'history':>7} {'frame ms':>22} {'numpy ifft2 ms':>22} "
          f"{'= ifft2 calls':>13}")
    for n in SIZES:
        rng = np.random.default_rng(n)
        x = (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n))).astype(
            np.complex64)
        methods = {"numpy_ifft2": lambda i, x=x: np.fft.ifft2(x)}
        for c in CASCADES:
            cfg = config.from_dict({"seed": 1, "ocean": {"resolution": n, "cascades": c}})
            sim = OceanSimulation(cfg)
            methods[f"c{c}_fields"] = lambda i, s=sim: s.frame(0.37 * i, history=False)
            methods[f"c{c}_history"] = lambda i, s=sim: s.frame(0.37 * i, history=True)
        timing = _time_round_robin(methods, rounds)
        ref = timing["numpy_ifft2"]["median_ms"]
        entry = {"numpy_ifft2": timing["numpy_ifft2"]}
        for c in CASCADES:
            for hist in ("fields", "history"):
                t = timing[f"c{c}_{hist}"]
                t["numpy_ifft2_calls"] = t["median_ms"] / ref
                entry[f"cascades{c}_{'with' if hist == 'history' else 'no'}_history"] = t
                r = timing["numpy_ifft2"]
                print(f"{n:>5} {c:>4} {'yes' if hist == 'history' else 'no':>7} "
                      f"{t['median_ms']:>8.2f} [{t['min_ms']:6.2f}, {t['max_ms']:6.2f}] "
                      f"{r['median_ms']:>8.2f} [{r['min_ms']:6.2f}, {r['max_ms']:6.2f}] "
                      f"{t['numpy_ifft2_calls']:>13.2f}")
        results["sizes"][str(n)] = entry
    skip = peers.skipped_line()
    if skip:
        print(skip)
        return results
    print("Blender's Ocean modifier (with mesh) vs oceanwarp's 1-cascade fields, no history")
    results["blender"] = {}
    for n in BLENDER_SIZES:
        b = peers.blender_ocean(n, rounds)
        ours = results["sizes"][str(n)]["cascades1_no_history"]["median_ms"]
        b["ratio"] = ours / b["median_ms"]
        results["blender"][str(n)] = b
        print(f"  N={n:>5}: oceanwarp {ours:8.2f} ms, Blender {b['median_ms']:8.1f} ms "
              f"[{b['min_ms']:.1f}, {b['max_ms']:.1f}] ({b['grid_side'] - 1}^2 grid): "
              f"ratio {b['ratio']:.3f}")
    return results


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, 'fewer runs', argv)


if __name__ == "__main__":
    sys.exit(main())
