"""numba for hom's compiled kernels, with its on-disk cache in the user cache dir.

numba picks its cache locator when a function is decorated; with no ``NUMBA_CACHE_DIR`` it
writes ``__pycache__`` beside the source (the repository, in an editable install). Importing
this module sets ``NUMBA_CACHE_DIR`` to ``<hom cache>/numba`` (:func:`hom.cache.cache_root`)
unless the user set it, and makes numba read it even if numba was imported first. Modules
with kernels import it before decorating (``from hom.jit import numba, njit``).
"""

from __future__ import annotations

import os

from hom.cache import cache_root

if not os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = str(cache_root() / "numba")

import numba  # noqa: E402
from numba import njit  # noqa: E402

# The variable is also read when numba is first imported; if it was imported before us, make
# it read the variable now (decoration picks the cache dir from numba.config).
numba.core.config.reload_config()

__all__ = ["numba", "njit"]
