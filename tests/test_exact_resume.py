"""A resumed run is the run it would have been (issue #29): checkpoints at update boundaries.

Every trainer (ppo with both impls, dqn, dne, ppo_gail, hil; hrl in a shorter test) is run
on the same seed straight through, and interrupted: stopped by SIGINT mid-rollout (its
checkpoint is its last update's), resumed, stopped again by SIGINT in its final evaluation
(its budget met), resumed to the end through the command line; aborted outright after its
first checkpoint (a second Ctrl-C saves nothing: on disk is what a kill -9 leaves, the
checkpoint and the rows written after it), resumed; killed by SIGKILL in a process of its
own; aborted with two checkpoints and its latest damaged (the load fails, the resume takes
the previous one). On tasks whose copies pickle exactly (``pickles_exactly``, the toy tasks
below) every one of them gives the straight run's metric rows, stored curves, final policy
and evaluation, bit for bit. On a task that does not say so the episodes in flight at the
checkpoint start again: the per-rollout rows still fall on the straight run's steps, as
many of them, and the run ends on the same step.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from harness import hookimpl
from harness import run as runner
from harness.config import option
from harness.run import lifecycle
from leaderboard.store import Store
from procs import REPO, _run_dir, _wait_for
from toy_task import KeyCorridor, ToyTug, ToyWalk, ToyWalkConfig

TESTS = Path(__file__).resolve().parent


class ExactWalk(ToyWalk):
    """ToyWalk, whose state is plain Python: a pickled copy mid-episode walks on exactly."""

    name = "exact_walk"
    pickles_exactly = True


class ExactTug(ToyTug):
    """ToyTug with what ppo_gail reads of a task to train its expert (``cfg``, ``variant``,
    ``backend_cls``), pickling exactly."""

    name = "exact_tug"
    pickles_exactly = True

    def __init__(self, backend=None, variant="default", config=None, backend_config=None,
                 render_mode=None):
        super().__init__(backend, variant, config, backend_config, render_mode)
        self.cfg, self.variant, self.backend_cls = self.config, variant, backend


class ExactCorridor(KeyCorridor):
    name = "exact_corridor"
    pickles_exactly = True


@dataclass
class SlowWalkConfig(ToyWalkConfig):
    step_sleep: float = option(0.0, "Seconds to sleep per step: a run slow enough to kill on time.")


class SlowExactWalk(ExactWalk):
    name = "slow_exact_walk"
    Config = SlowWalkConfig

    def step(self, actions):
        time.sleep(self.config.step_sleep)
        return super().step(actions)


class ExactPlugin:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        for task in (ExactWalk, SlowExactWalk, ExactTug, ExactCorridor, KeyCorridor):
            registry.add_task(task)


BUILTIN = ("plugins.random_policy", "plugins.heuristic", "plugins.ppo", "plugins.dqn", "plugins.dne",
           "plugins.ppo_gail", "plugins.hierarchical")


def exact_plugins():
    import toy_task
    from harness import plugins

    return plugins.build(builtin=BUILTIN, entry_points=False,
                         extra=[("toy", toy_task), ("exact", ExactPlugin)])


@pytest.fixture(scope="module")
def exact():
    return exact_plugins()


@pytest.fixture(autouse=True)
def exact_registry(exact, monkeypatch):
    """The process-wide registry is this module's: hrl acting after a load (no run context
    then) finds its sub-controllers' task and algorithm there."""
    from harness import plugins

    monkeypatch.setattr(plugins, "get", lambda refresh=False: exact)


RUN = ["run.n_envs=4", "run.eval_episodes=4", "run.progress=false", "run.rating_games=0"]
PPO = ["ppo.buffer_size=600", "ppo.batch_size=100", "ppo.hidden_units=16", "ppo.n_epochs=2"]
"""Rollouts of 600 agent-steps (8 sub-envs x 75): updates at 600, 1200, ... 4200, off the
2,048-step checkpoint grid, so the first checkpoint is at 2,400."""
CASES = {
    "ppo": ("exact_walk", "ppo", PPO),
    "ppo_lean": ("exact_walk", "ppo", PPO + ["ppo.impl=lean"]),
    "dqn": ("exact_walk", "dqn", ["dqn.learning_starts=256", "dqn.buffer_size=5000", "dqn.hidden_units=16",
                                  "dqn.target_update_interval=400", "dqn.train_freq=4",
                                  "dqn.save_replay_buffer=true"]),
    "dne": ("exact_walk", "dne", ["dne.population_size=4", "dne.workers=1", "dne.hidden_units=8",
                                  "dne.progress=false"]),
    "ppo_gail": ("exact_tug", "ppo_gail", PPO + ["gail.hidden_units=16", "gail.expert_steps=600",
                                                 "gail.demo_episodes=2", "ppo.selfplay_swap_steps=500",
                                                 "ppo.selfplay_save_steps=1000"]),
    "hil": ("exact_corridor", "hil", PPO + ["gail.hidden_units=16", "hier.subcontroller_steps=600",
                                            "gail.demo_episodes=2"]),
}
STEPS, EVERY = 4096, 2048
GRID = {"ppo": 600, "ppo_lean": 600, "dqn": 32, "dne": None, "ppo_gail": 600, "hil": 600}
"""Agent-steps between two update boundaries (DQN: train_freq 4 vec steps of 8 sub-envs;
DNE: generations vary)."""


def spec(case: str, task: str | None = None, every: int = EVERY):
    name, algo, sets = CASES[case]
    return runner.RunSpec.from_sources(task=task or name, algo=algo, steps=STEPS, seed=1,
                                       sets=RUN + sets + [f"run.checkpoint_every={every}"])


def rows(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def stored(results: Path, run_id: str) -> list[tuple[str, int, float]]:
    with Store(results / "leaderboard.sqlite") as store:
        return [(key, step, value) for key in store.metric_keys(run_id)
                for step, value in store.metric_series(run_id, key)]


def evaluation(run_dir: Path) -> dict:
    data = json.loads((run_dir / "eval.json").read_text())
    data.pop("run_id")
    return data


def policy_bytes(run_dir: Path) -> dict[str, bytes]:
    """The final policy's weights, byte for byte (model.zip's members but its metadata)."""
    final = run_dir / "final"
    if (final / "model.zip").exists():
        with zipfile.ZipFile(final / "model.zip") as z:
            return {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}
    name = "lean_ppo.pt" if (final / "lean_ppo.pt").exists() else "population.npz"
    if name == "population.npz":
        import numpy as np

        with np.load(final / name) as data:
            return {k: data[k].tobytes() for k in ("chains", "chain_lengths", "fitness")}
    import torch

    state = torch.load(io_of((final / name).read_bytes()), weights_only=False)
    inner = torch.load(io_of(state["payload"]), weights_only=False)
    return {k: json.dumps({n: v.tolist() for n, v in inner[k].items()}).encode()
            for k in ("actor", "critic")}


def io_of(raw: bytes):
    import io

    return io.BytesIO(raw)


_CLEAN: dict[tuple[str, str | None], runner.RunResult] = {}


@pytest.fixture(scope="module")
def clean(exact, tmp_path_factory):
    """The straight run of a case (made once per module)."""
    pm, registry = exact

    def get(case: str, task: str | None = None) -> runner.RunResult:
        if (case, task) not in _CLEAN:
            out = runner.run(spec(case, task), results=tmp_path_factory.mktemp(f"clean-{case}"),
                             pm=pm, registry=registry)
            assert out.status == "finished", out.record.get("error")
            _CLEAN[case, task] = out
        return _CLEAN[case, task]

    return get


@contextmanager
def interfering(algo: str, at: int, how: str):
    """Meanwhile, at the first progress report at or past agent-step ``at`` of the ``algo`` run
    (not of its stages): send this process SIGINT (``sigint``), or abort at once, saving
    nothing (``abort``: the state a kill -9 leaves)."""
    real = lifecycle._Context.progress
    done = []

    def progress(self, step):
        real(self, step)
        if not done and self._resolved.algo == algo and step >= at:
            done.append(step)
            if how == "abort":
                raise KeyboardInterrupt
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(lifecycle._Context, "progress", progress)
        yield


@contextmanager
def interrupting_evaluation(algo: str):
    """Meanwhile, SIGINT as the ``algo`` run's final evaluation starts (once)."""
    real = lifecycle.evaluate
    done = []

    def evaluate(algorithm, *args, **kwargs):
        if not done and algorithm.name == algo:
            done.append(True)
            os.kill(os.getpid(), signal.SIGINT)
        return real(algorithm, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(lifecycle, "evaluate", evaluate)
        yield


def main_run(results: Path, algo: str) -> dict:
    with Store(results / "leaderboard.sqlite") as store:
        [record] = [r for r in store.runs() if r["algo"] == algo and not r.get("parent_run")]
    return record


def checkpoint_steps(checkpoint: Path) -> int:
    if (checkpoint / "lean_ppo.pt").exists():  # ppo.impl=lean keeps all in one file
        import torch

        outer = torch.load(checkpoint / "lean_ppo.pt", weights_only=False)
        return torch.load(io_of(outer["payload"]), weights_only=False)["continuation"]["steps_done"]
    return json.loads((checkpoint / "state.json").read_text())["steps_done"]


def latest_steps(run_dir: Path) -> int:
    return checkpoint_steps(run_dir / "checkpoints" / "latest")


def assert_same_run(results: Path, run_id: str, straight: runner.RunResult) -> None:
    run_dir = results / "runs" / run_id
    assert rows(run_dir) == rows(straight.run_dir)
    assert stored(results, run_id) == stored(straight.run_dir.parent.parent, straight.run_id)
    assert evaluation(run_dir) == evaluation(straight.run_dir)
    assert policy_bytes(run_dir) == policy_bytes(straight.run_dir)
    with Store(results / "leaderboard.sqlite") as store:
        assert store.get_run(run_id)["steps_done"] == straight.record["steps_done"]


@pytest.mark.parametrize("case", list(CASES))
def test_stopped_mid_rollout_and_in_its_evaluation_it_resumes_as_the_straight_run(
        case, exact, clean, tmp_path, capsys):
    from harness.cli import main

    straight = clean(case)
    name, algo, sets = CASES[case]
    results = tmp_path / "r"
    argv = ["run", "--task", name, "--algo", algo, "--seed", "1", "--steps", str(STEPS),
            "--set", f"run.checkpoint_every={EVERY}", "--results", str(results)]
    argv += [a for s in RUN + sets for a in ("--set", s)]
    with interfering(algo, 2800, "sigint"):
        assert main(argv, plugins=exact) == 130
    record = main_run(results, algo)
    run_dir = results / "runs" / record["run_id"]
    # what is recorded and saved is an update boundary, not the steps counted past it: PPO's
    # last before 2800 (the rollout under way dropped); DQN's next (its replay buffer holds
    # the rollout's steps: the update comes first); DNE's generation ended at or past 2800
    assert record["status"] == "interrupted" and record["steps_done"] == latest_steps(run_dir)
    if GRID[case] is not None:
        assert abs(record["steps_done"] - 2800) < GRID[case] and record["steps_done"] % GRID[case] == 0
        if case != "dqn":
            assert rows(run_dir)[-1]["step"] > record["steps_done"]  # rows past it, dropped on resume

    with interrupting_evaluation(algo):
        assert main(["run", "--resume", record["run_id"], "--results", str(results)], plugins=exact) == 130
    record = main_run(results, algo)
    assert record["status"] == "interrupted" and record["steps_done"] == straight.record["steps_done"]
    assert main(["run", "--resume", record["run_id"], "--results", str(results)], plugins=exact) == 0
    assert "finished" in capsys.readouterr().out
    assert_same_run(results, record["run_id"], straight)


@pytest.mark.parametrize("case", list(CASES))
def test_aborted_after_its_first_checkpoint_it_resumes_as_the_straight_run(
        case, exact, clean, tmp_path):
    straight = clean(case)
    _, algo, _ = CASES[case]
    pm, registry = exact
    results = tmp_path / "r"
    with interfering(algo, 3300, "abort"):
        first = runner.run(spec(case), results=results, pm=pm, registry=registry)
    assert first.status == "interrupted"
    at = latest_steps(first.run_dir)
    assert EVERY <= at < 3300 and rows(first.run_dir)[-1]["step"] > at
    again = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert again.status == "finished", again.record.get("error")
    log = (first.run_dir / "log.txt").read_text()
    assert f"loaded checkpoint {first.run_dir / 'checkpoints' / 'latest'} ({at:,} agent-steps)" in log
    assert_same_run(results, first.run_id, straight)


def test_hrl_stopped_mid_rollout_and_in_its_evaluation_resumes_as_the_straight_run(exact, tmp_path):
    """hrl's switching copies pickle with their inner task, the frozen sub-controllers by
    reference; resumed with its budget met, it saves and evaluates without training. (The
    second run uses the first one's sub-controller stages, the same runs.)"""
    pm, registry = exact
    results = tmp_path / "r"

    def hrl(subcontrollers=""):
        return runner.RunSpec.from_sources(
            task="exact_corridor", algo="hrl", steps=1200, seed=1, sets=RUN + PPO + [
                "hier.subcontroller_steps=600", "hier.option_steps=2", "run.checkpoint_every=500",
                f"hier.subcontrollers={subcontrollers}"])

    straight = runner.run(hrl(), results=results, pm=pm, registry=registry)
    assert straight.status == "finished", straight.record.get("error")
    with Store(results / "leaderboard.sqlite") as store:
        stages = ",".join(s["run_id"] for s in store.stages(straight.run_id))
    with interfering("hrl", 900, "sigint"):
        first = runner.run(hrl(stages), results=results, pm=pm, registry=registry)
    assert first.status == "interrupted" and first.record["steps_done"] == latest_steps(first.run_dir) == 600
    with interrupting_evaluation("hrl"):
        second = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert second.status == "interrupted" and second.record["steps_done"] == 1200
    third = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert third.status == "finished", third.record.get("error")
    assert_same_run(results, first.run_id, straight)


# --- where the copies do not pickle: the grid of updates is kept ------------------------------

@pytest.mark.parametrize("case", ["ppo", "ppo_lean"])
def test_where_the_copies_do_not_pickle_the_updates_keep_their_steps(case, exact, clean, tmp_path):
    """toy_walk does not say ``pickles_exactly``: the episodes in flight at the checkpoint
    start again, so episode rows and what is learned after it differ; the per-rollout rows
    fall on the same agent-steps, as many of them, and the run ends where the straight one does."""
    straight = clean(case, task="toy_walk")
    _, algo, _ = CASES[case]
    pm, registry = exact
    results = tmp_path / "r"
    with interfering(algo, 3300, "abort"):
        first = runner.run(spec(case, task="toy_walk"), results=results, pm=pm, registry=registry)
    at = latest_steps(first.run_dir)
    assert first.status == "interrupted" and at == 2400
    again = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert again.status == "finished", again.record.get("error")

    def updates(run_dir):
        return [r["step"] for r in rows(run_dir) if "reward_per_agent_step" in r]

    assert updates(first.run_dir) == updates(straight.run_dir) == list(range(600, 4201, 600))
    assert again.record["steps_done"] == straight.record["steps_done"] == 4200
    mine, theirs = rows(first.run_dir), rows(straight.run_dir)
    assert [r for r in mine if r["step"] <= at] == [r for r in theirs if r["step"] <= at]
    assert [r for r in mine if r["step"] > at] != [r for r in theirs if r["step"] > at]


# --- a damaged latest checkpoint fails its load, and the resume falls back ---------------------

def flip(path: Path) -> None:
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x20  # same size: only a digest or a CRC can tell
    path.write_bytes(bytes(raw))


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def tamper_continuation(path: Path) -> None:
    """A digit of the saved numpy state changed, the JSON still valid."""
    state = json.loads(path.read_text())
    state["continuation"]["random"]["numpy"]["state"]["pos"] ^= 1
    path.write_text(json.dumps(state))


DAMAGES = {
    "ppo": [("model.zip", flip), ("model.zip", truncate), ("state.json", tamper_continuation)],
    "ppo_lean": [("lean_ppo.pt", flip)],
    "dqn": [("replay_buffer.pkl.gz", flip)],
    "dne": [("population.npz", flip)],
    "ppo_gail": [("selfplay_snapshots.pt", flip)],
}


@pytest.mark.parametrize("case", list(DAMAGES))
def test_a_damaged_latest_checkpoint_fails_to_load_and_the_previous_one_is_resumed(
        case, exact, clean, tmp_path):
    """Aborted (no manifest on latest, as after a kill -9) with two checkpoints, each of the
    checkpoint's files damaged in turn: the load fails, the resume goes on from previous,
    and the run is still the straight one (checkpoints every 1,000 agent-steps here, 2,048
    there: when checkpoints are taken changes nothing of the run)."""
    import shutil

    straight = clean(case)
    _, algo, _ = CASES[case]
    pm, registry = exact
    results = tmp_path / "r"
    with interfering(algo, 2900, "abort"):
        first = runner.run(spec(case, every=1000), results=results, pm=pm, registry=registry)
    latest = first.run_dir / "checkpoints" / "latest"
    previous = first.run_dir / "checkpoints" / "previous"
    assert first.status == "interrupted" and not (latest / "manifest.json").exists()
    assert 1000 <= checkpoint_steps(previous) < latest_steps(first.run_dir)
    for name, damage in DAMAGES[case]:
        copy = tmp_path / f"{name}-{damage.__name__}"
        shutil.copytree(results, copy)
        run_dir = copy / "runs" / first.run_id
        damage(run_dir / "checkpoints" / "latest" / name)
        again = runner.resume(first.run_id, results=copy, pm=pm, registry=registry)
        assert again.status == "finished", (name, damage, again.record.get("error"))
        log = (run_dir / "log.txt").read_text()
        assert f"checkpoint {run_dir / 'checkpoints' / 'latest'} is not usable" in log, (name, log)
        assert "resuming from the previous checkpoint" in log
        assert_same_run(copy, first.run_id, straight)


# --- a real process, killed outright ---------------------------------------------------------

DRIVER = f"""
import sys
sys.path.insert(0, {str(TESTS)!r})
import test_exact_resume
from harness.cli import main
sys.exit(main(sys.argv[1:], plugins=test_exact_resume.exact_plugins()))
"""


def test_killed_after_its_first_checkpoint_it_resumes_as_the_straight_run(exact, clean, tmp_path):
    """``harness run`` in a process of its own, SIGKILLed once it has reported past its first
    checkpoint; resumed here, its rows, curves, policy and evaluation are the straight run's."""
    straight = clean("ppo")
    pm, registry = exact
    results = tmp_path / "r"
    driver = tmp_path / "exact_harness.py"
    driver.write_text(DRIVER)
    _, algo, sets = CASES["ppo"]
    argv = [sys.executable, str(driver), "run", "--task", "slow_exact_walk", "--algo", algo,
            "--seed", "1", "--steps", str(STEPS), "--set", f"run.checkpoint_every={EVERY}",
            "--set", "task.step_sleep=0.001", "--results", str(results)]
    argv += [a for s in RUN + sets for a in ("--set", s)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(argv, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        run_dir = _wait_for(proc, lambda: _run_dir(results), "the run started", timeout=120)

        def reported_past_a_checkpoint():
            state = run_dir / "checkpoints" / "latest" / "state.json"
            try:
                at = json.loads(state.read_text())["steps_done"]
                lines = (run_dir / "metrics.jsonl").read_text().splitlines()[:-1]  # the last may be torn
            except (OSError, ValueError):
                return False
            return any(json.loads(line)["step"] > at for line in lines)

        _wait_for(proc, reported_past_a_checkpoint, "a report past the first checkpoint", timeout=120)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert latest_steps(run_dir) == 2400  # the first update at or past 2,048
    again = runner.resume(run_dir.name, results=results, pm=pm, registry=registry)
    assert again.status == "finished", again.record.get("error")
    assert_same_run(results, run_dir.name, straight)


@pytest.mark.parametrize("case", ["ppo", "ppo_lean", "dne"])
def test_a_checkpoint_saved_again_in_place_keeps_no_stale_manifest(case, exact, tmp_path):
    """Stopped, resumed and stopped again before its next checkpoint was due, a run saves its
    latest where it loaded it from: the manifest that described the files it replaces goes,
    and both checkpoints kept still match theirs (the fall-back needs ``previous`` to)."""
    from harness.run.results import verify_checkpoint

    _, algo, _ = CASES[case]
    pm, registry = exact
    results = tmp_path / "r"
    with interfering(algo, 2500, "sigint"):
        first = runner.run(spec(case), results=results, pm=pm, registry=registry)
    assert first.status == "interrupted"
    checkpoints = first.run_dir / "checkpoints"
    assert verify_checkpoint(checkpoints / "latest") is None
    with interfering(algo, 2600 if case != "dne" else first.record["steps_done"] + 1, "sigint"):
        again = runner.resume(first.run_id, results=results, pm=pm, registry=registry)
    assert again.status == "interrupted" and again.record["steps_done"] < 4096
    assert verify_checkpoint(checkpoints / "latest") is None
    assert verify_checkpoint(checkpoints / "previous") is None
