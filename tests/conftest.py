"""Shared fixtures: the toy plugins registered explicitly, and a fresh results directory."""

from __future__ import annotations

import os

# Tests train tiny networks: one torch/BLAS thread is many times faster than two
# competing for this machine's two cores (396 s vs 13 s for the PPO learning check).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest  # noqa: E402

import toy_task  # noqa: E402
from harness import plugins  # noqa: E402


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tests train tiny networks: torch's intra-op threads cost more than they give on a busy
    2-core machine (LayerNorm and softmax on a 4 x 8 tensor took milliseconds). Restored after."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(autouse=True)
def no_reference_results(tmp_path_factory, monkeypatch):
    """The repository's reference/ is left out of every test (each leaderboard read and each
    rating would verify all of it, and its contents change with the campaign): tests of
    reference results point $HARNESS_REFERENCE at archives of their own."""
    monkeypatch.setenv("HARNESS_REFERENCE", str(tmp_path_factory.mktemp("no-reference")))


@pytest.fixture
def toy_plugins():
    """(plugin manager, registry) holding only the toy task, backend and algorithms."""
    return plugins.build(builtin=(), entry_points=False, extra=[("toy", toy_task)])


@pytest.fixture
def results(tmp_path, monkeypatch):
    """An empty results directory; $HARNESS_RESULTS points elsewhere so tests never use ./results."""
    monkeypatch.setenv("HARNESS_RESULTS", str(tmp_path / "env-results"))
    return tmp_path / "results"


@pytest.fixture
def toy_cli(toy_plugins, results):
    """Call the command line with the toy plugins: ``toy_cli("run", "--task", ...)`` -> exit code."""
    from harness.cli import main

    def call(*argv, results_dir=results):
        argv = list(argv)
        if argv and argv[0] in ("run", "leaderboard", "report", "eval", "render") and "--results" not in argv:
            argv += ["--results", str(results_dir)]
        return main(argv, plugins=toy_plugins)

    return call
