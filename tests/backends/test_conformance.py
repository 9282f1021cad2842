"""Runs the backend conformance suite (harness/sim/conformance.py) on every registered backend.

A third-party backend runs the same checks on itself with
``harness conformance NAME`` (see harness/sim/conformance.py).
"""

from harness.sim.conformance import *  # noqa: F401,F403  (the fixture and the checks)
