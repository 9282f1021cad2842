"""The ``dqn`` plugin and the Dict-observation path of SharedPolicyVecEnv, on the toy of tests/test_dne.py."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch
from gymnasium import spaces

from harness.config import build
from harness.plugins import build as build_plugins
from plugins.sb3.vec import SharedPolicyVecEnv
from plugins.dqn import Config, DQNAlgorithm, EpsilonStepDQN
from plugins.nets import CameraFeatures

from toy_task import CameraGoal, make_env, FakeContext

pytestmark = pytest.mark.filterwarnings("ignore:The number of environments used is greater")

TINY = dict(hidden_units=16, conv_channels=8, buffer_size=2000, learning_starts=0, target_update_interval=100)




class OneLeavesEarly(CameraGoal):
    """robot_0 terminates at step 2; the others go on to the time limit."""

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = super().step(actions)
        if self.t == 2:
            terminations["robot_0"] = True
            self.agents = [a for a in self.agents if a != "robot_0"]
        return obs, rewards, terminations, truncations, infos


def test_registered_with_thesis_defaults():
    _, registry = build_plugins(builtin=("plugins.dqn",), entry_points=False)
    assert registry.algorithm("dqn") is DQNAlgorithm
    assert DQNAlgorithm.supports(CameraGoal) is None
    c = build(Config, {}, "dqn")
    assert (c.batch_size, c.exploration_initial_eps, c.exploration_final_eps, c.exploration_episodes) == (32, 1.0, 0.1, 1)
    assert (c.buffer_size, c.conv_channels, c.save_replay_buffer) == (50_000, 64, True)


def test_vec_env_stacks_dict_observations_per_key():
    venv = SharedPolicyVecEnv(lambda seed: OneLeavesEarly(), n_envs=2, seed=0)
    space = venv.observation_space
    assert isinstance(space, spaces.Dict) and set(space.spaces) == {"image", "sensors"}
    assert space["image"].dtype == np.uint8 and space["sensors"].dtype == np.float32
    obs = venv.reset()
    assert obs["image"].shape == (6, 12, 16, 16) and obs["image"].dtype == np.uint8
    assert obs["sensors"].shape == (6, 10) and obs["sensors"].dtype == np.float32
    np.testing.assert_array_equal(obs["sensors"][4], venv.envs[1]._obs("robot_1")["sensors"])
    for t in range(1, 21):
        new, rewards, dones, infos = venv.step(np.full(6, 1))  # everybody stays
        assert new["image"] is not obs["image"]  # fresh arrays: SB3 keeps the previous ones
        if t == 2:  # robot_0 of each copy is done, with a dict terminal observation
            assert dones.tolist() == [True, False, False] * 2
            terminal = infos[0]["terminal_observation"]
            assert terminal["image"].dtype == np.uint8
            np.testing.assert_array_equal(terminal["sensors"], obs["sensors"][0])
        if 2 < t < 20:  # ... and then fed zeros
            assert not new["image"][[0, 3]].any() and not new["sensors"][[0, 3]].any()
        obs = new
    assert dones.all() and [i for i, info in enumerate(infos) if "episode_summary" in info] == [0, 3]
    assert not infos[0]["terminal_observation"]["image"].any()  # the waiting robot's zeros
    assert infos[1]["TimeLimit.truncated"] is True
    assert obs["image"].any()  # reset: everybody sees again


def test_box_observations_still_float32_arrays():
    from toy_task import make_factory

    venv = SharedPolicyVecEnv(make_factory(), n_envs=2, seed=0)
    obs = venv.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (6, 2) and obs.dtype == np.float32


def test_epsilon_is_one_in_the_first_episode_then_a_tenth_per_robot(tmp_path, monkeypatch):
    used = []  # (agent-steps done before the vec step, epsilon it acted with)
    predict = EpsilonStepDQN.predict
    monkeypatch.setattr(EpsilonStepDQN, "predict", lambda self, *a, **k: used.append(
        (self.num_timesteps, self.exploration_rate)) or predict(self, *a, **k))
    algo = DQNAlgorithm(Config(**TINY), make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=300, n_envs=2)  # 6 sub-envs; episodes of 20 vec steps at most
    algo.learn(ctx)
    # the copies' first episodes end together (nobody solves the toy at random: checked below)
    first = [m for _, m in ctx.reports][:2]
    assert all(m["length"] == 20 and m["exploration_rate"] == 1.0 for m in first)
    assert all(eps == 1.0 for step, eps in used if step < 120)
    assert all(eps == 0.1 for step, eps in used if step >= 120) and len(used) == 50

    # per robot, not one coin for the whole batch
    model = algo.model
    obs = {"image": np.zeros((3000, 12, 16, 16), np.uint8), "sensors": np.zeros((3000, 10), np.float32)}
    greedy, _ = model.predict(obs, deterministic=True)
    explored, _ = model.predict(obs, deterministic=False)
    assert 0.04 < np.mean(explored != greedy) < 0.1  # 0.1 x 2/3 of random picks differ


def test_tiny_training_run_reports_saves_loads_resumes_and_acts(tmp_path):
    config = Config(**TINY, save_replay_buffer=True)
    algo = DQNAlgorithm(config, make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=600, n_envs=2, checkpoint_every=300, stop_after=400)
    algo.learn(ctx)
    net = algo.model.q_net
    assert isinstance(net.features_extractor, CameraFeatures)
    assert isinstance(algo.model.policy.optimizer, torch.optim.RMSprop)
    assert algo.model.policy.optimizer.defaults["centered"] and algo.model.batch_size == 32
    assert sum(isinstance(m, torch.nn.Conv2d) for m in net.modules()) == 4
    assert [m.out_features for m in net.q_net if isinstance(m, torch.nn.Linear)] == [16, 16, 3]
    assert 400 <= algo.steps_done < 406 and ctx.checkpoints == [300]  # 6 agent-steps per vec step
    assert any("stopped" in m for m in ctx.messages)
    episodes = [m for _, m in ctx.reports]
    assert episodes and all({"length", "success", "food_nest_distance", "exploration_rate"} <= set(m) for m in episodes)
    latest = tmp_path / "checkpoints" / "latest"
    assert {"model.zip", "replay_buffer.pkl.gz", "state.json"} <= set(os.listdir(latest))
    assert json.loads((latest / "state.json").read_text())["steps_done"] == algo.steps_done
    stored = algo.model.replay_buffer.pos

    resumed = DQNAlgorithm(config, make_env, seed=0)
    resumed.load(str(latest))
    env = make_env()
    obs, _ = env.reset(seed=1)
    actions = resumed.act(env, obs)  # greedy, from the checkpoint
    assert set(actions) == set(env.agents) and all(type(a) is int and 0 <= a < 3 for a in actions.values())
    assert actions == algo.act(env, obs)
    ctx2 = FakeContext(tmp_path, total_steps=600, n_envs=2)
    resumed.learn(ctx2)
    assert resumed.steps_done >= 600 and ctx2.progress_steps[0] > algo.steps_done
    assert resumed.model.replay_buffer.pos == stored + (resumed.steps_done - algo.steps_done) // 6
    assert resumed.model.exploration_rate == 0.1  # the first episodes were played before the stop

    # A checkpoint of an older version (SB3's plain pickle, signed so) still loads its buffer.
    import shutil

    from plugins.sb3 import continuation as cont
    old = tmp_path / "old"
    shutil.copytree(latest, old)
    (old / "replay_buffer.pkl.gz").unlink()
    algo.model.save_replay_buffer(str(old / "replay_buffer.pkl"))
    state = json.loads((old / "state.json").read_text())
    files = sorted(f for f in os.listdir(old) if f != "state.json" and f != cont.MANIFEST)
    (old / "state.json").write_text(json.dumps(cont.sign(state, str(old), files)))
    again = DQNAlgorithm(config, make_env, seed=0)
    again.load(str(old))
    assert again.model.replay_buffer.pos == algo.model.replay_buffer.pos == stored
    assert np.array_equal(again.model.replay_buffer.actions, algo.model.replay_buffer.actions)

    # A finished run's archive leaves the buffer out of final/ (training_only): it still acts.
    assert "final/replay_buffer.pkl.gz" in DQNAlgorithm.training_only
    (old / "replay_buffer.pkl").unlink()
    bare = DQNAlgorithm(config, make_env, seed=0)
    bare.load(str(old))
    assert bare.act(env, obs) == algo.act(env, obs)


def test_runs_on_key_to_door_through_the_runner(tmp_path):
    from harness import run as runner

    pm, registry = build_plugins(builtin=("plugins.backends.pymunk_backend", "tasks.key_to_door", "plugins.dqn"),
                                 entry_points=False)
    spec = runner.RunSpec(task="key_to_door", algo="dqn", steps=320, sections={
        "task": {"max_steps": 20, "n_robots": 4},
        "dqn": {"hidden_units": 16, "learning_starts": 80, "buffer_size": 1000},
        "run": {"eval_episodes": 1, "progress": False, "n_envs": 2}})
    result = runner.run(spec, results=tmp_path, pm=pm, registry=registry)
    assert result.exit_code == 0, (result.record, (result.run_dir / "log.txt").read_text())
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and {r["exploration_rate"] for r in rows} == {1.0, 0.1}  # 2 copies x 2 episodes
    assert result.evaluation.episodes[0]["length"] == 20
