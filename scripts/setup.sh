#!/usr/bin/env bash
# Create or refresh the project's virtual environment in .venv (safe to rerun).
# Works from any directory: it acts on the repository that holds this script.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
py=.venv/bin/python

# torch first and pinned: a CPU build of 2.13.0 lies on this machine's disk,
# while an unpinned `torch` (asked for by stable-baselines3) would download a
# CUDA build of several GB. With 2.13.0 installed, the project's range is met.
if ! "$py" -c 'import sys, torch; sys.exit(torch.__version__.split("+")[0] != "2.13.0")' 2>/dev/null; then
  "$py" -m pip install --disable-pip-version-check -q torch==2.13.0
fi
"$py" -m pip install --disable-pip-version-check -q -e ".[test]"
echo "setup: ready ($("$py" -c 'import harness; print("harness", harness.__version__)') in $(pwd)/.venv)"
