"""`util.table_cache`: arrays computed once and kept in the kernel cache between processes."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from oceanwarp.util import table_cache
from tests.conftest import ROOT


@pytest.fixture
def cache(tmp_path, monkeypatch):
    from oceanwarp.util import warp_runtime

    warp_runtime.init()  # first, or its own cache folder would replace this one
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


def test_keys_do_not_depend_on_numpy_print_options(cache):
    # colour-science sets numpy's legacy print options when imported: a key holding numpy
    # scalars must still name the same file in a process that imported it and one that
    # did not.
    key = ("k", np.float64(0.1) + np.float64(0.2), np.arange(3.0), (np.float32(1.5),))
    before = table_cache.path_for("t", key)
    options = np.get_printoptions()
    try:
        np.set_printoptions(legacy="1.13")
        assert repr(np.float64(0.3)) != "np.float64(0.3)"  # the options did change repr
        assert table_cache.path_for("t", key) == before
    finally:
        np.set_printoptions(**options)
    assert table_cache.path_for("t", (*key[:-1], (1.25,))) != before


def test_renderer_tables_are_kept_and_give_the_same_frame(tmp_path):
    # The atmosphere's, the lobes' and the far sea's blocking tables, computed in one
    # process and read back in the next: the second frame equals the first bit for bit,
    # and the second process computes none of them (its kernels never launched).
    import json
    import os
    import subprocess
    import sys

    probe = (
        "import json, sys\n"
        "import numpy as np\n"
        "from oceanwarp import config\n"
        "from oceanwarp.pipeline.render import FrameRenderer\n"
        "from oceanwarp.render import atmosphere, blocking, lobes\n"
        "calls = []\n"
        "def spy(mod, name):\n"
        "    f = getattr(mod, name)\n"
        "    def g(*a, **k):\n"
        "        calls.append(name)\n"
        "        return f(*a, **k)\n"
        "    setattr(mod, name, g)\n"
        "spy(lobes, 'build_albedo_table'); spy(blocking, 'build_blocking_table')\n"
        "spy(atmosphere.Atmosphere, '_compute_tables')\n"
        "cfg = config.load('configs/default.yaml', ['render.width=48', 'render.height=27',\n"
        "                  'ocean.resolution=32'])\n"
        "img = FrameRenderer(cfg).linear(0)\n"
        "np.save(sys.argv[1], img)\n"
        "print(json.dumps(calls))\n")
    env = dict(os.environ, OCEANWARP_KERNEL_CACHE=str(tmp_path / "cache"))
    runs = []
    for i in range(2):
        out = subprocess.run([sys.executable, "-c", probe, str(tmp_path / f"{i}.npy")],
                             env=env, cwd=ROOT, check=True, capture_output=True, text=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0] == ["_compute_tables", "build_albedo_table", "build_blocking_table"]
    assert runs[1] == []
    np.testing.assert_array_equal(np.load(tmp_path / "0.npy"), np.load(tmp_path / "1.npy"))
    kept = {p.name.split("-")[0] for p in (tmp_path / "cache").rglob("*.npz")}
    assert {"atmosphere", "lobes", "blocking"} <= kept
