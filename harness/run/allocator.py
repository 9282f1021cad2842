"""glibc's malloc set for the large, short-lived arrays a training or evaluation step makes.

A camera task's step hands torch batches of images (collective transport: 36 robots of 32 x
32 x 3 in each env copy or evaluation episode in flight) whose convolutions and activations
allocate tensors of 0.1-50 MB and free them within the step. glibc serves a block that large
with its own ``mmap`` and returns it to the kernel when freed, unless its adaptive threshold
(128 kB rising to at most 32 MiB) has risen past it, and it hands the top of the heap back to
the kernel once more than twice that threshold lies free there. Either way the next step's
tensors land on fresh pages, and every page costs a fault in the kernel: a 20-episode DQN
evaluation of ref:collective_transport-standard-pymunk-dqn-s0 (the 20 in flight at once)
spent 5 min 44 s of its 13 min in the kernel. No threshold fixes it for blocks over 32 MiB
(glibc's largest), which 20 episodes in flight make, so :func:`tune_allocator` turns the
per-block ``mmap`` off (``M_MMAP_MAX`` 0: every block from the heap) and lets the heap keep
up to :data:`TRIM_THRESHOLD` free at its top. glibc reads its own switches for these,
``MALLOC_MMAP_MAX_`` and ``MALLOC_TRIM_THRESHOLD_``, only when a process starts, so
:func:`tune_allocator` sets them with ``mallopt`` in the running process and puts them in the
environment for the processes it starts (evaluation workers, Ray). What it changes is
measured, beside the untuned peer, by ``python -m benchmarks.perf.allocator_cost`` (the speed
notes, "glibc's malloc": system time and page faults down by one to two orders of magnitude,
the same evaluations).

The cost is memory the process keeps instead of returning: blocks freed inside the heap stay
there for the next step's, and up to :data:`TRIM_THRESHOLD` free at its top (peak RSS 953 MB
against 759 MB for 20 collective-transport episodes in flight, allocator_cost).
``HARNESS_MALLOC=default`` leaves glibc as it starts; so do glibc's malloc variables
(:data:`USER_VARIABLES`) or a ``glibc.malloc`` tunable when the user has set them, and any C
library but glibc.
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
"""``mallopt`` parameters (glibc's malloc.h)."""
TRIM_THRESHOLD = 256 << 20
"""Free memory at the heap's top is returned to the kernel past this much."""
GLIBC_VARIABLES = {"MALLOC_MMAP_MAX_": 0, "MALLOC_TRIM_THRESHOLD_": TRIM_THRESHOLD}
"""What :func:`tune_allocator` sets: no block gets its own ``mmap``; the heap keeps up to
:data:`TRIM_THRESHOLD` free at its top."""
USER_VARIABLES = ("MALLOC_MMAP_MAX_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_",
                  "MALLOC_TOP_PAD_")
"""glibc's malloc variables that, set by the user, leave glibc as the user set it (so does a
``glibc.malloc`` tunable in ``GLIBC_TUNABLES``)."""
OPT_OUT = "HARNESS_MALLOC"

_tuned: bool | None = None


def tune_allocator() -> bool:
    """Set glibc's malloc as the module docstring says, in this process (once) and in the
    environment its children inherit; returns whether this process's first call set it (a
    child that inherits the variables has it from its start and gets False). See the module
    docstring for what it changes, what it costs and when it does nothing."""
    global _tuned
    if _tuned is not None:
        return _tuned
    _tuned = False
    if (os.environ.get(OPT_OUT, "").lower() == "default"
            or any(name in os.environ for name in USER_VARIABLES)
            or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", "")
            or not sys.platform.startswith("linux")):
        return False
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols: its C library among them
    except OSError:
        return False
    # glibc only (musl's mallopt does nothing)
    if not (hasattr(libc, "mallopt") and hasattr(libc, "gnu_get_libc_version")):
        return False
    mallopt = libc.mallopt
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    if not (mallopt(M_MMAP_MAX, 0) and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)):
        return False
    for name, value in GLIBC_VARIABLES.items():
        os.environ[name] = str(value)
    _tuned = True
    return True


def describe() -> str:
    """glibc's malloc settings this process runs with, as the environment carries them (where
    :func:`tune_allocator` set them, or they came from the process's start): for a log line."""
    found = [f"{name}={os.environ[name]}" for name in USER_VARIABLES if name in os.environ]
    return ", ".join(found) or "glibc's defaults"
