"""glibc's malloc set for the large, short-lived arrays a training or evaluation step makes.

A camera task's step hands torch batches of images (collective transport: 4 copies x 36
robots of 32 x 32 x 3) whose convolutions and activations allocate tensors of 0.1-20 MB
and free them within the step. glibc serves a block that large with its own ``mmap`` and
returns it to the kernel when freed, unless its adaptive threshold has risen past it; and
it hands the top of the heap back to the kernel once more than its trim threshold (twice
that threshold) lies free there. Either way the next step's tensors land on fresh pages,
and every page costs a fault in the kernel: a DQN evaluation on collective transport (4
episodes at once) took 11.8 M page faults and 27 s of system time in 124 s; with the two
thresholds fixed high (below) 0.12 M and 0.9 s, the same food-nest distances, about a fifth
less wall time (``python -m benchmarks.perf.allocator_cost`` measures it beside an untuned
peer). glibc's own switches, ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_``,
are read only when a process starts, so :func:`tune_allocator` sets the same two with
``mallopt`` in the running process and puts them in the environment for the processes it
starts (evaluation workers, Ray).

The cost is memory the process keeps instead of returning: up to :data:`TRIM_THRESHOLD`
free at the heap's top, never more than the process has used at once (the evaluation
above peaked at 579 MB either way). ``HARNESS_MALLOC=default`` leaves glibc as it is; so do
the two glibc variables when already set (they are the user's own), and any C library
without ``mallopt`` (macOS, musl).
"""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
"""``mallopt`` parameters (glibc's malloc.h)."""
MMAP_THRESHOLD = 32 << 20
"""Blocks from this size up get their own ``mmap`` (glibc's largest allowed value on 64-bit;
its adaptive threshold starts at 128 kB and stops rising there too)."""
TRIM_THRESHOLD = 256 << 20
"""Free memory at the heap's top is returned to the kernel past this much."""
GLIBC_VARIABLES = {"MALLOC_MMAP_THRESHOLD_": MMAP_THRESHOLD, "MALLOC_TRIM_THRESHOLD_": TRIM_THRESHOLD}
OPT_OUT = "HARNESS_MALLOC"

_tuned: bool | None = None


def tune_allocator() -> bool:
    """Fix glibc's mmap and trim thresholds in this process (once) and in the environment
    its children inherit; returns whether this process's first call set them (a child that
    inherits the variables has them from its start and gets False). See the module docstring
    for what it changes, what it costs and when it does nothing."""
    global _tuned
    if _tuned is not None:
        return _tuned
    _tuned = False
    if (os.environ.get(OPT_OUT, "").lower() == "default"
            or any(name in os.environ for name in GLIBC_VARIABLES)
            or not sys.platform.startswith("linux")):
        return False
    try:
        libc = ctypes.CDLL(None)  # the process's own symbols: its C library among them
        mallopt = libc.mallopt
        gnu = libc.gnu_get_libc_version  # glibc only: musl's mallopt does nothing
    except (OSError, AttributeError):
        return False
    del gnu
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    if not (mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)):
        return False
    for name, value in GLIBC_VARIABLES.items():
        os.environ[name] = str(value)
    _tuned = True
    return True
