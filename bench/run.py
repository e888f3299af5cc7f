"""`make bench`: every benchmark in one run, each timing with a peer measured alongside.

Each `bench/bench_*.py` module exposes `run(quick: bool) -> dict` and prints its own
table; this runner collects them into one JSON file (machine facts included) so the
README can quote one run. Usage: python bench/run.py [--quick] [--only fft,render] [--json PATH]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SUITES = ["fft", "ocean", "render", "adaptive", "stages", "display", "sequence", "scaling",
          "usd", "regress"]


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    ap.add_argument("--only", help="comma-separated subset of: " + ", ".join(SUITES))
    ap.add_argument("--json", type=Path, help="write all results here")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    sys.path.insert(0, str(HERE.parent))
    chosen = args.only.split(",") if args.only else SUITES
    results = {"machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    for name in chosen:
        try:
            mod = importlib.import_module(f"bench_{name}")
        except ModuleNotFoundError:
            print(f"== {name}: no bench/bench_{name}.py yet, skipped")
            continue
        print(f"\n== {name}")
        t = time.perf_counter()
        results[name] = mod.run(quick=args.quick)
        print(f"({name}: {time.perf_counter() - t:.1f} s)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=2, default=float))
        tmp.replace(args.json)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
