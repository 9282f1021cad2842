"""Demonstrations (harness.demos), GAIL (plugins.gail) and the ppo_gail pipeline."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium import spaces

from harness import demos as hdemos
from harness.cli import main
from harness.run import RunSpec, open_store, run
from plugins.gail import GAILReward, GAILSettings, encode_actions, gae
from plugins.ppo_gail import Config, PPOGAILAlgorithm
from toy_task import FakeContext, GoToGoal, toward_goal


class GoToGoalForever(GoToGoal):
    """GoToGoal without its reward and without ending on success: only GAIL's reward
    teaches, and a positive per-step GAIL reward gains nothing from ending early or late.

    Its second observation is the goal's direction (-1, 0, 1) rather than GoToGoal's
    distance / (2 size), whose neighbouring cells differ by 0.1: the gradient penalty
    keeps the discriminator's slope near 1, so it cannot tell inputs 0.1 apart well
    (GAIL wants observations on a unit scale, as ML-Agents' do)."""

    def _obs(self, agent):
        p = self.pos[agent]
        return np.array([p / self.config.size, np.clip(self.goal - p, -1, 1)], dtype=np.float32)

    def step(self, actions):
        self.t += 1
        s = self.config.size
        for a in self.agents:
            self.pos[a] = int(np.clip(self.pos[a] + int(actions[a]) - 1, -s, s))
        for a in self.agents:
            self.returns[a] += -abs(self.goal - self.pos[a]) / s  # scored, never paid
        done = self.t >= self.config.max_steps
        obs = {a: self._obs(a) for a in self.agents}
        agents = list(self.agents)
        if done:
            self.agents = []
        return (obs, dict.fromkeys(agents, 0.0), dict.fromkeys(agents, False),
                dict.fromkeys(agents, done), {a: {} for a in agents})


def make_forever(seed=None):
    env = GoToGoalForever()
    if seed is not None:
        env.reset(seed=seed)
    return env


def expert_act(env, observations):
    agents = list(observations)
    actions = toward_goal(np.stack([observations[a] for a in agents]))
    return {a: int(u) for a, u in zip(agents, actions)}


def record_expert(path, episodes=30, seed=100):
    meta = {"task": GoToGoalForever.name, "variant": "default", "backend": "none",
            "source": "heuristic", "source_run": None}
    demos = hdemos.record(expert_act, make_forever, episodes=episodes, seed=seed, meta=meta)
    hdemos.save(demos, path)
    return demos


def play(act, episodes=20, seed=5000):
    """(agreement with the expert's action, mean return per agent) over ``episodes``."""
    agree = total = 0
    returns = []
    env = make_forever()
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        while env.agents:
            actions = act(env, obs)
            wanted = expert_act(env, obs)
            agree += sum(actions[a] == wanted[a] for a in obs)
            total += len(obs)
            obs, *_ = env.step(actions)
        returns.append(np.mean(list(env.returns.values())))
    return agree / total, float(np.mean(returns))


# -- demonstrations --------------------------------------------------------------------------

def test_demos_round_trip_with_metadata_and_digest(tmp_path):
    demos = record_expert(tmp_path / "d.npz", episodes=3)
    loaded = hdemos.load(tmp_path / "d.npz", task_name="go_to_goal",
                         observation_space=GoToGoal()._obs_space, action_space=spaces.Discrete(3))
    assert len(loaded) == len(demos) == 3 * 3 * 20  # 3 episodes, 3 robots, 20 steps each
    np.testing.assert_array_equal(loaded.obs, demos.obs)
    np.testing.assert_array_equal(loaded.actions, demos.actions)
    assert loaded.last.sum() == 3 * 3 and set(loaded.episode.tolist()) == {0, 1, 2}
    assert loaded.meta["format_version"] == hdemos.FORMAT_VERSION
    assert loaded.meta["sha256"] == demos.meta["sha256"] and len(loaded.meta["sha256"]) == 64
    info = loaded.summary()
    assert info["episodes"] == 3 and info["agent_steps"] == 180 and info["mean_episode_length"] == 20
    assert info["action_space"] == "Discrete(3)"
    # actions are the expert's
    np.testing.assert_array_equal(loaded.actions, toward_goal(loaded.obs))


def test_demos_of_other_spaces_are_refused(tmp_path):
    record_expert(tmp_path / "d.npz", episodes=1)
    with pytest.raises(hdemos.DemoError, match="observation space Box"):
        hdemos.load(tmp_path / "d.npz", task_name="go_to_goal",
                    observation_space=spaces.Box(-1, 1, (3,), np.float32),
                    action_space=spaces.Discrete(3))
    with pytest.raises(hdemos.DemoError, match="recorded on task 'go_to_goal', not 'volleyball'"):
        hdemos.load(tmp_path / "d.npz", task_name="volleyball",
                    observation_space=GoToGoal()._obs_space, action_space=spaces.Discrete(3))


def _other_version(src, dst):
    with np.load(src) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["format_version"] = 99
    np.savez(dst, meta=np.array(json.dumps(meta)), **arrays)


def _altered(src, dst):
    with np.load(src) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["actions"] = (arrays["actions"] + 1) % 3
    np.savez(dst, **arrays)


def test_cli_refuses_demos_of_another_task_truncated_or_of_another_version(tmp_path, capsys):
    results = tmp_path / "r"
    other = tmp_path / "k2d.npz"
    assert main(["demo", "record", "random", "--task", "key_to_door", "--episodes", "1",
                 "--set", "task.max_steps=5", "--out", str(other), "--results", str(results)]) == 0
    good = tmp_path / "vb.npz"
    assert main(["demo", "record", "random", "--task", "volleyball", "--episodes", "1",
                 "--out", str(good), "--results", str(results)]) == 0
    capsys.readouterr()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    version = tmp_path / "v99.npz"
    _other_version(good, version)
    altered = tmp_path / "altered.npz"
    _altered(good, altered)
    cases = {other: "recorded on task 'key_to_door', not 'volleyball'",
             truncated: "truncated or corrupted", version: "format version 99",
             altered: "do not match the SHA-256"}
    for path, why in cases.items():
        code = main(["run", "--task", "volleyball", "--algo", "ppo_gail", "--set",
                     f"gail.demos={path}", "--results", str(results)])
        err = capsys.readouterr().err
        assert code == 2 and why in err, (path, err)
    assert main(["demo", "show", str(truncated)]) == 2
    assert "truncated or corrupted" in capsys.readouterr().err
    # nothing was started by the refused runs; the two recordings are listed with their source
    with open_store(results) as store:
        assert store.runs() == []
        listed = store.demos()
    assert [(d["task"], d["source"]) for d in listed] == [("key_to_door", "random"),
                                                          ("volleyball", "random")]
    assert main(["demo", "show", str(good), "--format", "json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["task"] == "volleyball" and shown["action_space"] == "MultiDiscrete([3, 3, 3, 2])"


# -- GAIL ---------------------------------------------------------------------------------

def test_gae_matches_sb3_for_one_env():
    rewards = np.array([[1.0], [0.0], [2.0]], np.float32)
    values = np.array([[0.5], [0.2], [0.1]], np.float32)
    starts = np.array([[1.0], [0.0], [1.0]], np.float32)  # a new episode at step 2
    adv = gae(rewards, values, np.array([0.3], np.float32), starts, np.array([False]), 0.9, 1.0)
    # step 2: 2 + 0.9 * 0.3 - 0.1; step 1 ends an episode: 0 - 0.2; step 0: 1 + 0.9 * 0.2 - 0.5 + 0.9 * adv1
    assert adv[2, 0] == pytest.approx(2.17)
    assert adv[1, 0] == pytest.approx(-0.2)
    assert adv[0, 0] == pytest.approx(1 + 0.18 - 0.5 + 0.9 * -0.2)


def test_discriminator_separates_expert_from_policy_and_rewards_expert_like_pairs():
    import torch

    space = spaces.Box(-1, 1, (2,), np.float32)
    rng = np.random.default_rng(0)
    expert_obs = rng.uniform(-1, 1, (512, 2)).astype(np.float32)
    expert_act = toward_goal(expert_obs)
    gail = GAILReward(GAILSettings(use_actions=True, batch_size=64, n_epochs=40, learning_rate=1e-3),
                      space, spaces.Discrete(3), expert_obs, expert_act, seed=0)
    policy_obs = rng.uniform(-1, 1, (512, 2)).astype(np.float32)
    policy_act = (toward_goal(policy_obs) + 1) % 3  # always a wrong action
    right = gail.reward(policy_obs, toward_goal(policy_obs)[:, None]).mean()
    wrong = gail.reward(policy_obs, policy_act[:, None]).mean()
    assert right == pytest.approx(wrong, rel=0.2)  # untrained: no preference
    gail.update(policy_obs, policy_act[:, None], np.zeros(512, np.float32))
    assert set(gail.stats()) == {"gail_loss", "gail_value_loss", "gail_expert_accuracy",
                                 "gail_policy_accuracy"}
    with torch.no_grad():
        d_expert = torch.sigmoid(gail.discriminator(torch.as_tensor(expert_obs),
                                                    gail._act(expert_act[:, None])))
        d_policy = torch.sigmoid(gail.discriminator(torch.as_tensor(policy_obs),
                                                    gail._act(policy_act[:, None])))
    assert (d_expert > 0.5).float().mean() > 0.9 and (d_policy < 0.5).float().mean() > 0.4
    right = gail.reward(policy_obs, toward_goal(policy_obs)[:, None]).mean()
    wrong = gail.reward(policy_obs, policy_act[:, None]).mean()
    assert right > 1.5 * wrong, (right, wrong)


def test_one_hot_actions_for_multidiscrete():
    out = encode_actions(__import__("torch").tensor([[2, 0], [1, 1]]), spaces.MultiDiscrete([3, 2]))
    assert out.tolist() == [[0, 0, 1, 1, 0], [0, 1, 0, 0, 1]]


def test_gail_alone_makes_a_policy_imitate_a_scripted_expert(tmp_path):
    """No environment reward at all: GAIL's reward must teach the expert's actions."""
    record_expert(tmp_path / "expert.npz", episodes=40)
    rng = np.random.default_rng(0)
    chance_agreement, random_return = play(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    config = Config(gail_demos=str(tmp_path / "expert.npz"), gail_use_actions=True,
                    gail_hidden_units=64, hidden_units=64, buffer_size=1024, batch_size=128,
                    n_epochs=4, learning_rate=1e-3, ent_coef=0.0, gamma=0.9, gail_gamma=0.9,
                    gail_learning_rate=1e-3)
    algo = PPOGAILAlgorithm(config, make_forever, seed=0)
    ctx = FakeContext(tmp_path, total_steps=30_000, n_envs=4)
    algo.learn(ctx)
    agreement, ret = play(algo.act)
    stats = [m for _, m in ctx.reports if "gail_reward" in m]
    assert stats and {"gail_expert_accuracy", "gail_policy_accuracy", "env_reward"} <= set(stats[-1])
    print(agreement, chance_agreement, ret, random_return, stats[-1])
    # measured (seed 0): chance 0.33 agreement, return -9.5; imitation 0.9+, return about -3
    assert agreement >= max(0.6, chance_agreement + 0.25), (agreement, chance_agreement)
    assert ret > random_return + 3, (ret, random_return)


# -- ppo_gail: the pipeline -----------------------------------------------------------------

TINY = ["ppo.buffer_size=256", "ppo.batch_size=64", "ppo.hidden_units=16", "gail.hidden_units=16",
        "gail.expert_steps=600", "gail.demo_episodes=2", "run.eval_episodes=1", "run.n_envs=2"]


def test_ppo_gail_runs_its_stages_and_resumes_without_repeating_the_expert(tmp_path, monkeypatch):
    import harness.run.demonstrations as recording

    calls = {"n": 0}
    real = recording.record_demos

    def interrupted_once(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise KeyboardInterrupt  # as a second Ctrl-C would, after the expert finished
        return real(*args, **kwargs)

    monkeypatch.setattr(recording, "record_demos", interrupted_once)
    results = tmp_path / "r"
    spec = RunSpec.from_sources(task="volleyball", algo="ppo_gail", steps=600, sets=TINY)
    first = run(spec, results=results)
    assert first.status == "interrupted"
    with open_store(results) as store:
        stages = store.stages(first.run_id)
    assert [(s["stage"], s["status"], s["algo"]) for s in stages] == [("expert", "finished", "ppo")]
    expert = stages[0]
    assert expert["config"]["sections"]["task"]["reward"] == "dense"
    assert expert["config"]["sections"]["ppo"]["buffer_size"] == 256  # this run's PPO settings

    from harness.run import resume

    second = resume(first.run_id, results=results)
    assert second.status == "finished", second.record.get("error")
    with open_store(results) as store:
        stages = store.stages(first.run_id)
        demos = store.demos()
        keys = set(store.metric_keys(first.run_id))
        parent = store.get_run(first.run_id)
    assert [s["run_id"] for s in stages] == [expert["run_id"]]  # not trained again
    assert [(d["source"], d["source_run"]) for d in demos] == [("run", expert["run_id"])]
    assert {"gail_reward", "gail_expert_accuracy", "gail_policy_accuracy", "env_reward"} <= keys
    assert parent["config"]["sections"]["task"]["reward"] == "sparse"
    assert parent["config"]["sections"]["ppo_gail"]["gamma"] == 0.96  # Table 4.3 on volleyball
    assert parent["steps_done"] >= 600


def test_presets_and_section_aliases(capsys):
    from harness import plugins
    from harness.run import resolve

    registry = plugins.get()[1]
    vb = resolve(RunSpec(task="volleyball", algo="ppo"), registry).algo_config
    k2d = resolve(RunSpec(task="key_to_door", algo="ppo"), registry).algo_config
    assert (vb.buffer_size, vb.batch_size, vb.learning_rate, vb.gamma, vb.clip_range) == (
        20480, 2048, 2e-4, 0.96, 0.15)
    assert (k2d.buffer_size, k2d.batch_size, k2d.gamma) == (2048, 128, 0.95)
    given = resolve(RunSpec.from_sources(task="volleyball", algo="ppo_gail",
                                         sets=["ppo.gamma=0.9", "gail.strength=0.5"]), registry)
    assert given.algo_config.gamma == 0.9 and given.algo_config.gail_strength == 0.5
    assert given.algo_config.buffer_size == 20480
    assert main(["options", "ppo", "--task", "volleyball"]) == 0
    out = capsys.readouterr().out
    assert "ppo.gamma (float in [0, 1], default 0.96 from Table 4.3; built-in 0.95)" in out
    assert main(["options", "ppo_gail"]) == 0
    assert "--set gail.KEY for ppo_gail.gail_KEY" in capsys.readouterr().out


def test_ppo_gail_is_refused_on_camera_tasks():
    from harness import plugins

    registry = plugins.get()[1]
    why = PPOGAILAlgorithm.supports(registry.task("collective_transport"))
    assert why and "cameras" in why


@pytest.mark.parametrize("algo", ["ppo_gail", "hrl", "hil"])
def test_the_lean_ppo_is_refused_by_the_sb3_pipelines(algo, capsys):
    task = "volleyball" if algo == "ppo_gail" else "key_to_door"
    assert main(["run", "--task", task, "--algo", algo, "--set", "ppo.impl=lean",
                 "--results", "/nonexistent/never-written"]) == 2
    assert "ppo.impl=lean is for ppo alone" in capsys.readouterr().err


def test_a_pipeline_stopped_in_a_stage_saves_and_loads_a_checkpoint_without_a_model(tmp_path):
    """Stopped while a stage runs, ppo_gail / hrl / hil have no model yet: the checkpoint
    says so, and loading it leaves nothing trained, so a resume runs the stages again
    (finished ones are found in the store)."""
    import json as _json

    from harness import plugins as hplugins
    from harness.run import resolve as _resolve

    registry = hplugins.get()[1]
    for algo, task in (("ppo_gail", "volleyball"), ("hrl", "key_to_door"), ("hil", "key_to_door")):
        resolved = _resolve(RunSpec(task=task, algo=algo), registry)
        algorithm = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
        path = tmp_path / algo
        algorithm.save(str(path))
        state = _json.loads((path / "state.json").read_text())
        assert state == {"algorithm": algo, "steps_done": 0, "pipeline_only": True}
        again = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
        again.steps_done = 7
        again.load(str(path))
        assert again.steps_done == 0 and again.model is None


def test_demos_recorded_with_another_observation_option_are_refused(tmp_path):
    """Same spaces, other meaning: a task's ``stored_defaults`` options must match, and a file
    recorded before such an option existed counts as its stored default."""
    record_expert(tmp_path / "d.npz", episodes=1)   # its meta has no task_config at all
    kw = dict(task_name="go_to_goal", observation_space=GoToGoal()._obs_space,
              action_space=spaces.Discrete(3), stored_defaults={"view": "old"})
    hdemos.load(tmp_path / "d.npz", task_config={"view": "old"}, **kw)          # fits
    with pytest.raises(hdemos.DemoError, match=r"task.view=old, but .* task.view=new"):
        hdemos.load(tmp_path / "d.npz", task_config={"view": "new"}, **kw)
