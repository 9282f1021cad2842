"""``run.eval_every``: evaluations of the current policy during training, at a fixed grid of
agent-steps, on the run's evaluation seeds; the training is the same with or without them,
and an interrupted run resumed makes the same ones."""

from __future__ import annotations

import pytest

import test_exact_resume as er
from harness import run as runner
from harness.cli import main
from leaderboard.store import TRAINING_PROTOCOL, Store


@pytest.fixture(scope="module")
def exact():
    return er.exact_plugins()


@pytest.fixture(autouse=True)
def exact_registry(exact, monkeypatch):
    from harness import plugins

    monkeypatch.setattr(plugins, "get", lambda refresh=False: exact)


EVERY = ["run.eval_every=1000"]


def _spec(extra=()):
    name, algo, sets = er.CASES["ppo"]
    return runner.RunSpec.from_sources(task=name, algo=algo, steps=er.STEPS, seed=1,
                                       sets=er.RUN + sets + [f"run.checkpoint_every={er.EVERY}",
                                                             *extra])


def _training_evaluations(results, run_id):
    with Store(results / "leaderboard.sqlite") as store:
        return [(e["setting"], e["seeds"], e["episodes"])
                for e in store.evaluations(run_id, protocol=TRAINING_PROTOCOL)]


@pytest.fixture(scope="module")
def straight(exact, tmp_path_factory):
    pm, registry = exact
    plain = runner.run(_spec(), results=tmp_path_factory.mktemp("plain"), pm=pm, registry=registry)
    evaluated = runner.run(_spec(EVERY), results=tmp_path_factory.mktemp("every"), pm=pm,
                           registry=registry)
    assert plain.status == evaluated.status == "finished"
    return plain, evaluated


def test_evaluations_at_the_grid_leave_the_training_as_it_was(straight):
    plain, evaluated = straight
    results = evaluated.run_dir.parent.parent
    found = _training_evaluations(results, evaluated.run_id)
    # 4,096 agent-steps in rollouts of 600: grid steps 1000..4000, each once, made where an
    # update's progress first passed it, on the run's own evaluation seeds
    assert [s["step"] for s, _, _ in found] == [1000, 2000, 3000, 4000]
    assert all(s["step"] <= s["agent_steps"] < s["step"] + 600 for s, _, _ in found)
    first = 2 ** 32 + 1 * 2 ** 20
    assert all(seeds == [first + k for k in range(4)] for _, seeds, _ in found)
    assert all(len(episodes) == 4 for _, _, episodes in found)
    # the training drew nothing more from any random stream: the same run in every row
    assert er.rows(evaluated.run_dir) == er.rows(plain.run_dir)
    assert er.policy_bytes(evaluated.run_dir) == er.policy_bytes(plain.run_dir)
    assert er.evaluation(evaluated.run_dir) == er.evaluation(plain.run_dir)
    assert "evaluation at 2,000 agent-steps" in (evaluated.run_dir / "log.txt").read_text()
    assert _training_evaluations(plain.run_dir.parent.parent, plain.run_id) == []


def test_an_interrupted_run_resumed_makes_the_same_evaluations(exact, straight, tmp_path):
    _, evaluated = straight
    name, algo, sets = er.CASES["ppo"]
    results = tmp_path / "r"
    argv = ["run", "--task", name, "--algo", algo, "--seed", "1", "--steps", str(er.STEPS),
            "--set", f"run.checkpoint_every={er.EVERY}", "--results", str(results)]
    argv += [a for s in er.RUN + sets + EVERY for a in ("--set", s)]
    with er.interfering(algo, 3100, "sigint"):   # after the 3000 evaluation, past the checkpoint
        assert main(argv, plugins=exact) == 130
    record = er.main_run(results, algo)
    assert [s["step"] for s, _, _ in _training_evaluations(results, record["run_id"])] == \
        [1000, 2000, 3000]
    assert main(["run", "--resume", record["run_id"], "--results", str(results)],
                plugins=exact) == 0
    # the one past the checkpoint (3000) was dropped and made again: the same as straight
    assert _training_evaluations(results, record["run_id"]) == \
        _training_evaluations(evaluated.run_dir.parent.parent, evaluated.run_id)


def test_the_report_draws_the_evaluations_during_training(exact, straight, tmp_path):
    _, evaluated = straight
    results = evaluated.run_dir.parent.parent
    out = tmp_path / "report"
    assert main(["report", "--results", str(results), "--out", str(out), "--no-reference"],
                plugins=exact) == 0
    markdown = (out / "report.md").read_text()
    assert "Evaluations during training" in markdown
    assert any(p.name.startswith("evalcurve_") for p in (out / "img").iterdir())
