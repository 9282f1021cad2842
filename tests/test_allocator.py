"""harness/run/allocator.py: glibc's per-block mmap off and its trim threshold, set in the
running process.

Each case runs in a fresh interpreter (the settings are process-wide and read at start),
asks glibc itself (mallinfo2: blocks of their own mmap, the heap's size) what happened to
blocks malloc'd and freed through ctypes, and so sees the settings rather than their timing.
"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _glibc() -> bool:
    try:
        libc = ctypes.CDLL(None)
        return hasattr(libc, "gnu_get_libc_version") and hasattr(libc, "mallinfo2")
    except OSError:
        return False


needs_glibc = pytest.mark.skipif(not (sys.platform.startswith("linux") and _glibc()),
                                 reason="glibc's malloc (with mallinfo2) only")

PROBE = textwrap.dedent("""
    import ctypes, json, os
    from harness.run.allocator import describe, tune_allocator

    class Info(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
            "uordblks", "fordblks", "keepcost")]

    libc = ctypes.CDLL(None)
    libc.mallinfo2.restype = Info
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    tuned = [tune_allocator(), tune_allocator()]
    own_mmap = []
    for size in (20 << 20, 48 << 20):    # a camera batch's tensors: below and above 32 MiB
        before = libc.mallinfo2()
        block = libc.malloc(size)
        ctypes.memset(block, 1, size)
        own_mmap.append(libc.mallinfo2().hblks - before.hblks)
        libc.free(block)
    size = 20 << 20
    blocks = [libc.malloc(size) for _ in range(5)]
    for b in blocks:
        ctypes.memset(b, 1, size)
    for b in reversed(blocks):
        libc.free(b)
    print(json.dumps({"tuned": tuned, "own_mmap": own_mmap, "described": describe(),
                      "heap_after_free": libc.mallinfo2().arena,
                      "env": {k: os.environ.get(k) for k in
                              ("MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_")}}))
""")


def _probe(**env_changes: str | None) -> dict:
    from harness.run.allocator import OPT_OUT, USER_VARIABLES

    env = {k: v for k, v in os.environ.items()
           if k not in (*USER_VARIABLES, OPT_OUT, "GLIBC_TUNABLES")}
    env.update({k: v for k, v in env_changes.items() if v is not None})
    done = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=REPO, capture_output=True,
                          text=True, timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@needs_glibc
def test_tuned_process_keeps_large_blocks_on_the_heap():
    got = _probe()
    assert got["tuned"] == [True, True]
    assert got["own_mmap"] == [0, 0], "a 20 or 48 MB block got its own mmap"
    # five 20 MB blocks freed stay in the heap for the next step (trim threshold 256 MB)
    assert got["heap_after_free"] >= 100 << 20
    from harness.run.allocator import TRIM_THRESHOLD

    assert got["env"] == {"MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD)}
    assert got["described"] == f"MALLOC_MMAP_MAX_=0, MALLOC_TRIM_THRESHOLD_={TRIM_THRESHOLD}"


@needs_glibc
def test_opt_out_leaves_glibc_as_it_starts():
    got = _probe(HARNESS_MALLOC="default")
    assert got["tuned"] == [False, False]
    assert got["env"] == {"MALLOC_MMAP_MAX_": None, "MALLOC_TRIM_THRESHOLD_": None}
    assert got["described"] == "glibc's defaults"
    # glibc's own start: a first block this large gets its own mmap (threshold 128 kB, and
    # above 32 MiB always), so the tuned case above is the settings at work
    assert got["own_mmap"] == [1, 1]
    assert got["heap_after_free"] < 100 << 20


@needs_glibc
def test_the_users_own_glibc_variables_win():
    got = _probe(MALLOC_TRIM_THRESHOLD_="131072")
    assert got["tuned"] == [False, False]
    assert got["env"] == {"MALLOC_MMAP_MAX_": None, "MALLOC_TRIM_THRESHOLD_": "131072"}
    assert got["own_mmap"] == [1, 1]


@needs_glibc
def test_a_glibc_malloc_tunable_wins_too():
    got = _probe(GLIBC_TUNABLES="glibc.malloc.trim_threshold=131072")
    assert got["tuned"] == [False, False]
    assert got["own_mmap"] == [1, 1]
