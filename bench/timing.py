"""The timing loop the benchmarks share: a warm-up call, then `repeats` timed calls."""

from __future__ import annotations

import statistics
import time


def timed(fn, repeats: int) -> dict:
    """Median, min and max wall time [ms] of `repeats` calls of `fn` after one warm-up."""
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": statistics.median(times), "min_ms": min(times), "max_ms": max(times),
            "repeats": repeats}


def standalone(run, doc: str, quick_help: str, argv=None, options=()) -> int:
    """``python bench/bench_X.py [--quick] [--json PATH] [options]``: the command line of
    one benchmark module run alone. ``run(quick=..., **options)`` makes its tables and
    returns its results; ``options`` are (flag, argparse kwargs) pairs of its own; the
    JSON is written whole (a temporary name, then renamed)."""
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=quick_help)
    for flag, kwargs in options:
        ap.add_argument(flag, **kwargs)
    ap.add_argument("--json", type=Path, help="write the results here")
    args = vars(ap.parse_args(argv))
    path, quick = args.pop("json"), args.pop("quick")
    results = run(quick=quick, **args)
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(results, indent=2, default=float))
        tmp.replace(path)
        print(f"wrote {path}")
    return 0
