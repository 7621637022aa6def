"""A content-addressed cache in the user's cache directory (never in the repository).

Entries are keyed by a hash of the content of their inputs, so editing a mesh or a URDF
invalidates exactly what depends on it.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from collections.abc import Callable
from pathlib import Path


def cache_root() -> Path:
    """``$HOM_CACHE_DIR``, else ``$XDG_CACHE_HOME/hom``, else ``~/.cache/hom``."""
    env = os.environ.get("HOM_CACHE_DIR")
    if env:
        root = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = Path(xdg) / "hom" if xdg else Path.home() / ".cache" / "hom"
    root.mkdir(parents=True, exist_ok=True)
    return root


def content_key(*parts: bytes | str) -> str:
    """A short hex digest of the given contents (order matters)."""
    h = hashlib.sha256()
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()[:20]


def file_digest(path: Path) -> str:
    """The content hash of one file."""
    return content_key(Path(path).read_bytes())


def entry_dir(kind: str, key: str) -> Path:
    """The folder for one cache entry of a kind (e.g. ``"hands"``), created on demand."""
    d = cache_root() / kind / key
    d.mkdir(parents=True, exist_ok=True)
    return d


def write_atomic(path: Path, write: Callable[[Path], object], suffix: str = "") -> Path:
    """Write a cache file through ``write(tmp)`` and move it into place in one step.

    The temporary name is unique to this writer (two runs filling the same entry at once,
    e.g. two ``hom run`` on a fresh cache, each write their own and the last move wins;
    with one shared name the first move took the other's file away). ``suffix`` ends the
    temporary name (``np.savez`` appends ``.npz`` to names without it)."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{suffix}")
    try:
        write(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
