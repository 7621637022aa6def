"""What every benchmark prints with its numbers: the machine, and the JSON written out."""

from __future__ import annotations

import json
import os
import platform
import sys

import numpy as np

from hom.allocator import loaded as loaded_allocator


def machine() -> dict:
    """Python, numpy, architecture, cores and load: the context a timing needs."""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "allocator": loaded_allocator(),
        "loadavg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def with_allocator() -> None:
    """Start this benchmark again with mimalloc preloaded, as the ``hom`` command runs
    (``hom.allocator``; ``HOM_ALLOCATOR=system`` keeps the C library's)."""
    from hom import allocator

    allocator.reexec([sys.executable, *sys.argv])


def emit(result, path: str | None) -> None:
    """Write ``result`` as JSON to ``path`` (folders created), or to stdout without one."""
    text = json.dumps(result, indent=2) + "\n"
    if path:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        with open(path, "w") as fh:
            fh.write(text)
        print(f"wrote {path}")
    else:
        sys.stdout.write(text)
