#!/usr/bin/env bash
# Creates .venv (if missing) and installs tbi-env with its RL and dev extras.
# torch is installed first as torch==2.13.0 (a CPU build) when it is missing, so that the
# "rl" extra never pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
PY=.venv/bin/python
$PY -m pip install --quiet --upgrade pip
if ! $PY -c "import torch" >/dev/null 2>&1; then
  $PY -m pip install --quiet torch==2.13.0
fi
$PY -m pip install --quiet -e ".[rl,dev]"
