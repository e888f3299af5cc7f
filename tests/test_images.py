"""Image IO: EXR/PNG round trips, metadata, colour-science encoding, atomic writes."""

from __future__ import annotations

import os

import numpy as np
import pytest

from oceanwarp.io import images


def test_exr_round_trip_within_half_precision(tmp_path):
    rng = np.random.default_rng(1)
    rgb = (rng.random((37, 53, 3)) * 50).astype(np.float32)
    rgb[0, 0] = (1e-3, 1.0, 4000.0)
    p = tmp_path / "f.0003.exr"
    images.write_exr(p, rgb, {"frame": 3, "time": 0.125, "config_hash": "abc123",
                              "camera": [1.0, 2.5, -3.0], "version": "0.1.0"})
    back, meta = images.read_image(p)
    assert back.shape == rgb.shape
    # half floats have an 11-bit significand: relative error <= 2^-11
    rel = np.abs(back - rgb) / np.maximum(np.abs(rgb), 6.1e-5)
    assert rel.max() <= 2.0**-11
    assert meta["frame"] == 3
    assert meta["time"] == pytest.approx(0.125)
    assert meta["config_hash"] == "abc123"
    assert meta["camera"] == (1.0, 2.5, -3.0)  # a float vector (V3f), not text


LOSSLESS_EXR = ("none", "rle", "zips", "zip", "piz", "pxr24")


@pytest.mark.parametrize("compression", images.EXR_COMPRESSIONS)
def test_exr_compressions_round_trip_and_say_so(tmp_path, compression):
    # Every method of render.exr_compression writes a file that says it used it; the
    # lossless ones give back the half-float pixels exactly, the lossy ones (b44, dwa)
    # within 5 % of the brightest pixel on a smooth image with noise, like a frame.
    import OpenImageIO as oiio

    rng = np.random.default_rng(4)
    y, x = np.mgrid[0:64, 0:96] / 96.0
    rgb = (np.stack([x, y, 0.5 * (x + y)], -1) * 3.0 + rng.normal(0, 0.02, (64, 96, 3))
           ).astype(np.float32)
    p = tmp_path / f"{compression}.exr"
    images.write_exr(p, rgb, {"frame": 1}, compression=compression)
    inp = oiio.ImageInput.open(str(p))
    try:
        assert inp.spec().getattribute("compression") == compression
    finally:
        inp.close()
    back, meta = images.read_image(p)
    assert meta["frame"] == 1
    half = rgb.astype(np.float16).astype(np.float32)
    if compression in LOSSLESS_EXR:
        np.testing.assert_array_equal(back, half)
    else:
        assert np.abs(back - half).max() < 0.05 * np.abs(half).max()
        assert not np.array_equal(back, half)  # it is lossy: the test is not vacuous
    with pytest.raises(ValueError, match="EXR compression must be one of"):
        images.write_exr(tmp_path / "bad.exr", rgb, compression="dwa")


@pytest.mark.parametrize("bits", [8, 16])
def test_png_round_trip_exact_codes(tmp_path, bits):
    rng = np.random.default_rng(2)
    disp = rng.random((20, 30, 3)).astype(np.float32)
    p = tmp_path / "f.png"
    images.write_png(p, disp, bits=bits)
    codes = images.read_png_codes(p)
    peak = 2**bits - 1
    assert codes.dtype == (np.uint8 if bits == 8 else np.uint16)
    np.testing.assert_array_equal(codes, np.rint(disp * peak).astype(codes.dtype))
    back, _ = images.read_image(p)
    assert np.abs(back - disp).max() <= 0.5 / peak + 1e-6


def test_png_compression_levels_are_lossless_and_trade_size(tmp_path):
    # A smooth field with noise, like a rendered frame: every level decodes to the same
    # codes, and a higher zlib level never gives a larger file.
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:96, 0:128] / 128.0
    disp = np.clip(np.stack([x, y, 0.5 * (x + y)], -1) + rng.normal(0, 0.01, (96, 128, 3)),
                   0, 1).astype(np.float32)
    sizes = {}
    for level in (0, 1, 6, 9):
        p = tmp_path / f"l{level}.png"
        images.write_png(p, disp, compression=level)
        np.testing.assert_array_equal(images.read_png_codes(p), np.rint(disp * 255))
        sizes[level] = p.stat().st_size
    assert sizes[0] > 1.3 * sizes[1] and sizes[1] >= sizes[6] >= sizes[9]
    with pytest.raises(ValueError, match="zlib level 0 to 9"):
        images.write_png(tmp_path / "bad.png", disp, compression=10)


def test_png_encoding_matches_colour_science(tmp_path):
    """The display path's sRGB encoding is colour-science's, not a hand-written curve."""
    import colour

    from oceanwarp.render.tonemap import display_encode

    linear = np.linspace(0.0, 1.0, 64, dtype=np.float32).reshape(4, 16, 1).repeat(3, axis=2)
    disp = display_encode(linear, exposure_ev=0.0, tonemap="none")
    images.write_png(tmp_path / "ramp.png", disp, bits=16)
    codes = images.read_png_codes(tmp_path / "ramp.png")
    expected = np.rint(colour.cctf_encoding(linear.astype(np.float64), function="sRGB")
                       * 65535)
    assert np.abs(codes.astype(np.int64) - expected).max() <= 1


def test_atomic_write_leaves_no_temporary_file(tmp_path):
    images.write_png(tmp_path / "a.png", np.zeros((4, 4, 3), np.float32))
    images.write_exr(tmp_path / "a.exr", np.zeros((4, 4, 3), np.float32))
    assert sorted(os.listdir(tmp_path)) == ["a.exr", "a.png"]


def test_failed_write_keeps_previous_file_and_no_temp(tmp_path):
    p = tmp_path / "keep.png"
    images.write_png(p, np.ones((4, 4, 3), np.float32))
    before = p.read_bytes()
    with pytest.raises(ValueError):
        images.write_png(p, np.ones((4, 4), np.float32))  # wrong shape
    with pytest.raises(RuntimeError):
        with images.atomic_path(p) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("interrupted mid-write")
    assert p.read_bytes() == before
    assert os.listdir(tmp_path) == ["keep.png"]


def test_unwritable_destination_names_the_path(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where a folder should be")
    target = blocker / "x.png"
    with pytest.raises(images.ImageIOError) as e:
        images.write_png(target, np.zeros((2, 2, 3), np.float32))
    assert str(blocker) in str(e.value)
    assert os.listdir(tmp_path) == ["not_a_folder"]


def test_truncated_file_is_not_complete(tmp_path):
    p = tmp_path / "t.exr"
    images.write_exr(p, np.ones((64, 64, 3), np.float32))
    assert images.image_is_complete(p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    assert not images.image_is_complete(p)
    assert not images.image_is_complete(tmp_path / "missing.exr")
