"""Any PettingZoo ParallelEnv as a task (plugins.pettingzoo_adapter): mpe2 and a toy env."""

from __future__ import annotations

import json
import math
import pickle

import pytest

from plugins import pettingzoo_adapter as pz
from harness import plugins
from harness.cli import main
from harness.config import ConfigError
from harness.errors import UsageError
from harness.run import RunSpec, resolve
from leaderboard.store import Store

pytest.importorskip("mpe2")

SPREAD = "pettingzoo:mpe2.simple_spread_v3:parallel_env"
TAG = "pettingzoo:mpe2.simple_tag_v3:parallel_env"
BEACON = "pettingzoo:pz_beacon:parallel_env"


@pytest.fixture(scope="module")
def builtin():
    return plugins.build(entry_points=False)


@pytest.fixture
def cli(builtin, results):
    def call(*argv):
        return main([*argv, "--results", str(results)], plugins=builtin)
    return call


def test_random_and_ppo_on_mpe2_simple_spread_reach_the_leaderboard(cli, results, capsys):
    assert cli("run", "--task", SPREAD, "--algo", "random", "--set", "run.eval_episodes=3") == 0
    assert cli("run", "--task", SPREAD, "--algo", "ppo", "--steps", "900",
               "--set", "ppo.buffer_size=300", "--set", "ppo.batch_size=60",
               "--set", "ppo.hidden_units=16", "--set", "run.eval_episodes=3",
               "--set", "run.n_envs=2", "--set", "task.max_cycles=15") == 0
    capsys.readouterr()
    assert cli("leaderboard", "--task", SPREAD, "--format", "json") == 0
    rows = json.loads(capsys.readouterr().out)
    assert sorted(r["algo"] for r in rows) == ["ppo", "random"]
    for row in rows:
        assert row["backend"] == "native" and row["variant"] == "default" and row["n_seeds"] == 1
        assert row["metrics"]["success"]["mean"] is None  # simple_spread reports no success
        assert row["metrics"]["return_mean"]["mean"] < 0  # distances to landmarks, negated
    with Store(results / "leaderboard.sqlite") as store:
        runs = store.runs(task=SPREAD)
        assert {r["algo"] for r in runs} == {"random", "ppo"}
        ppo = next(r for r in runs if r["algo"] == "ppo")
        assert ppo["status"] == "finished" and ppo["steps_done"] >= 900
        episodes = store.latest_evaluation(ppo["run_id"])["summary"]["mean"]
    # the ppo run's own options: 15 steps an episode, a return per agent
    assert episodes["length"] == 15
    assert {"return_agent_0", "return_agent_1", "return_agent_2"} <= set(episodes)
    config = json.loads((results / "runs" / ppo["run_id"] / "config.json").read_text())
    assert config["task"] == SPREAD and config["backend"] == "native"
    assert config["sections"]["task"]["max_cycles"] == 15
    assert ppo["run_id"].startswith("pettingzoo_mpe2.simple_spread_v3_parallel_env-ppo-native-s0-")
    capsys.readouterr()
    assert cli("leaderboard") == 0  # every task, the adapter's among them
    assert SPREAD in capsys.readouterr().out


@pytest.mark.parametrize("sets, message", [
    (["task.N=many"], "bad value for 'task.N': 'many' is not a valid int"),
    (["task.max_cycle=3"], "unknown option task.max_cycle (did you mean 'max_cycles'?); "
                           "valid options of 'task': N, benchmark_data, "),
    (["task.local_ratio=2"], "refused its options (task.local_ratio=2.0): AssertionError: "
                             "local_ratio is a proportion"),
    (["task.teams=good=agent_*;bad=nobody_*"], "team 'bad' (nobody_*) matches no agent"),
    (["task.teams=a=agent_0;b=agent_1"], "agents agent_2 of " + SPREAD + " are in no team"),
])
def test_bad_options_exit_2_naming_the_key(cli, results, capsys, sets, message):
    argv = [x for s in sets for x in ("--set", s)]
    assert cli("run", "--task", SPREAD, "--algo", "random", *argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("harness: error: ") and message in err, err
    assert not (results / "runs").exists()


@pytest.mark.parametrize("argv, message", [
    (["--task", SPREAD, "--algo", "dqn", "--set", "task.continuous_actions=true"],
     f"algorithm 'dqn' handles discrete actions, but task '{SPREAD}' has continuous actions"),
    (["--task", TAG, "--algo", "ppo"],
     "algorithm 'ppo' drives every agent with one shared network, but the agents of task "
     f"'{TAG}' have different spaces (adversary_0, adversary_1, adversary_2: observations "
     "Box(-inf, inf, (16,), float32)"),
    (["--task", SPREAD, "--algo", "heuristic"], f"task '{SPREAD}' ships no scripted heuristic"),
    (["--task", SPREAD, "--algo", "random", "--backend", "pymunk"],
     "brings its own simulation: its backend is 'native', not 'pymunk'"),
    (["--task", "pettingzoo:mpe2.nope_v0:parallel_env", "--algo", "random"],
     "cannot import module 'mpe2.nope_v0' (ModuleNotFoundError"),
    (["--task", "pettingzoo:mpe2.simple_spread_v3:penv", "--algo", "random"],
     "has no callable 'penv'; callables of that kind in it: parallel_env, env, raw_env"),
    (["--task", "pettingzoo:mpe2.simple_spread_v3", "--algo", "random"],
     "a PettingZoo env is named pettingzoo:MODULE:CALLABLE"),
    (["--task", "nope", "--algo", "random"],
     "(or pettingzoo:MODULE:CALLABLE for any PettingZoo ParallelEnv)"),
    # The name is code: it is called, and what it returned refused with a sentence, not a
    # traceback ('int' object has no attribute 'close').
    (["--task", "pettingzoo:os:system", "--algo", "random", "--set", "task.command=true"],
     "task 'pettingzoo:os:system': os.system returned 0 (an int), not a PettingZoo "
     "ParallelEnv (nor an AEC env to convert); a pettingzoo: task names the function or "
     "class that makes the env, e.g. " + pz.EXAMPLE),
    (["--task", "pettingzoo:os:getpid", "--algo", "random"], "returned "),
    (["--task", "pettingzoo:pettingzoo.classic.tictactoe_v3:env", "--algo", "random"],
     "pettingzoo.classic.tictactoe_v3.env returned the AEC env 'tictactoe_v3', which does not "
     "say it can run as a ParallelEnv (its metadata['is_parallelizable'] is not true: its "
     "agents take turns)"),
])
def test_pairs_that_cannot_work_are_refused_before_the_run(cli, results, capsys, argv, message):
    assert cli("run", *argv) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not (results / "runs").exists()


def test_options_come_typed_from_the_signature(builtin, capsys):
    assert main(["options", SPREAD], plugins=builtin) == 0
    out = capsys.readouterr().out
    # mpe2's parallel_env takes **kwargs: the adapter reads raw_env's typed parameters
    assert "task.N (int, default 3)" in out and "task.local_ratio (float, default 0.5)" in out
    assert "task.num_agent_neighbors (int | None, default None)" in out
    assert "task.teams (str, default '')" in out and "render_mode" not in out
    cls = pz.adapter_class(BEACON)
    fields = {f.name: f.type for f in __import__("dataclasses").fields(cls.Config)}
    assert fields["n_agents"] is int and fields["reach"] is float and fields["continuous"] is bool
    assert cls.literal_params == {"start"}  # untyped: a Python literal
    assert pz.adapter_class("pettingzoo:pz_beacon:kwargs_only").option_params == \
        cls.option_params


def test_untyped_and_required_parameters(builtin):
    resolved = resolve(RunSpec(task=BEACON, algo="random",
                               sections={"task": {"start": "0.25", "n_agents": "3"}}), builtin[1])
    env = resolved.make_env(0)
    assert env.env.start == 0.25 and env.possible_agents == ["walker_0", "walker_1", "walker_2"]
    with pytest.raises(ConfigError, match=r"needs task.reach \(no default\): set it with "
                                          r"--set task.reach=VALUE"):
        resolve(RunSpec(task="pettingzoo:pz_beacon:needs_reach", algo="random"), builtin[1])
    ok = resolve(RunSpec(task="pettingzoo:pz_beacon:needs_reach", algo="random",
                         sections={"task": {"reach": "1"}}), builtin[1])
    assert ok.make_env(0).env.reach == 1.0


def test_success_from_infos_and_returns_per_agent(builtin):
    resolved = resolve(RunSpec(task=BEACON, algo="random",
                               sections={"task": {"start": "0.5", "reach": "0.6"}}), builtin[1])
    env = resolved.make_env(0)
    env.reset(seed=1)
    env.step({"walker_0": 1, "walker_1": 1})  # stay: both already within reach
    assert env.agents == []
    summary = env.episode_summary()
    assert summary["success"] == 1.0 and summary["length"] == 1
    assert summary["return_walker_0"] == pytest.approx(-0.5)
    assert summary["return_mean"] == pytest.approx(-0.5)
    far = resolve(RunSpec(task=BEACON, algo="random",
                          sections={"task": {"start": "3", "max_steps": "2"}}), builtin[1]).make_env(0)
    far.reset(seed=1)
    while far.agents:
        far.step({a: 2 for a in far.agents})  # walk away
    assert far.episode_summary()["success"] == 0.0 and far.episode_summary()["length"] == 2


def test_teams_make_an_env_competitive_and_matches_play(cli, results, capsys, builtin):
    teams = "predators=adversary_*;prey=agent_*"
    resolved = resolve(RunSpec(task=TAG, algo="random", sections={"task": {"teams": teams}}),
                       builtin[1])
    assert resolved.task_cls.competitive and resolved.task == TAG
    env = resolved.make_env(0)
    assert env.teams() == {"predators": ["adversary_0", "adversary_1", "adversary_2"],
                           "prey": ["agent_0"]}
    assert pz.parse_teams("prefix", env.possible_agents, TAG) == {
        "adversary": ["adversary_0", "adversary_1", "adversary_2"], "agent": ["agent_0"]}
    with pytest.raises(ConfigError, match="3 teams"):
        pz.parse_teams("a=adversary_0;b=adversary_1,adversary_2;c=agent_0", env.possible_agents, TAG)
    with pytest.raises(ConfigError, match="is in teams 'a' and 'b'"):
        pz.parse_teams("a=*;b=agent_0", env.possible_agents, TAG)
    assert not resolve(RunSpec(task=TAG, algo="random"), builtin[1]).task_cls.competitive

    assert cli("run", "--task", TAG, "--algo", "random", "--set", f"task.teams={teams}",
               "--set", "run.eval_episodes=2") == 0
    run_id = capsys.readouterr().out.split(":")[0]
    episode = json.loads((results / "runs" / run_id / "eval.json").read_text())["episodes"][0]
    first, second = episode["team_return_predators"], episode["team_return_prey"]
    assert episode["winner"] == (0.0 if math.isclose(first, second) else
                                 math.copysign(1.0, first - second))
    assert main(["match", run_id, "random", "--games", "4", "--results", str(results)],
                plugins=builtin) == 0
    assert "A played predators in 2, prey in 2" in capsys.readouterr().out
    with Store(results / "leaderboard.sqlite") as store:
        assert len(store.matches()) == 4 and store.matches()[0]["task"] == TAG


def test_adapter_classes_pickle_for_worker_processes(builtin):
    resolved = resolve(RunSpec(task=SPREAD, algo="random", sections={"task": {"N": "2"}}),
                       builtin[1])
    again = pickle.loads(pickle.dumps(resolved.make_env))  # dne sends make_env to its workers
    env = again(3)
    assert env.possible_agents == ["agent_0", "agent_1"] and env.name == SPREAD
    env.close()


def test_the_registry_knows_adapter_names_without_listing_them(builtin):
    registry = builtin[1]
    assert SPREAD in registry.tasks and registry.tasks[SPREAD] is registry.task(SPREAD)
    assert SPREAD not in list(registry.tasks) and "pettingzoo:nope:x" not in registry.tasks
    with pytest.raises(UsageError, match="cannot import module 'nope'"):
        registry.task("pettingzoo:nope:x")


def test_ppo_trains_by_self_play_on_two_teams_that_share_spaces(builtin, results):
    from harness.run import run

    out = run(RunSpec.from_sources(task=BEACON, algo="ppo", steps=600, sets=[
        "task.teams=a=walker_0;b=walker_1", "run.eval_episodes=2", "run.n_envs=1",
        "run.progress=false", "ppo.buffer_size=100", "ppo.batch_size=50", "ppo.hidden_units=8",
        "ppo.selfplay_save_steps=100", "ppo.selfplay_swap_steps=100"]),
        results=results, pm=builtin[0], registry=builtin[1])
    assert out.status == "finished", (out.run_dir / "log.txt").read_text()[-2000:]
    rows = [json.loads(line) for line in (out.run_dir / "metrics.jsonl").read_text().splitlines()]
    games = [r for r in rows if "elo" in r]  # one per game of the learner against a snapshot
    assert games and all(r["winner"] in (-1.0, 0.0, 1.0) for r in games)


def test_an_aec_env_that_may_run_in_parallel_is_converted(builtin):
    """mpe2's ``env`` is the AEC form of simple_spread; its metadata says it parallelizes."""
    resolved = resolve(RunSpec(task="pettingzoo:mpe2.simple_spread_v3:env", algo="random",
                               sections={"task": {"N": "2", "max_cycles": "3"}}), builtin[1])
    assert resolved.task_cls.action_kind == "discrete" and resolved.task_cls.shared_spaces
    env = resolved.make_env(0)
    assert env.possible_agents == ["agent_0", "agent_1"]
    env.reset(seed=0)
    while env.agents:
        env.step({a: 0 for a in env.agents})
    assert env.episode_summary()["length"] == 3
    env.close()


class NotAnEnv:
    closed = False

    def close(self):
        NotAnEnv.closed = True


def test_what_the_callable_returned_is_named(builtin):
    with pytest.raises(UsageError, match=r"^task 'pettingzoo:m:f': m\.f returned a "
                                         r"test_pettingzoo_adapter\.NotAnEnv object, not a "
                                         "PettingZoo ParallelEnv"):
        pz.as_parallel(NotAnEnv(), "pettingzoo:m:f", "m.f")
    assert NotAnEnv.closed  # what it made is let go
    with pytest.raises(UsageError, match="m.f returned None, not"):
        pz.as_parallel(None, "pettingzoo:m:f", "m.f")
    with pytest.raises(UsageError, match=r"m.f returned 'x{56}\.\.\. \(a str\), not"):
        pz.as_parallel("x" * 100, "pettingzoo:m:f", "m.f")
    parallel = pz.adapter_class(BEACON).factory()
    assert pz.as_parallel(parallel, BEACON, "pz_beacon.parallel_env") is parallel
