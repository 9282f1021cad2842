"""Run inputs with domains: refused at resolve (exit 2, nothing written), and a stop during
set-up acted on within seconds."""

from __future__ import annotations

import signal
import time

import pytest

from harness.run.lifecycle import SETUP_GRACE_S
from procs import _run_dir, _start, _wait_for


@pytest.mark.parametrize("argv, says", [
    (["--seed", "99999999999999999999"], "argument --seed: 99999999999999999999; expected"),
    (["--seed", "4294967296"], "expected an integer in [0, 2,147,483,647]"),
    (["--seed", "-1"], "argument --seed: -1; expected"),
    (["--steps", "99999999999999999999"], "bad value for 'steps'"),
    (["--set", "run.checkpoint_every=0"], "bad value for 'run.checkpoint_every'"),
    (["--set", "run.n_envs=100000"], "expected an integer in [1, 1024]"),
    (["--set", "run.eval_seed=4294967296"], "bad value for 'run.eval_seed'"),
])
def test_out_of_domain_run_inputs_are_refused_with_nothing_written(argv, says, toy_cli, results,
                                                                   capsys):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_learner", *argv) == 2
    assert says in capsys.readouterr().err
    assert not results.exists() or not any(results.rglob("*"))


@pytest.mark.parametrize("algo, sets, says", [
    ("ppo", ["ppo.batch_size=4096", "ppo.buffer_size=2048"],
     "bad value for ppo.batch_size: 4096; expected at most ppo.buffer_size (2048)"),
    ("dqn", ["dqn.batch_size=64", "dqn.buffer_size=32"],
     "bad value for dqn.batch_size: 64; expected at most dqn.buffer_size (32)"),
    ("ppo", ["ppo.buffer_size=99999999"], "expected an integer in [1, 1,048,576]"),
])
def test_a_batch_larger_than_its_buffer_is_refused(algo, sets, says, tmp_path, capsys):
    from harness.cli import main

    argv = ["run", "--task", "key_to_door", "--algo", algo, "--results", str(tmp_path / "r")]
    assert main(argv + [a for s in sets for a in ("--set", s)]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_stop_during_set_up_is_acted_on_within_seconds(tmp_path, results):
    proc = _start(tmp_path, results, "--task", "toy_walk", "--algo", "toy_learner",
                  "--steps", "1000", "--set", "toy_learner.setup_sleep=120",
                  "--set", "run.progress=false")
    run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started")
    _wait_for(proc, lambda: (run_dir / "log.txt").exists()
              and "threads per process" in (run_dir / "log.txt").read_text(), "the set-up")
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert time.monotonic() - sent < SETUP_GRACE_S + 5  # not the 120 s of the set-up
    assert proc.returncode == 130, err
    assert "still setting up" in err and "resume with: harness run --resume" in err
