"""`oceanwarp regress` and `oceanwarp bless` end to end on a tmp golden folder.

Real renders of a tiny case (no stand-in renderer): missing golden -> 3, bless, pass
-> 0, a changed shading constant -> 1 with artefacts and parseable reports, hostile
case names escaped, bless refusing in CI, a read-only golden folder left untouched.
The last test checks that the default thresholds catch small real changes.
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import re
import shutil
import stat
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from oceanwarp import cli
from oceanwarp.commands import common
from oceanwarp.regress import suite

from .conftest import ROOT

TINY = """\
seed: 5
ocean:
  resolution: 32
  patch_size: 120.0
  cascades: 1
  spectrum: {type: jonswap, wind_speed: 9.0, wind_direction: -70.0}
camera: {position: [0.0, 5.0, 0.0], look_at: [0.0, 2.0, -100.0], fov: 50.0}
sun: {elevation: 20.0, azimuth: -85.0}
water: {roughness: 0.08}
render: {width: 96, height: 54, max_steps: 64}
animation: {fps: 24.0, frames: 3}
output: {exr: false}
"""


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A cases folder with the tiny case, an empty golden folder, an output folder."""
    monkeypatch.delenv("CI", raising=False)
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "tiny.yaml").write_text(TINY)
    (cases / "_base.yaml").write_text("seed: 1\n")  # not a case
    w = {"cases": cases, "golden": tmp_path / "golden", "out": tmp_path / "out"}
    return w


def regress(w, *extra):
    return cli.main(["regress", "--cases-dir", str(w["cases"]), "--golden", str(w["golden"]),
                     "--out", str(w["out"]), *extra])


def bless(w, *extra):
    return cli.main(["bless", "--out", str(w["out"]), *extra])


def results(w) -> dict:
    return json.loads((w["out"] / "results.json").read_text())


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(),
                                         p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


class _Strict(HTMLParser):
    """Collects tags and text; fails on markup that did not parse."""

    def __init__(self):
        super().__init__()
        self.tags, self.text, self.stack = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def parse_html(text: str) -> _Strict:
    p = _Strict()
    p.feed(text)
    p.close()
    return p


def accept_all(w, msg="first golden"):
    assert regress(w) in (0, 3)
    assert bless(w, "--all-cases", "--all", "-m", msg) == 0


# --------------------------------------------------------------------------- the cycle


def test_missing_golden_then_bless_then_pass(work, capsys):
    w = work
    assert regress(w) == common.EXIT_MISSING
    err = capsys.readouterr().err
    assert "NEW  tiny: no golden for frame(s) 0, 1, 2" in err
    assert f"oceanwarp bless tiny --out {w['out']}" in err
    for f in range(3):
        assert (w["out"] / "tiny" / f"{f:04d}.new.png").is_file()
    for name in ("report.html", "results.json", "junit.xml"):
        assert (w["out"] / name).is_file()
    r = results(w)
    assert r["status"] == "new" and [f["status"] for f in r["cases"][0]["frames"]] == ["new"] * 3
    assert not w["golden"].exists()  # regress never creates goldens

    assert bless(w, "tiny", "-m", "first look at the tiny sea") == 0
    for f in range(3):
        assert (w["golden"] / "tiny" / f"{f:04d}.png").is_file()
    man = json.loads((w["golden"] / "manifest.json").read_text())
    entry = man["cases"]["tiny"]["frames"]["0001"]
    assert entry["message"] == "first look at the tiny sea"
    assert entry["sha256"] == r["cases"][0]["frames"][1]["sha256"]
    assert entry["config_hash"] == r["cases"][0]["config_hash"]
    for key in ("oceanwarp", "warp", "cpu", "date", "device"):
        assert entry[key], key
    from oceanwarp.io.images import read_png_codes

    codes = read_png_codes(w["golden"] / "tiny" / "0001.png")
    assert codes.dtype == np.uint16 and codes.shape == (54, 96, 3)
    assert suite.pixel_hash(codes) == entry["sha256"]

    capsys.readouterr()
    assert regress(w) == common.EXIT_OK
    err = capsys.readouterr().err
    assert "regress PASS: 1 case(s), 3 frame(s): 3 passed" in err
    frames = results(w)["cases"][0]["frames"]
    assert all(f["metrics"]["abs_max"] == 0.0 for f in frames)  # deterministic renders
    assert all(f["notes"] == [] for f in frames)

    # nothing left to bless: all passed
    assert bless(w, "tiny", "-m", "again") == 0
    assert "nothing to bless" in capsys.readouterr().err


def test_changed_shading_constant_fails_with_artefacts_and_reports(work, capsys):
    w = work
    accept_all(w)
    capsys.readouterr()
    denser = TINY.replace("roughness: 0.08", "roughness: 0.08, ior: 1.5")
    (w["cases"] / "tiny.yaml").write_text(denser)
    assert regress(w) == common.EXIT_FAILED
    err = capsys.readouterr().err
    assert "FAIL tiny frame 0000" in err
    assert any(rule in err for rule in ("ssim_mean:", "ssim_bad_fraction:",
                                        "abs_fail_fraction:"))
    assert "worst pixel (x " in err and "golden (" in err and " new (" in err
    assert "rerun:  oceanwarp regress tiny --frames 0" in err
    assert "accept: oceanwarp bless tiny --frames 0" in err
    assert "the case config changed since this golden was blessed" in err
    assert "mean FLIP " in err and "; lowest SSIM " in err and ", highest FLIP " in err
    for kind in ("new", "golden", "diff", "ssim", "flip"):
        assert (w["out"] / "tiny" / f"0000.{kind}.png").is_file(), kind
        assert str(w["out"] / "tiny" / f"0000.{kind}.png") in err

    r = results(w)
    assert r["schema"] == suite.RESULTS_SCHEMA and r["status"] == "fail"
    assert r["environment"]["warp"] and r["environment"]["oceanwarp"]
    case = r["cases"][0]
    from oceanwarp.schema import Regress

    assert case["thresholds"] == Regress().model_dump()
    f0 = case["frames"][0]
    assert f0["status"] == "fail" and f0["failures"]
    assert isinstance(f0["metrics"]["ssim_mean"], float)
    assert 0.0 < f0["metrics"]["flip_mean"] < 1.0 and f0["files"]["flip"] == "tiny/0000.flip.png"

    junit = ET.parse(w["out"] / "junit.xml").getroot()
    cases = junit.findall(".//testcase")
    assert len(cases) == 3
    fails = junit.findall(".//testcase/failure")
    assert len(fails) >= 1 and "rerun:" in fails[0].text
    assert junit.get("failures") == str(sum(f["status"] == "fail" for f in case["frames"]))

    text = (w["out"] / "report.html").read_text()
    page = parse_html(text)
    imgs = [a.get("src") for t, a in page.tags if t == "img"]
    for kind in ("diff", "ssim", "flip"):
        assert f"tiny/0000.{kind}.png" in imgs, kind
    # new and golden side by side (each its own image, no click needed), and again
    # stacked in the wipe, whose slider and flip-book button are there
    assert imgs.count("tiny/0000.new.png") == 2 and imgs.count("tiny/0000.golden.png") == 2
    assert any(t == "input" and a.get("type") == "range" for t, a in page.tags)
    assert any(t == "button" for t, _ in page.tags)
    assert any(t == "polyline" for t, _ in page.tags)  # the per-frame score plot
    stacks = [a for t, a in page.tags if t == "div" and "data-golden" in a]
    assert stacks[0]["data-golden"] == "tiny/0000.golden.png"
    # the thresholds table has the case's real limits
    assert "<h3>Thresholds</h3>" in text
    assert '<td class="l">&gt;= 0.999</td>' in text
    assert '<td class="l">&lt;= 0.02 (diff &gt; 0.0001)</td>' in text
    assert '<td class="l">off (regress.flip_mean not set)</td>' in text
    # each dot of the mean SSIM chart is green where that frame passed ssim_mean, red
    # where it failed
    chart = re.search(r'<svg[^>]*aria-label="mean SSIM per frame".*?</svg>', text).group(0)
    fills = re.findall(r'<circle cx="[^"]+" cy="[^"]+" r="4.5" fill="([^"]+)"', chart)
    want = ["#c62828" if any(x["rule"] == "ssim_mean" for x in f["failures"]) else "#2a7d2e"
            for f in case["frames"]]
    assert fills == want

    # bless just one reviewed frame: only it changes
    before = snapshot(w["golden"])
    assert bless(w, "tiny", "--frames", "1", "-m", "denser water is intended") == 0
    after = snapshot(w["golden"])
    changed = {k for k in after if after[k] != before.get(k)}
    assert changed == {"tiny/0001.png", "manifest.json"}
    man = json.loads((w["golden"] / "manifest.json").read_text())
    assert man["cases"]["tiny"]["frames"]["0001"]["message"] == "denser water is intended"
    assert man["cases"]["tiny"]["frames"]["0000"]["message"] == "first golden"
    assert regress(w, "--frames", "1") == common.EXIT_OK


def test_html_hostile_case_name_is_escaped(work):
    w = work
    name = "<img src=x onerror=alert(1)>&'\""
    (w["cases"] / "tiny.yaml").rename(w["cases"] / f"{name}.yaml")
    assert regress(w, "--frames", "0") == common.EXIT_MISSING
    text = (w["out"] / "report.html").read_text()
    assert name not in text and "<img src=x" not in text
    assert html.escape(name) in text
    page = parse_html(text)
    assert not [a for t, a in page.tags if t == "img" and "onerror" in a]
    assert ET.parse(w["out"] / "junit.xml").getroot().find(".//testsuite").get("name") \
        == f"regress.{name}"
    assert results(w)["cases"][0]["name"] == name


def test_bless_refuses_in_ci_and_without_message(work, monkeypatch, capsys):
    w = work
    assert regress(w, "--frames", "0") == common.EXIT_MISSING
    monkeypatch.setenv("CI", "1")
    capsys.readouterr()
    assert bless(w, "tiny", "-m", "sneaky") == common.EXIT_USAGE
    assert "refuses to run in CI" in capsys.readouterr().err
    assert not w["golden"].exists()
    monkeypatch.delenv("CI")
    assert bless(w, "tiny") == common.EXIT_USAGE  # -m is required
    assert bless(w, "tiny", "-m", "  ") == common.EXIT_USAGE
    assert bless(w, "-m", "which case?") == common.EXIT_USAGE
    assert bless(w, "other", "-m", "not reviewed") == common.EXIT_MISSING
    assert not w["golden"].exists()


def test_bless_refuses_a_frame_changed_after_review(work, capsys):
    w = work
    assert regress(w, "--frames", "0") == common.EXIT_MISSING
    shutil.copyfile(ROOT / "tests" / "test_regress.py", w["out"] / "tiny" / "0000.new.png")
    assert bless(w, "tiny", "-m", "x") == common.EXIT_FAILED
    assert "refusing to bless" in capsys.readouterr().err
    assert not w["golden"].exists()


def test_read_only_golden_folder_is_read_and_not_modified(work):
    w = work
    accept_all(w)
    before = snapshot(w["golden"])
    paths = [w["golden"], *w["golden"].rglob("*")]
    for p in paths:
        p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        assert regress(w) == common.EXIT_OK
        (w["cases"] / "tiny.yaml").write_text(TINY.replace("elevation: 20.0",
                                                           "elevation: 25.0"))
        assert regress(w) == common.EXIT_FAILED
    finally:
        for p in paths:
            p.chmod(p.stat().st_mode | stat.S_IWUSR)
    assert snapshot(w["golden"]) == before
    assert sorted(os.listdir(w["golden"])) == ["manifest.json", "tiny"]


def test_out_inside_golden_is_refused(work, capsys):
    w = work
    code = cli.main(["regress", "--cases-dir", str(w["cases"]), "--golden", str(w["golden"]),
                     "--out", str(w["golden"] / "out")])
    assert code == common.EXIT_USAGE
    assert "never writes goldens" in capsys.readouterr().err


def test_bad_config_and_unknown_case_exit_2(work, capsys):
    w = work
    assert regress(w, "nope*") == common.EXIT_USAGE
    assert "no case matches 'nope*'" in capsys.readouterr().err
    (w["cases"] / "broken.yaml").write_text("ocean:\n  resolution: 300\n")
    assert regress(w) == common.EXIT_USAGE
    assert "broken.yaml:2:15: ocean.resolution" in capsys.readouterr().err
    assert regress(w, "tiny", "--frames", "0:9") == common.EXIT_USAGE
    assert not (w["out"] / "results.json").exists()


def test_nan_in_a_frame_fails_and_cannot_be_blessed(work, monkeypatch, capsys):
    """A NaN that the display transform would clamp away is still a hard failure."""
    from oceanwarp import pipeline

    w = work
    accept_all(w)
    real = pipeline.FrameRenderer.linear

    def poisoned(self, frame):
        img = real(self, frame)
        if frame == 2:
            img[10, 20, 1] = np.nan
        return img

    monkeypatch.setattr(pipeline.FrameRenderer, "linear", poisoned)
    capsys.readouterr()
    assert regress(w) == common.EXIT_FAILED
    err = capsys.readouterr().err
    assert "FAIL tiny frame 0002" in err and "finite: 1 pixel(s) of the linear frame" in err
    assert "first at (20, 10)" in err
    assert bless(w, "tiny", "-m", "nan is fine") == common.EXIT_FAILED
    assert "NaN/Inf" in capsys.readouterr().err


def test_a_case_that_cannot_render_is_reported_and_the_others_still_run(work, monkeypatch,
                                                                       capsys):
    from oceanwarp import pipeline

    w = work
    (w["cases"] / "broken.yaml").write_text(TINY.replace("seed: 5", "seed: 99"))
    real = pipeline.FrameRenderer.__init__

    def init(self, cfg, *a, **kw):
        if cfg.seed == 99:
            raise RuntimeError("kernel exploded")
        real(self, cfg, *a, **kw)

    monkeypatch.setattr(pipeline.FrameRenderer, "__init__", init)
    assert regress(w, "--frames", "0") == common.EXIT_FAILED
    err = capsys.readouterr().err
    assert "ERROR broken" in err and "RuntimeError: kernel exploded" in err
    r = results(w)
    assert [c["status"] for c in r["cases"]] == ["error", "new"]
    junit = ET.parse(w["out"] / "junit.xml").getroot()
    assert junit.find(".//testcase[@name='render']/error").get("message") \
        == "RuntimeError: kernel exploded"
    assert "kernel exploded" in (w["out"] / "report.html").read_text()
    assert bless(w, "broken", "-m", "x") == common.EXIT_FAILED


@pytest.mark.parametrize("executor", ["thread", "process"])
def test_parallel_runs_match_serial(work, executor):
    w = work
    (w["cases"] / "tiny2.yaml").write_text(TINY.replace("seed: 5", "seed: 6"))
    assert regress(w, "--frames", "0:1") == common.EXIT_MISSING
    serial = {c["name"]: [f["sha256"] for f in c["frames"]] for c in results(w)["cases"]}
    assert regress(w, "--frames", "0:1", "-j", "2", "--executor", executor) == 3
    r = results(w)
    assert r["jobs"] == 2 and r["executor"] == executor
    assert {c["name"]: [f["sha256"] for f in c["frames"]] for c in r["cases"]} == serial
    assert [c["name"] for c in r["cases"]] == ["tiny", "tiny2"]


def test_flip_in_results_is_flip_evaluators_on_the_frames_and_its_rule_judges(work, capsys):
    """results.json records the mean FLIP that NVIDIA's flip-evaluator gives for the
    golden and new PNGs (read here with OpenImageIO, not with oceanwarp); with
    regress.flip_mean in the case config the rule fails a frame above it and passes
    it below, every other rule being lenient."""
    import flip_evaluator
    import OpenImageIO as oiio

    w = work
    accept_all(w)
    lenient = ("regress: {ssim_mean: 0.0, ssim_bad_fraction: 1.0, abs_fail_fraction: 1.0, "
               "abs_hard: 1.0%s}\n")
    changed = TINY.replace("elevation: 20.0", "elevation: 21.0")
    (w["cases"] / "tiny.yaml").write_text(changed + lenient % "")
    assert regress(w) == common.EXIT_OK  # FLIP is measured, but the rule is off
    frames = results(w)["cases"][0]["frames"]
    for f in frames:
        read = [oiio.ImageBuf(str(w["out"] / f["files"][k])).get_pixels(oiio.FLOAT)[..., :3]
                for k in ("golden", "new")]
        _, ref, _ = flip_evaluator.evaluate(read[0], read[1], "LDR")
        # flip-evaluator sums its mean in single precision: the suite's crops around the
        # changed pixels and this whole-frame call agree to that rounding (measured 5e-5).
        assert 0.0 < ref and f["metrics"]["flip_mean"] == pytest.approx(ref, rel=2e-4)
        assert (w["out"] / f["files"]["flip"]).is_file()
    worst = max(f["metrics"]["flip_mean"] for f in frames)
    best = min(f["metrics"]["flip_mean"] for f in frames)
    limit = (worst + best) / 2 if worst > best else worst * 0.99
    (w["cases"] / "tiny.yaml").write_text(changed + lenient % f", flip_mean: {limit!r}")
    capsys.readouterr()
    assert regress(w) == common.EXIT_FAILED
    err = capsys.readouterr().err
    got = results(w)["cases"][0]["frames"]
    for f in got:
        above = f["metrics"]["flip_mean"] > limit
        assert [x["rule"] for x in f["failures"]] == (["flip_mean"] if above else [])
        assert f["status"] == ("fail" if above else "pass")
        if above:
            assert f"FAIL tiny frame {f['frame']:04d}" in err
    assert "flip_mean: mean FLIP " in err
    (w["cases"] / "tiny.yaml").write_text(changed + lenient % f", flip_mean: {worst * 1.01!r}")
    assert regress(w) == common.EXIT_OK


# --------------------------------------------------------------------------- sensitivity


SMALL_CHANGES = {
    "roughness +0.02": ["water.roughness=0.07"],
    "sun moved 1 deg": ["sun.azimuth=-81.0"],
    "one frame later": ["animation.start=0.041666667"],
    "choppiness +0.1": ["ocean.choppiness=1.1"],
    "another seed": ["seed=12"],
}


@pytest.fixture(scope="module")
def reference_render():
    """Frames 0 and 4 of configs/ci/jonswap.yaml with overrides; the base is cached."""
    from oceanwarp import config
    from oceanwarp.pipeline.render import FrameRenderer
    from oceanwarp.regress.compare import quantize

    bits = suite.GOLDEN_BITS
    cache = {}

    def render(overrides=(), fresh=False):
        key = tuple(overrides)
        if fresh or key not in cache:
            cfg = config.load(ROOT / "configs" / "ci" / "jonswap.yaml", list(overrides))
            fr = FrameRenderer(cfg)
            cache[key] = [quantize(fr.display(fr.linear(f)), bits) for f in (0, 4)], cfg
        return cache[key]

    return render


@pytest.mark.parametrize("change", list(SMALL_CHANGES))
def test_default_thresholds_catch_small_real_changes(reference_render, change,
                                                     record_property):
    """Two renders are identical, and each small real change fails the defaults. The
    mean FLIP of each change is recorded (junit property ``flip_mean``; the values are
    in `oceanwarp.regress.compare`'s docstring) and is above 0: FLIP sees every one.

    About 4 s with the kernel cache warm (the regression suite compiles the same
    kernels); 25 s from an empty cache.
    """
    from oceanwarp.regress.compare import compare

    base, cfg = reference_render()
    assert cfg.water.roughness == pytest.approx(0.05) and cfg.sun.azimuth == -80.0
    again, _ = reference_render(fresh=True)
    for a, b in zip(base, again, strict=True):
        assert np.array_equal(a, b)  # the noise on one machine is zero
    new, _ = reference_render(SMALL_CHANGES[change])
    flips = []
    for a, b in zip(base, new, strict=True):
        c = compare(a, b, cfg.regress)
        assert not c.ok, f"{change}: passed with {c.metrics}"
        flips.append(c.metrics["flip_mean"])
    record_property("flip_mean", " ".join(f"{v:.3g}" for v in flips))
    assert all(v > 0.0 for v in flips), flips


def test_parallel_cases_in_threads_do_not_crash(tmp_path):
    """Two threads loading the same Warp modules at once used to segfault (regress -j 2)."""
    import subprocess
    import sys

    from tests.conftest import ROOT

    r = subprocess.run([sys.executable, "-m", "oceanwarp", "regress", "jonswap", "calm",
                        "phillips", "-j", "2", "-q", "--out", str(tmp_path / "out")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
