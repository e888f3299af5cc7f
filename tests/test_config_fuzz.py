"""Property-based fuzzing of the config loader: a valid Config or a clean ConfigError."""

from __future__ import annotations

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from oceanwarp import config
from oceanwarp.schema import Config


def _leaf_paths(model: type[BaseModel], prefix=()):
    for name, f in model.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _leaf_paths(ann, (*prefix, name))
        else:
            yield (*prefix, name)


PATHS = list(_leaf_paths(Config))
KEYS = sorted({p for path in PATHS for p in path})

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["jonswap", "tma", "aces", "sphere", "inf", ".nan", "1e999", "0x10"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(KEYS), inner, max_size=4)),
    max_leaves=12,
)


def _assign(doc: dict, path, value):
    cur = doc
    for p in path[:-1]:
        nxt = cur.get(p)
        if not isinstance(nxt, dict):
            nxt = cur[p] = {}
        cur = nxt
    cur[path[-1]] = value


@st.composite
def documents(draw):
    doc: dict = {}
    for path in draw(st.lists(st.sampled_from(PATHS), max_size=6)):
        _assign(doc, path, draw(values))
    if draw(st.booleans()):
        doc.update(draw(st.dictionaries(st.sampled_from(KEYS), values, max_size=2)))
    return doc


def _check(path):
    try:
        cfg = config.load(path)
    except config.ConfigError as e:
        assert e.issues
        for issue in e.issues:
            line = str(issue)
            assert "\n" not in line
            assert line.startswith(str(path) + ":")
        return None
    assert isinstance(cfg, Config)
    # anything accepted is finite where it must be, and round-trips
    assert math.isfinite(cfg.camera.fov) and cfg.ocean.resolution & (cfg.ocean.resolution - 1) == 0
    assert config.from_dict(config.to_dict(cfg)) == cfg
    return cfg


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(doc=documents())
def test_random_documents_validate_or_fail_cleanly(tmp_path, doc):
    p = tmp_path / "fuzz.yaml"
    p.write_text(yaml.safe_dump(doc) if doc else "{}\n")
    _check(p)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_random_text_never_crashes(tmp_path, text):
    p = tmp_path / "text.yaml"
    p.write_bytes(text.encode("utf-8", errors="replace"))
    _check(p)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=200))
def test_random_bytes_never_crash(tmp_path, data):
    p = tmp_path / "bytes.yaml"
    p.write_bytes(data)
    _check(p)
