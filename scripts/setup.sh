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
# The test extras, Ray (the optional extra `ray`) for tests/test_ray.py, and numba (the
# extra `fast`) for the compiled ray casts: about 135 MB of wheels, under a minute where the
# network is fast. Where one cannot be installed (no network, no wheel for this platform),
# the rest is installed and the tests that need it skip.
if ! "$py" -m pip install --disable-pip-version-check -q -e ".[test,ray,fast]"; then
  echo "setup: could not install the 'ray' and 'fast' extras together; trying each alone"
  "$py" -m pip install --disable-pip-version-check -q -e ".[test]"
  "$py" -m pip install --disable-pip-version-check -q -e ".[test,ray]" \
    || echo "setup: could not install the 'ray' extra; tests/test_ray.py will skip"
  "$py" -m pip install --disable-pip-version-check -q -e ".[test,fast]" \
    || echo "setup: could not install the 'fast' extra (numba); the compiled ray-cast tests will skip"
fi

# Headless Chromium for the report's browser test (tests/test_report.py), from Debian's
# packages; only where it is missing and apt can be used (as root, or by sudo without a
# password). Elsewhere nothing happens and that one test skips, saying why.
if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt=(apt-get); elif sudo -n true 2>/dev/null; then apt=(sudo -n apt-get); else apt=(); fi
  if [ "${#apt[@]}" -gt 0 ]; then
    { "${apt[@]}" update -qq && DEBIAN_FRONTEND=noninteractive "${apt[@]}" install -y -qq \
        --no-install-recommends chromium fonts-dejavu-core; } >/dev/null 2>&1 \
      || echo "setup: could not install chromium; the report's browser test will skip"
  fi
fi
echo "setup: ready ($("$py" -c 'import harness; print("harness", harness.__version__)') in $(pwd)/.venv)"
