"""Runs the backend conformance suite (harness/sim/conformance/) on every registered backend.

A third-party backend runs the same checks on itself with
``harness conformance NAME`` (see harness/sim/conformance/__init__.py).
"""

from harness.sim.conformance.checks import *  # noqa: F401,F403  (the fixture and the checks)
from harness.sim.conformance.parity import *  # noqa: F401,F403  (the parity checks)
