#!/usr/bin/env bash
# Creates the virtual environment with the peer tools used by the benchmarks
# (scipy, libigl, potpourri3d, pyfmaps from PyPI). Idempotent.
# Location: $SHAPECORR_PEERS_VENV, default .venv-peers in the repository root.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${SHAPECORR_PEERS_VENV:-$root/.venv-peers}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c "import numpy, scipy, igl, potpourri3d, pyFM" 2>/dev/null; then
  "$venv/bin/pip" install -q numpy scipy libigl potpourri3d pyfmaps
fi
echo "$venv"
