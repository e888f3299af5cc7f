"""`util.table_cache`: arrays computed once and kept in the kernel cache between processes."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from oceanwarp.util import table_cache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    return tmp_path / table_cache.FOLDER


def test_kept_computes_once_per_key_and_reads_back_exactly(cache):
    calls = []

    def compute(value):
        calls.append(value)
        return {"a": np.full((3, 2), value, dtype=np.float32), "b": np.arange(4.0) * value}

    first = table_cache.kept("t", (1, "x"), lambda: compute(0.1))
    again = table_cache.kept("t", (1, "x"), lambda: compute(9.0))  # read back, not computed
    other = table_cache.kept("t", (2, "x"), lambda: compute(0.3))  # another key
    assert calls == [0.1, 0.3]
    for k in first:
        np.testing.assert_array_equal(again[k], first[k])
        assert again[k].dtype == first[k].dtype
    assert other["a"][0, 0] == np.float32(0.3)
    assert len(list(cache.glob("t-*.npz"))) == 2 and not list(cache.glob("*tmp*"))


def test_a_corrupt_file_is_recomputed_and_replaced(cache):
    table_cache.kept("t", ("k",), lambda: {"a": np.ones(5)})
    (path,) = cache.glob("t-*.npz")
    path.write_bytes(b"PK\x03\x04 not a zip")
    assert table_cache.kept("t", ("k",), lambda: {"a": np.zeros(5)})["a"].sum() == 0.0
    assert table_cache.kept("t", ("k",), lambda: {"a": np.ones(5)})["a"].sum() == 0.0


def test_source_digest_follows_the_file(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("x = 1\n")
    before = table_cache.source_digest(str(f))
    f.write_text("x = 2\n")
    assert table_cache.source_digest(str(f)) != before
    assert table_cache.source_digest(str(tmp_path / "missing.py")) == "unreadable"
