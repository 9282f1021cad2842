"""Runs of the command line in processes of their own, with the toy plugins, so a test can
signal or kill them at a chosen moment (shared by test_resume.py and test_faults.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

DRIVER = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
import toy_task
from harness import plugins
from harness.cli import main
sys.exit(main(sys.argv[1:], plugins=plugins.build(builtin=(), entry_points=False,
                                                  extra=[("toy", toy_task)])))
"""


def _start(tmp_path, results, *argv) -> subprocess.Popen:
    """``harness run ...`` with the toy plugins in a process of its own."""
    driver = tmp_path / "toy_harness.py"
    if not driver.exists():  # once: a process starting meanwhile must not read it half-written
        driver.write_text(DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(driver), "run", *argv, "--results", str(results)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _wait_for(proc: subprocess.Popen, ready, what: str, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while True:
        found = ready()
        if found:
            return found
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended before {what}: exit {proc.returncode}\n{out}\n{err}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)


def _run_dir(results: Path) -> Path | None:
    found = list(results.glob("runs/*/config.json"))
    return found[0].parent if found else None
