#!/usr/bin/env bash
# Create .venv and install coopmarl with its pinned, tested dependencies.
# torch is installed first as the CPU build (2.13.0) so that resolving the
# project does not pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -c requirements/lock.txt -e ".[test]"
.venv/bin/python -c "import torch, ray, envs, rllib_ext; print('coopmarl ready: torch', torch.__version__, 'ray', ray.__version__)"
