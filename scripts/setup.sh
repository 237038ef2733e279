#!/usr/bin/env bash
# Set up a fresh machine: a virtual environment in .venv with muzero, its test tools and the
# optional extras the tests cover (Ray among them, so that CI runs the Ray backend's tests).
# torch: any release >= 2.4 works; 2.13.0 is tried first because some machines carry its CPU
# build on disk, which saves a multi-gigabyte CUDA download on a CPU-only box.
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$python" -m venv .venv
pip=(.venv/bin/python -m pip --disable-pip-version-check -q)
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  "${pip[@]}" install "torch==2.13.0" || "${pip[@]}" install "torch>=2.4"
fi
"${pip[@]}" install -e ".[dev,tensorboard,atari,ray]"
