"""Robustness: interruption, disk full, extreme but legal parameters, long runs.

These run the real command line in subprocesses where signals or resource limits
are involved, so what is tested is what a user's batch job sees.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from oceanwarp import cli, config
from oceanwarp.io import images

from .conftest import ROOT

TINY = """
seed: 5
ocean: {{resolution: 32, patch_size: 120.0, cascades: 2}}
camera: {{position: [0, 5, 0], look_at: [0, 2, -60], fov: 50}}
render: {{width: {w}, height: {h}, samples: 1}}
animation: {{fps: 24, frames: {frames}}}
output: {{dir: {out}, name: shot}}
"""


def tiny_config(tmp_path: Path, frames: int = 3, w: int = 48, h: int = 27, **kw) -> Path:
    out = tmp_path / "out"
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY.format(frames=frames, w=w, h=h, out=out))
    return p


def _sigint_as_at_a_terminal():
    # A shell script starts a background command (`.ci/run > log &`) with SIGINT ignored,
    # and children inherit that; oceanwarp, like any program, keeps an ignored SIGINT
    # (`interrupts.install`). The Ctrl-C tests stand for a user at a terminal, where
    # SIGINT is at its default: the child starts that way whatever launched pytest.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def sigint_handled():
    """SIGINT at Python's default handler for an in-process test (pytest started in the
    background has it ignored; see `_sigint_as_at_a_terminal`)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def oceanwarp(*args, **kw):
    env = dict(os.environ)
    env.setdefault("OCEANWARP_KERNEL_CACHE", str(ROOT / ".cache" / "warp"))
    kw.setdefault("preexec_fn", _sigint_as_at_a_terminal)
    return subprocess.Popen([sys.executable, "-m", "oceanwarp", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def temp_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".tmp" in p.name]


def wait_for_frames(folder: Path, n: int, proc, timeout: float = 120.0) -> None:
    t = time.time()
    while time.time() - t < timeout:
        if len(list(folder.glob("shot.*.png"))) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"exited early: {proc.returncode} {proc.stderr.read()}")
        time.sleep(0.05)
    raise AssertionError("no frames appeared")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_cleanly(tmp_path, sig, code):
    cfg = tiny_config(tmp_path, frames=400)
    out = tmp_path / "out"
    proc = oceanwarp("render", str(cfg), "--workers", "1", "-q")
    wait_for_frames(out, 2, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert not temp_files(out)
    finished = sorted(out.glob("shot.*.png"))
    assert 2 <= len(finished) < 400
    for p in [*finished, *sorted(out.glob("shot.*.exr"))]:
        assert images.image_is_complete(p), p


def test_sigint_during_bake_keeps_finished_maps_whole(tmp_path):
    cfg = tiny_config(tmp_path, frames=400)
    out = tmp_path / "bake"
    proc = oceanwarp("bake", str(cfg), "-o", str(out), "-q")
    t = time.time()
    while len(list(out.glob("foam.*.exr"))) < 2 and time.time() - t < 120:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert not temp_files(out)
    maps = sorted(out.glob("*.exr"))
    assert maps
    for p in maps:
        assert images.image_is_complete(p), p


@pytest.mark.parametrize("clips", [False, True], ids=["single", "clips"])
def test_sigint_during_usd_export_leaves_nothing_that_looks_complete(tmp_path, clips):
    cfg = tiny_config(tmp_path, frames=400)
    target = tmp_path / "ocean.usdc" if not clips else tmp_path / "ocean.usd"
    args = ["export-usd", str(cfg), "-o", str(target), "--grid", "64", "-q"]
    proc = oceanwarp(*args, *(["--clips"] if clips else []))
    time.sleep(0.5)
    t = time.time()
    while time.time() - t < 120:  # wait until frames are being written
        assert proc.poll() is None, proc.stderr.read()
        if any(tmp_path.rglob("*.usdc")) or time.time() - t > 15:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert not target.exists()


def test_kill_9_then_resume_matches_uninterrupted_run(tmp_path):
    cfg = tiny_config(tmp_path, frames=12)
    out = tmp_path / "out"
    proc = oceanwarp("render", str(cfg), "--workers", "1", "-q")
    wait_for_frames(out, 3, proc)
    proc.kill()
    proc.wait()
    assert len(list(out.glob("shot.*.png"))) < 12
    resumed = oceanwarp("render", str(cfg), "--resume", "-q")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    ref = tmp_path / "ref"
    clean = oceanwarp("render", str(cfg), "-o", str(ref), "-q")
    _, err = clean.communicate(timeout=300)
    assert clean.returncode == 0, err
    assert not temp_files(out)
    for f in range(12):
        a = images.read_png_codes(out / f"shot.{f:04d}.png")
        b = images.read_png_codes(ref / f"shot.{f:04d}.png")
        np.testing.assert_array_equal(a, b)
        ea, _ = images.read_image(out / f"shot.{f:04d}.exr")
        eb, _ = images.read_image(ref / f"shot.{f:04d}.exr")
        np.testing.assert_array_equal(ea, eb)


def _limit_file_size():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


def test_disk_full_names_the_path_and_leaves_nothing_truncated(tmp_path):
    """A file-size limit makes every large write fail like a full disk does."""
    cfg = tiny_config(tmp_path, frames=2, w=160, h=90)
    out = tmp_path / "out"
    proc = oceanwarp("render", str(cfg), "--workers", "1", "-q", preexec_fn=_limit_file_size)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1
    assert "Traceback" not in err
    # one line: the final path and the system's reason (no "libpng error" beside it)
    [line] = err.strip().splitlines()
    assert str(out) in line and "file too large" in line
    assert not temp_files(out)
    for p in out.glob("shot.*"):
        assert images.image_is_complete(p)


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    cfg = tiny_config(tmp_path, frames=1)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = cli.main(["render", str(cfg), "-o", str(blocker / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    assert code != 0
    assert str(blocker) in err
    assert "Traceback" not in err


EXTREMES = {
    "wind_0": ["ocean.spectrum.wind_speed=0"],
    "wind_60": ["ocean.spectrum.wind_speed=60"],
    "fetch_1km": ["ocean.spectrum.fetch=1"],
    "fetch_10000km": ["ocean.spectrum.fetch=10000"],
    "depth_0.1": ["ocean.depth=0.1", "ocean.spectrum.type=tma"],
    "choppiness_0": ["ocean.choppiness=0"],
    "choppiness_5": ["ocean.choppiness=5", "ocean.spectrum.wind_speed=25"],
    "patch_1m": ["ocean.patch_size=1"],
    "patch_100km": ["ocean.patch_size=100000"],
    "resolution_16": ["ocean.resolution=16"],
    "sun_below_horizon": ["sun.elevation=-8"],
    "sun_zenith": ["sun.elevation=90"],
    "camera_under_water": ["camera.position=[0, -3, 0]", "camera.look_at=[0, -3, -50]"],
    "camera_straight_up": ["camera.look_at=[0, 100, 0]"],
    "camera_straight_down": ["camera.look_at=[0, -100, 0]"],
    "fov_1": ["camera.fov=1"],
    "fov_170": ["camera.fov=170"],
    "image_1x1": ["render.width=1", "render.height=1"],
    "image_8192x32": ["render.width=8192", "render.height=32"],
    "swell_only": ["ocean.spectrum.wind_speed=0", "ocean.spectrum.swell.enabled=true"],
    "noise_model": ["ocean.model=noise"],
}


@pytest.mark.parametrize("name", sorted(EXTREMES))
def test_extreme_legal_parameters_render_finite(tmp_path, name):
    from oceanwarp.pipeline.render import FrameRenderer

    cfg_path = tiny_config(tmp_path, frames=1, w=32, h=18)
    try:
        cfg = config.load(cfg_path, EXTREMES[name])
    except config.ConfigError as e:  # rejected at validation is acceptable, with a reason
        assert all(i.message for i in e.issues)
        return
    fr = FrameRenderer(cfg, device="cpu")
    linear = fr.linear(0)
    assert linear.shape == (cfg.render.height, cfg.render.width, 3)
    assert np.isfinite(linear).all(), name
    assert (linear >= 0).all(), name
    display = fr.display(linear)
    assert np.isfinite(display).all() and display.min() >= 0 and display.max() <= 1


@pytest.mark.slow
@pytest.mark.parametrize("n", [2048])
def test_largest_resolution_renders_finite(tmp_path, n):
    from oceanwarp.pipeline.render import FrameRenderer

    cfg = config.load(tiny_config(tmp_path, frames=1, w=32, h=18),
                      [f"ocean.resolution={n}", "ocean.cascades=1"])
    assert np.isfinite(FrameRenderer(cfg).linear(0)).all()


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def _kernel_cache_files() -> int:
    from oceanwarp.util import warp_runtime

    wp = warp_runtime.init()
    return sum(1 for _ in Path(wp.config.kernel_cache_dir).rglob("*"))


@pytest.mark.parametrize("frames", [pytest.param(200, id="200"),
                                    pytest.param(1000, id="1000", marks=pytest.mark.slow)])
def test_long_run_memory_and_kernel_cache_stay_flat(tmp_path, frames):
    from oceanwarp.pipeline.render import FrameRenderer

    cfg = config.load(tiny_config(tmp_path, frames=frames, w=16, h=9),
                      ["ocean.resolution=16", "ocean.cascades=1"])
    fr = FrameRenderer(cfg)
    for f in range(20):  # warm up: compile, allocate, fill caches
        fr.display(fr.linear(f))
    rss0, cache0 = _rss_mb(), _kernel_cache_files()
    for f in range(20, frames):
        fr.display(fr.linear(f))
    grown = _rss_mb() - rss0
    assert grown < 20.0, f"RSS grew {grown:.1f} MB over {frames} frames"
    assert _kernel_cache_files() == cache0


def test_a_ctrl_c_that_lands_in_a_finalizer_is_not_lost(sigint_handled):
    """A KeyboardInterrupt raised inside ``__del__`` is only printed by Python ("Exception
    ignored"); the CLI's hook sends the signal again so the main thread still stops."""
    from oceanwarp.util import interrupts

    class Freed:
        def __del__(self):
            raise KeyboardInterrupt

    previous = interrupts.redeliver_swallowed_interrupts()
    try:
        with pytest.raises(KeyboardInterrupt):
            Freed()  # freed at once: its interrupt is swallowed, then sent again
            for _ in range(200):
                time.sleep(0.005)
    finally:
        sys.unraisablehook = previous


def _swallowed_sigint():
    """A Ctrl-C whose KeyboardInterrupt a library catches and goes on (as some cleanup
    code does): the handler has run, the exception is gone."""
    try:
        signal.raise_signal(signal.SIGINT)
        time.sleep(0.2)
    except KeyboardInterrupt:
        pass


def test_a_swallowed_ctrl_c_is_noted_and_raised_at_the_next_check(sigint_handled):
    from oceanwarp.util import interrupts

    restore = interrupts.install()
    try:
        interrupts.check()  # nothing noted yet
        _swallowed_sigint()
        assert interrupts.received() == signal.SIGINT
        with pytest.raises(KeyboardInterrupt) as e:
            interrupts.check()
        assert not isinstance(e.value, interrupts.Terminated)
    finally:
        restore()
    # what was there before is back, and nothing stays noted
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert interrupts.received() is None
    interrupts.check()


def test_an_ignored_sigint_stays_ignored():
    # A process started with SIGINT ignored (nohup ... &) keeps ignoring it.
    from oceanwarp.util import interrupts

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        restore = interrupts.install()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        restore()
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_scheduler_run_stops_after_the_item_that_swallowed_a_ctrl_c(sigint_handled):
    from oceanwarp import scheduler
    from oceanwarp.util import interrupts

    ran = []

    def task(item):
        ran.append(item)
        if item == 1:
            _swallowed_sigint()
        return item

    restore = interrupts.install()
    try:
        with pytest.raises(KeyboardInterrupt):
            list(scheduler.run(task, range(5), scheduler.Plan()))
    finally:
        restore()
    assert ran == [0, 1]


def test_a_command_that_swallowed_a_ctrl_c_exits_130(monkeypatch, capsys, sigint_handled):
    # The whole command ran to its end, but the user pressed Ctrl-C: exit 130, one line.
    from oceanwarp import cli
    from oceanwarp.commands import validate

    def run(args, console):
        _swallowed_sigint()
        return 0

    monkeypatch.setattr(validate, "run", run)
    assert cli.main(["validate", str(ROOT / "configs" / "default.yaml")]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_sigint_during_regress_stops_cleanly_and_spares_goldens(tmp_path):
    """Ctrl-C once the first frame is written: exit 130, whole files, goldens untouched.

    This test once failed in about one clean-clone CI run in four, the interrupt lost and
    the suite run on to exit 0: those were the runs started in the background from a
    shell (SIGINT ignored, inherited by pytest and its children; reproduced 3 of 3 that
    way, never otherwise). The child now starts with SIGINT at its default
    (`_sigint_as_at_a_terminal`)."""
    import hashlib

    def digest(folder: Path) -> str:
        h = hashlib.sha256()
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                h.update(p.name.encode() + p.read_bytes())
        return h.hexdigest()

    before = digest(ROOT / "golden")
    out = tmp_path / "regress"
    proc = oceanwarp("regress", "--out", str(out), "-q")
    t = time.time()
    while not list(out.rglob("*.new.png")) and time.time() - t < 120:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert digest(ROOT / "golden") == before
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert not temp_files(out)
    for p in out.rglob("*.png"):
        assert images.image_is_complete(p), p
