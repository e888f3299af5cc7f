"""Benchmark of oceanwarp's 2D inverse FFT against numpy.fft and scipy.fft on the CPU.

    python bench/bench_fft.py [--quick] [--json PATH]

Times one 2D inverse FFT (batch 1, complex64) at N = 256, 512, 1024, 2048 for
oceanwarp (`InverseFFT2D.execute`, default threads, and threads=1), numpy.fft.ifft2 and
scipy.fft.ifft2 with workers=1 and workers=2, all in this process. The methods are timed
round-robin (one call each per round, after warm-up) so that load from other processes
hits them alike; the table gives the median, min and max ms per transform and the
ratios of oceanwarp's median to numpy's and to scipy's 2-worker median. Also batch=4 at
N = 512 against 8 numpy calls. oceanwarp's time is `execute()` alone (the ocean writes
its spectrum into the plan's planes with a kernel); numpy's and scipy's include their
output allocation. Each method's result is checked against numpy first.
`run(quick=False) -> dict` is what bench/run.py calls.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import timing

ROOT = Path(__file__).resolve().parent.parent
SIZES = [256, 512, 1024, 2048]
BATCH_N, BATCH = 512, 4


def _rounds(n: int, quick: bool) -> int:
    """Timed rounds per size (at least 7)."""
    if quick:
        return 7
    return {256: 41, 512: 25, 1024: 15}.get(n, 9)


def _time_round_robin(methods: dict, rounds: int, warmup: int = 2) -> dict:
    """ms per call of each zero-argument callable: median, min, max over `rounds` rounds."""
    for _ in range(warmup):
        for f in methods.values():
            f()
    samples = {name: [] for name in methods}
    for _ in range(rounds):
        for name, f in methods.items():
            t = time.perf_counter()
            f()
            samples[name].append((time.perf_counter() - t) * 1e3)
    return {name: {"median_ms": float(np.median(s)), "min_ms": float(np.min(s)),
                   "max_ms": float(np.max(s)), "runs": len(s)}
            for name, s in samples.items()}


def _spectrum(shape, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.empty(shape, np.complex64)
    x.real = rng.standard_normal(shape, dtype=np.float32)
    x.imag = rng.standard_normal(shape, dtype=np.float32)
    return x


def _check(name: str, got: np.ndarray, ref: np.ndarray, tol: float = 1e-5) -> None:
    err = float(np.abs(got - ref).max() / np.abs(ref).max())
    if not err < tol:
        raise RuntimeError(f"{name}: relative error {err:.2e} against numpy.fft.ifft2")


def _plan(n: int, batch: int, x: np.ndarray, threads: int | None):
    from oceanwarp.ocean.fft import InverseFFT2D

    plan = InverseFFT2D(n, batch=batch, threads=threads)
    plan.load(x)
    plan.execute()  # execute overwrites its input: check once, then time on whatever is left
    return plan


def _single_sizes(sizes, quick: bool) -> dict:
    import scipy.fft

    out = {}
    for n in sizes:
        x = _spectrum((n, n), seed=n)
        ref = np.fft.ifft2(x)
        default = _plan(n, 1, x, None)
        _check("oceanwarp", default.numpy()[0], ref)
        single = _plan(n, 1, x, 1)
        _check("oceanwarp threads=1", single.numpy()[0], ref)
        _check("scipy workers=2", scipy.fft.ifft2(x, workers=2), ref)
        methods = {
            "oceanwarp": default.execute,
            "oceanwarp_1_thread": single.execute,
            "numpy": lambda x=x: np.fft.ifft2(x),
            "scipy_1_worker": lambda x=x: scipy.fft.ifft2(x, workers=1),
            "scipy_2_workers": lambda x=x: scipy.fft.ifft2(x, workers=2),
        }
        row = _time_round_robin(methods, _rounds(n, quick))
        med = {k: v["median_ms"] for k, v in row.items()}
        row["oceanwarp_threads"] = default.threads
        row["ratio_oceanwarp_over_numpy"] = med["oceanwarp"] / med["numpy"]
        row["ratio_oceanwarp_over_scipy_2_workers"] = med["oceanwarp"] / med["scipy_2_workers"]
        out[str(n)] = row
    return out


def _batch(quick: bool) -> dict:
    n, batch = BATCH_N, BATCH
    x = _spectrum((batch, n, n), seed=11)
    ref = np.fft.ifft2(x)
    plan = _plan(n, batch, x, None)
    _check("oceanwarp batch", plan.numpy(), ref)
    x0 = x[0]

    def numpy_8_calls():
        for _ in range(2 * batch):
            np.fft.ifft2(x0)

    row = _time_round_robin({"oceanwarp_batch4": plan.execute, "numpy_8_calls": numpy_8_calls},
                            7 if quick else 15)
    row["oceanwarp_threads"] = plan.threads
    row["ratio_oceanwarp_over_numpy_8_calls"] = (
        row["oceanwarp_batch4"]["median_ms"] / row["numpy_8_calls"]["median_ms"])
    return {"n": n, "batch": batch, **row}


def _print_table(result: dict) -> None:
    cols = ["oceanwarp", "oceanwarp_1_thread", "numpy", "scipy_1_worker", "scipy_2_workers"]
    heads = ["oceanwarp", "ow 1 thread", "numpy", "scipy w=1", "scipy w=2"]
    print("ms per 2D inverse FFT, complex64, batch 1: median [min-max]")
    print(f"{'N':>5} {'thr':>3} " + " ".join(f"{h:>23}" for h in heads)
          + f" {'ow/numpy':>9} {'ow/scipy2':>9}")
    for n, row in result["single"].items():
        cells = [f"{row[c]['median_ms']:.2f} [{row[c]['min_ms']:.2f}-{row[c]['max_ms']:.2f}]"
                 for c in cols]
        print(f"{n:>5} {row['oceanwarp_threads']:>3} " + " ".join(f"{c:>23}" for c in cells)
              + f" {row['ratio_oceanwarp_over_numpy']:9.2f}"
              f" {row['ratio_oceanwarp_over_scipy_2_workers']:9.2f}")
    b = result["batch"]
    ow, npy = b["oceanwarp_batch4"], b["numpy_8_calls"]
    print(f"\nbatch {b['batch']} at N = {b['n']} ({b['oceanwarp_threads']} threads): "
          f"oceanwarp {ow['median_ms']:.2f} ms [{ow['min_ms']:.2f}-{ow['max_ms']:.2f}]"
          f" vs 8 numpy calls {npy['median_ms']:.2f} ms [{npy['min_ms']:.2f}-{npy['max_ms']:.2f}]"
          f"  ratio {b['ratio_oceanwarp_over_numpy_8_calls']:.2f}")


def run(quick: bool = False) -> dict:
    """Time every method; print the table; return the numbers as a dict."""
    os.environ.setdefault("OCEANWARP_KERNEL_CACHE", str(ROOT / ".cache" / "warp"))
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from oceanwarp.util import warp_runtime

    warp_runtime.init()
    t = time.perf_counter()
    result = {
        "quick": quick,
        "cpus": os.cpu_count(),
        "single": _single_sizes(SIZES, quick),
        "batch": _batch(quick),
    }
    result["wall_s"] = time.perf_counter() - t
    _print_table(result)
    return result


def main(argv=None) -> int:
    return timing.standalone(run, __doc__, '7 rounds per size', argv)


if __name__ == "__main__":
    sys.exit(main())
