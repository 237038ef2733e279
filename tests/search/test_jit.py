"""The disk-cache guard drops stale kernels wherever numba caches them (`muzero.search._jit`)."""

from __future__ import annotations

from pathlib import Path

import numba
import pytest
from numba.core.caching import FunctionCache

from muzero.search import _jit
from muzero.search.puct import puct_simulate


def test_stale_kernels_are_dropped_under_numba_cache_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    # Where numba would now look for the PUCT kernel's compiled code.
    kernel_dir = Path(FunctionCache(puct_simulate.py_func).cache_path)
    assert kernel_dir.parent == tmp_path
    index = kernel_dir / "puct.puct_simulate-100.py311.nbi"
    index.write_bytes(b"stale")
    (kernel_dir / _jit._STAMP_NAME).write_text("digest of older sources")
    _jit._drop_stale_cache()
    assert not index.exists()
    assert (kernel_dir / _jit._STAMP_NAME).read_text() == _jit._sources_digest()
    # Unchanged sources keep what numba wrote.
    index.write_bytes(b"fresh")
    _jit._drop_stale_cache()
    assert index.read_bytes() == b"fresh"
