"""The Blender peers, run in a subprocess of Blender's Python (bench/blender_peer.py).

Blender's Python module (PyPI bpy 4.2, Python 3.11 only) lives in its own venv,
.venv-blender, made by `bash tools/setup_blender_venv.sh` (`make blender-venv`; `make
bench` tries it, CI's .ci/run does it), or any Python that can import bpy named by
OCEANWARP_BLENDER_PYTHON. Without one the peers are skipped with one line saying so.
"""

from __future__ import annotations

import json
import os
import subprocess
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "bench" / "blender_peer.py"
HOW = ("Blender peers skipped: {why}; run `bash tools/setup_blender_venv.sh` (or `make "
       "blender-venv`: .venv-blender with bpy 4.2, Python 3.11) or set "
       "OCEANWARP_BLENDER_PYTHON to a Python that imports bpy")


@lru_cache(maxsize=1)
def blender_python() -> tuple[Path | None, str]:
    """(the interpreter with bpy, "") or (None, why not)."""
    env = os.environ.get("OCEANWARP_BLENDER_PYTHON")
    py = Path(env) if env else ROOT / ".venv-blender" / "bin" / "python"
    if not py.exists():
        return None, f"no {py}"
    r = subprocess.run([str(py), "-c", "import bpy; print(bpy.app.version_string)"],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["?"])[-1]
        return None, f"{py} cannot import bpy ({last})"
    return py, ""


def skipped_line() -> str | None:
    """The line to print when the peers cannot run, else None."""
    py, why = blender_python()
    return None if py is not None else HOW.format(why=why)


def run_peer(*args: str, timeout: float = 1800.0) -> dict | None:
    """The JSON report of `blender_peer.py ARGS` (None without Blender)."""
    py, _ = blender_python()
    if py is None:
        return None
    r = subprocess.run([str(py), str(SCRIPT), *args], capture_output=True, text=True,
                       timeout=timeout, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(f"blender_peer.py {' '.join(args)} failed: "
                           f"{r.stderr.strip()[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def blender_ocean(n: int, repeats: int) -> dict | None:
    """Blender's Ocean modifier (with mesh) at an N x N FFT grid [ms]."""
    return run_peer("ocean", "--n", str(n), "--repeats", str(repeats))


def cycles_frame(width: int, height: int, samples: int, repeats: int) -> dict | None:
    """A Cycles CPU frame of the comparable ocean [ms]."""
    return run_peer("cycles", "--width", str(width), "--height", str(height), "--samples",
                    str(samples), "--repeats", str(repeats))
