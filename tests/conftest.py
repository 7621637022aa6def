"""Shared fixtures: the hand search path (vendor hands are data outside the repository)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hom import allocator

# `make test` runs pytest with mimalloc preloaded (hom.allocator); the programs the tests start
# (Chromium, hom itself) get the environment they would have had: a hom preloads it again.
allocator.forget()

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SHARED = REPO.parent / "shared"


def vendor_hands_dir() -> Path | None:
    """The folder holding orca_v2/ and wuji/, from HOM_HAND_PATH or ../shared/hands."""
    entries = [e for e in os.environ.get("HOM_HAND_PATH", "").split(os.pathsep) if e]
    entries.append(str(DEFAULT_SHARED / "hands"))
    for e in entries:
        if (Path(e) / "wuji" / "right.urdf").is_file():
            return Path(e)
    return None


@pytest.fixture
def hands_dir() -> Path:
    d = vendor_hands_dir()
    if d is None:
        pytest.skip("vendor hand data not found: set HOM_HAND_PATH to a folder with wuji/ and "
                    "orca_v2/ (the repository's Makefile points it at ../shared/hands)")
    os.environ.setdefault("HOM_HAND_PATH", str(d))
    return d


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Tests share one cache folder per session, never the user's."""
    root = tmp_path_factory.getbasetemp() / "hom-cache"
    monkeypatch.setenv("HOM_CACHE_DIR", str(root))
