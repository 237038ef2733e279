"""The numba decorators of the search kernels, and a guard that keeps numba's disk cache honest.

numba's `cache=True` re-validates a cached kernel against the file that defines it only. A kernel
here inlines helpers from sibling modules (`minmax`, `qtransforms`, `tree`), so editing a helper
would leave a stale compiled kernel on disk. On import we hash every source file of this package
and drop the package's cache files when the hash changes, in the directory numba itself caches
this package in: `__pycache__`, or under NUMBA_CACHE_DIR or the user-wide cache where it chooses
those.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numba
from numba.core.caching import FunctionCache

_F = TypeVar("_F", bound=Callable)
_PACKAGE_DIR = Path(__file__).resolve().parent
_STAMP_NAME = "numba_sources.sha256"


def _sources_digest() -> str:
    """SHA-256 over the names and contents of this package's Python sources."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE_DIR.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _cache_dir() -> Path | None:
    """The directory numba caches this package's kernels in, by numba's own choice of locator."""
    try:
        # Any function of this package has the kernels' locator: numba picks it per directory.
        return Path(FunctionCache(_sources_digest).cache_path)
    except RuntimeError:  # no writable cache location: numba will not cache either
        return None


def _drop_stale_cache() -> None:
    """Delete this package's numba cache files if any source changed since they were written."""
    cache_dir = _cache_dir()
    if cache_dir is None:
        return
    stamp = cache_dir / _STAMP_NAME
    digest = _sources_digest()
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        cache_dir.mkdir(exist_ok=True)
        for path in cache_dir.iterdir():
            if path.suffix in (".nbi", ".nbc"):
                path.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:  # not writable after all: then numba cannot cache there either
        pass


_drop_stale_cache()


def njit(fn: _F) -> _F:
    """Compile `fn` with numba: cached on disk, no GIL, numpy error model (inf/nan, no raising)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def njit_inline(fn: _F) -> _F:
    """`njit`, inlined into its numba callers at the IR level.

    Kernels call these helpers once per node with a dozen arrays. A real call increments and
    decrements every array's reference count (an atomic operation each), which cost a quarter of
    the search time; once inlined, numba's reference-count pruning removes those operations.
    The pruning is fragile in large functions: helpers that take arrays should be called from the
    kernel itself, not from other helpers, and a kernel should not allocate (pass scratch arrays
    in). Helpers take the arrays they use one by one: a tuple of more than ten arrays passed into
    an inlined helper defeats the pruning (with numba 0.68, `puct_simulate` then keeps 38
    increments).
    `tests/search/test_kernels.py` checks that the PUCT kernel stays free of them.
    """
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)
