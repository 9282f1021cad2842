"""The backend conformance suite: what every physics backend must do the same way.

A backend plugin — built in or a third party's — proves itself with one command::

    harness conformance mybackend

or, from Python, :func:`run` (``harness.sim.conformance.run(["mybackend"])``). Without
names every registered backend (entry points included) is checked; this repository's own
test run does that through ``tests/backends/test_conformance.py``. Two pytest modules hold
the checks (:data:`SUITE`): :mod:`~harness.sim.conformance.checks`, a backend on its own
(units and frames, motion, sensing, cameras, bodies, doors, contacts, the vertical axis and
the ball), and :mod:`~harness.sim.conformance.parity`, the backend against the reference
backend (pymunk) in scripted scenarios from each built-in task. This package imports
neither, nor pytest: pytest, a test extra, is needed only to run them.

Every check is about a backend. Backend-free geometry and camera maths is tested in the
repository's ``tests/`` (``test_geometry.py``, ``test_camera.py``).
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

from harness.errors import UsageError

BACKENDS_ENV = "HARNESS_BACKENDS"
"""Names the backends to check (comma-separated); unset: every registered one."""
SUITE = tuple(Path(__file__).with_name(f"{m}.py") for m in ("checks", "parity"))
"""The suite's pytest modules, in the order they run."""


def selected_backends(registry) -> list[str]:
    """The backends :data:`BACKENDS_ENV` names, else every registered one (sorted)."""
    chosen = [n.strip() for n in os.environ.get(BACKENDS_ENV, "").split(",") if n.strip()]
    return chosen or sorted(registry.backends)


def run(backends: list[str] | tuple[str, ...] = (), select: str | None = None) -> int:
    """Run the suite on ``backends`` (every registered one when empty) in a pytest
    subprocess, ``select`` as its ``-k`` expression; returns pytest's exit code. A
    UsageError when pytest is not installed."""
    if importlib.util.find_spec("pytest") is None:
        raise UsageError("the conformance suite needs pytest: pip install pytest "
                         "(or the test extra: pip install 'harness-marl[test]')")
    env = dict(os.environ, **{BACKENDS_ENV: ",".join(backends)})
    extra = ["-k", select] if select else []
    return subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            *map(str, SUITE), *extra], env=env)


__all__ = ["BACKENDS_ENV", "SUITE", "run", "selected_backends"]
