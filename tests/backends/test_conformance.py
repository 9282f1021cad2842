"""Runs the backend conformance suite (harness/conformance.py) on every registered backend.

A third-party backend runs the same checks on itself with
``harness conformance NAME`` (see harness/conformance.py).
"""

from harness.conformance import *  # noqa: F401,F403  (the fixture and the checks)
