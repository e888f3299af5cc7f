"""CLI conventions: instant help, version, exit codes, info."""

from __future__ import annotations

import re
import subprocess
import sys
import time

from oceanwarp import __version__, cli
from oceanwarp.util.frames import FrameRange, FrameRangeError, frame_name

from .conftest import ROOT


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "oceanwarp", *args], capture_output=True,
                          text=True, cwd=ROOT, **kw)


def test_help_is_instant_and_imports_nothing_heavy():
    code = ("import sys, time; t = time.perf_counter(); from oceanwarp import cli; "
            "p = cli.build_parser(); p.format_help(); "
            "heavy = [m for m in ('warp', 'pxr', 'OpenImageIO', 'skimage', 'numpy', 'colour') "
            "if m in sys.modules]; print(heavy, time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split("]")
    assert out[0] == "["
    assert float(out[1]) < 0.5
    t = time.perf_counter()
    r = run("--help")
    assert r.returncode == 0 and "validate" in r.stdout
    assert time.perf_counter() - t < 3.0  # whole interpreter start included


def test_version():
    r = run("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"oceanwarp {__version__}"


def test_usage_errors_exit_2_without_traceback():
    r = run("render")  # missing CONFIG
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    r = run("no-such-command")
    assert r.returncode == 2


def test_bad_config_exit_2_one_line_no_traceback(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("ocean:\n  resolution: 300\n")
    r = run("config", str(p))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"{p}:2:15: ocean.resolution: must be a power of two between 16 and 4096, got 300"]


def test_info_lists_versions_devices_and_cache(capsys):
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert f"oceanwarp {__version__}" in out
    for dep in ("warp-lang", "OpenImageIO", "colour-science", "scikit-image", "usd-core"):
        assert dep in out and f"{dep} not installed" not in out
    assert "  cpu" in out
    assert "kernel cache: " in out


def test_info_counts_the_kept_tables(tmp_path, monkeypatch, capsys):
    import numpy as np
    import warp as wp

    from oceanwarp.util import table_cache, warp_runtime

    warp_runtime.init()
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    assert cli.main(["info"]) == 0
    assert f"kept tables: {tmp_path / table_cache.FOLDER} (0 file(s)" in capsys.readouterr().out
    for name in ("a", "b"):
        table_cache.kept(name, (1,), lambda: {"x": np.zeros(250_000)})
    assert cli.main(["info"]) == 0
    assert "(2 file(s), 4.0 MB; safe to delete)" in capsys.readouterr().out


def test_frame_ranges():
    assert list(FrameRange.parse("3")) == [3]
    assert list(FrameRange.parse("2:5")) == [2, 3, 4, 5]
    assert list(FrameRange.parse("0:10:4")) == [0, 4, 8]
    assert len(FrameRange.parse("0:9:2")) == 5
    for bad in ("", "a:b", "5:2", "1:2:0", "-1:3", "1:2:3:4"):
        try:
            FrameRange.parse(bad)
        except FrameRangeError as e:
            assert "--frames" in str(e)
        else:
            raise AssertionError(f"{bad!r} accepted")
    try:
        FrameRange.parse("0:24", frames=24)
    except FrameRangeError as e:
        assert "past the last frame 23" in str(e)
    else:
        raise AssertionError("range past the end accepted")
    assert frame_name("shot", 7, "exr") == "shot.0007.exr"
    assert frame_name("shot", 12345, "png") == "shot.12345.png"


def test_every_command_help_has_examples():
    parser = cli.build_parser()
    assert "examples:" in parser.format_help() and "exit codes:" in parser.format_help()
    for name, *_ in cli.COMMANDS:
        r = run(name, "--help")
        assert r.returncode == 0, name
        tail = r.stdout.split("examples:", 1)
        assert len(tail) == 2, f"{name} --help has no examples"
        assert f"oceanwarp {name} " in tail[1] or f"oceanwarp {name}\n" in tail[1], name


def test_output_flag_is_the_same_everywhere_and_out_is_a_hidden_alias():
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name in ("render", "bake", "export-usd", "regress", "bless"):
        p = sub.choices[name]
        flags = {s for a in p._actions for s in a.option_strings}
        assert {"-o", "--output", "--set"} <= flags, name
        assert not re.search(r"--out(?!put)", p.format_help()), name
    args = parser.parse_args(["regress", "--out", "old/place"])
    assert args.out == "old/place"
    args = parser.parse_args(["bless", "x", "-m", "why", "-o", "new/place"])
    assert args.out == "new/place"
    assert parser.parse_args(["regress"]).out == "out/regress"


def test_workers_past_the_cores_are_capped_with_one_warning(monkeypatch, capsys):
    import argparse

    from oceanwarp.commands import common

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    args = argparse.Namespace(workers=1000, threads=None, scheduler=None, cluster=None,
                              connect_timeout=10.0, verbosity=0)
    plan = common.parallel_plan(args, 48)
    assert plan.workers == 2 and plan.backend == "processes"
    assert capsys.readouterr().err.strip().splitlines() == [
        "warning: --workers 1000 is more than the 2 CPU core(s) of this machine; using 2"]
    args = argparse.Namespace(workers=None, threads=None, scheduler=None,
                              cluster="local:64", connect_timeout=10.0, verbosity=0)
    assert common.parallel_plan(args, 48).cluster == 2
    assert "--cluster local:N 64 is more than the 2 CPU core(s)" in capsys.readouterr().err
    args.cluster, args.workers = None, 2
    assert common.parallel_plan(args, 48).workers == 2
    assert capsys.readouterr().err == ""


def test_verbose_prints_plan_frames_and_each_frames_time(tmp_path, capsys):
    from .test_robustness import tiny_config

    cfg = tiny_config(tmp_path, frames=2)
    assert cli.main(["render", str(cfg), "-o", str(tmp_path / "q"), "--workers", "1"]) == 0
    quiet = capsys.readouterr().err
    assert cli.main(["render", str(cfg), "-o", str(tmp_path / "v"), "--workers", "1",
                     "-v"]) == 0
    err = capsys.readouterr().err
    for line in ("plan: this process, all thread(s) per frame",
                 "frames: 0-1 (2 frame(s)), times 0 .. 0.0416667 s at 24 fps",
                 "render: 48x27, 1 sample(s)/px, device cpu"):
        assert line in err and line not in quiet, line
    assert re.search(r"^frame 0: \d+\.\d{3} s$", err, re.M)
    assert re.search(r"^frame 1: \d+\.\d{3} s$", err, re.M)
    assert cli.main(["config", str(cfg), "-v"]) == 0
    assert f"{cfg}: merged from {cfg}; config hash " in capsys.readouterr().err
    assert cli.main(["validate", str(cfg), "-v"]) == 0
    assert f"{cfg}: merged from {cfg}; config hash " in capsys.readouterr().err


def test_regress_and_bless_take_set_for_every_case(tmp_path, monkeypatch, capsys):
    import json

    from oceanwarp.io.images import read_png_codes

    from .test_regress import TINY

    monkeypatch.delenv("CI", raising=False)
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "tiny.yaml").write_text(TINY)
    golden, out = tmp_path / "golden", tmp_path / "out"
    sets = ["--set", "render.width=40", "--set", "render.height=24"]
    code = cli.main(["regress", "--cases-dir", str(cases), "--golden", str(golden),
                     "-o", str(out), "--frames", "0", "-q", *sets])
    assert code == cli.EXIT_MISSING  # no golden yet
    res = json.loads((out / "results.json").read_text())
    assert res["flags"]["set"] == "render.width=40 render.height=24"
    (frame,) = res["cases"][0]["frames"]
    assert read_png_codes(out / frame["files"]["new"]).shape[:2] == (24, 40)
    capsys.readouterr()
    # bless must repeat the run's overrides
    assert cli.main(["bless", "tiny", "-o", str(out), "-m", "why", "-q"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "was made with --set render.width=40 --set render.height=24" \
        in err[0] and not golden.exists()
    assert cli.main(["bless", "tiny", "-o", str(out), "-m", "why", "-q", *sets]) == 0
    assert (golden / "tiny" / "0000.png").is_file()
    # and the printed rerun command carries them
    code = cli.main(["regress", "--cases-dir", str(cases), "--golden", str(golden),
                     "-o", str(out), "--frames", "0", *sets, "--set", "sun.elevation=5"])
    assert code == cli.EXIT_FAILED
    assert "--set render.width=40 --set render.height=24 --set sun.elevation=5" in \
        capsys.readouterr().err
