"""The PUCT kernel compiles without reference counting in its loops (see `muzero.search._jit`).

numba drops its reference-count operations only when its pruning pass sees through the kernel's
control flow; a harmless-looking edit can bring them back as atomic operations in the innermost
loop and halve the search speed, with every other test still green. numba will not show the LLVM
of a cached kernel, so this compiles a fresh copy in a subprocess with an empty cache directory.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

PROBE = """
import re
import numpy as np
from muzero.config import SearchConfig
from muzero.search import RecurrentInference, RootInference, puct_search
from muzero.search.puct import puct_simulate

def recurrent_fn(parent, action, new_node):
    return RecurrentInference(np.zeros(2, np.float32), np.zeros(2, np.float32),
                              np.zeros((2, 3), np.float32))

puct_search(RootInference(np.zeros(2, np.float32), np.zeros((2, 3), np.float32)), recurrent_fn,
            np.ones((2, 3), bool), SearchConfig(num_simulations=3), discount=1.0,
            two_player=False, rng=np.random.default_rng(0))
(signature,) = puct_simulate.signatures
llvm = puct_simulate.inspect_llvm(signature)
body = re.split(r"\\ndefine ", llvm)[1]  # the kernel itself, before its Python wrapper
print("NRT_INCREF", body.count("@NRT_incref"), "NRT_DECREF", body.count("@NRT_decref"))
"""


def test_puct_kernel_has_no_reference_counting(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=root, env=env, capture_output=True, text=True, check=True
    ).stdout
    counts = re.search(r"NRT_INCREF (\d+) NRT_DECREF (\d+)", out)
    assert counts is not None, out
    assert counts.groups() == ("0", "0"), (
        "puct_simulate now increments/decrements array reference counts; keep array-taking "
        "helpers called from the kernel itself and avoid allocating inside it"
    )
