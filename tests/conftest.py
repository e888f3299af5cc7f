"""Shared test helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# Keep test runs from printing Warp's greeting and from sharing a cache with other
# Warp versions; the cache location itself is honoured from the environment.
os.environ.setdefault("OCEANWARP_KERNEL_CACHE", str(ROOT / ".cache" / "warp"))


@pytest.fixture
def write_config(tmp_path):
    """Write a YAML text to tmp_path/NAME and return its path."""

    def write(text: str, name: str = "case.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    return write


def files_under(path: Path) -> list[Path]:
    return sorted(p for p in Path(path).rglob("*") if p.is_file())
