"""The ``dne`` plugin on a toy task with collective_transport's observation layout.

The toy task lives in tests/toy_task.py with the others.
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch
from gymnasium import spaces

from harness.config import build
from harness.plugins import build as build_plugins
from plugins.dne import (INIT, Config, DNEAlgorithm, build_net, derived_seed, genome_from_chain, initial_weights,
                         mutate, next_generation,
                         play)
from plugins.nets import CameraNet, batch_observations
from toy_task import CameraGoal, make_env

from toy_task import FakeContext



SMALL = dict(hidden_units=16, conv_channels=8, population_size=6, workers=1, progress=False)


def test_registered_with_thesis_defaults():
    _, registry = build_plugins(builtin=("plugins.dne",), entry_points=False)
    assert registry.algorithm("dne") is DNEAlgorithm
    assert DNEAlgorithm.supports(CameraGoal) is None
    c = build(Config, {}, "dne")
    assert (c.population_size, c.parents, c.sigma, c.episodes_per_individual) == (24, 2, 0.02, 1)
    assert (c.conv_channels, c.patience, c.workers, c.sample_actions) == (64, 0, 0, False)
    assert c.init == "lecun"   # the thesis's framework (Chainer) initialises layers so


def test_camera_net_shapes():
    space = CameraGoal()._obs_space
    for side, conv_features in ((16, 64), (32, 256), (128, 4096)):
        s = spaces.Dict({"image": spaces.Box(0, 255, (12, side, side), np.uint8), "sensors": space["sensors"]})
        net = CameraNet(s, 3, hidden_units=8)
        assert net.encoder.out_dim == conv_features + 10
        convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
        assert len(convs) == 4 and all(m.kernel_size == (4, 4) and m.stride == (2, 2) for m in convs)
        assert all(m.out_channels == 64 for m in convs)
        obs = {"image": torch.zeros(5, 12, side, side, dtype=torch.uint8), "sensors": torch.zeros(5, 10)}
        assert net(obs).shape == (5, 3)
    mlp = CameraNet(spaces.Box(-1, 1, (64,), np.float32), 7, hidden_units=8)  # key_to_door's observation
    assert not any(isinstance(m, torch.nn.Conv2d) for m in mlp.modules()) and mlp(torch.zeros(2, 64)).shape == (2, 7)
    with pytest.raises(ValueError, match="too small"):
        CameraNet(spaces.Dict({"image": spaces.Box(0, 255, (12, 8, 8), np.uint8)}), 3)


def test_next_generation_elite_parents_and_sigma():
    rng = np.random.default_rng(0)
    population = rng.normal(size=(24, 5000)).astype(np.float32)
    fitness = rng.normal(size=24)
    top2 = np.argsort(-fitness)[:2]
    children, lineage = next_generation(population, fitness, np.random.default_rng(1), parents=2,
                                        sigma=0.02)
    np.testing.assert_array_equal(children[0], population[top2[0]])  # the elite, bit for bit
    assert lineage[0] == (int(top2[0]), None)
    # each child is its parent mutated by its own seed: rebuilt from the lineage, bit for bit
    for child, (parent, seed) in zip(children[1:], lineage[1:]):
        assert parent in top2 and 0 <= seed < 2 ** 32
        np.testing.assert_array_equal(child, mutate(population[parent], seed, 0.02))
    assert len({seed for _, seed in lineage[1:]}) == len(lineage) - 1
    used, noise = [], []
    for child in children[1:]:
        distances = np.linalg.norm(population - child, axis=1)
        parent = int(np.argmin(distances))
        assert parent in top2  # only the T best breed
        others = np.delete(distances, parent)
        assert others.min() > 50 * distances[parent]  # far from everyone but its parent
        used.append(parent)
        noise.append((child - population[parent]) / 0.02)
    noise = np.concatenate(noise)
    assert abs(noise.mean()) < 0.01 and abs(noise.std() - 1.0) < 0.01  # epsilon ~ N(0, 1), sigma = 0.02
    assert set(used) == set(top2.tolist())  # a uniform choice picks both (chance of not: 2^-22)
    again, _ = next_generation(population, fitness, np.random.default_rng(1), parents=2, sigma=0.02)
    np.testing.assert_array_equal(children, again)
    # a re-evaluated elite (dne.elite_candidates) is carried over and ranks first among the parents
    weak = int(np.argsort(-fitness)[10])
    chosen, _ = next_generation(population, fitness, np.random.default_rng(1), parents=2, sigma=0.02,
                                elite=weak)
    np.testing.assert_array_equal(chosen[0], population[weak])
    parents = {int(np.argmin(np.linalg.norm(population - child, axis=1))) for child in chosen[1:]}
    assert parents == {weak, int(top2[0])}


def test_initial_weights_lecun_and_torch():
    env = make_env()
    state = torch.random.get_rng_state()
    for init in ("lecun", "torch"):
        c = build(Config, {"init": init, "hidden_units": 64, "conv_channels": 8}, "dne")
        w = initial_weights(env, c, seed=0, individual=3)
        np.testing.assert_array_equal(w, initial_weights(env, c, seed=0, individual=3))
        assert not np.array_equal(w, initial_weights(env, c, seed=0, individual=4))
        net = build_net(env, c)
        torch.nn.utils.vector_to_parameters(torch.from_numpy(w), net.parameters())
        layers = [m for m in net.modules() if isinstance(m, (torch.nn.Linear, torch.nn.Conv2d))]
        if init == "lecun":   # Chainer's defaults: N(0, 1/fan_in) weights, zero biases
            assert all((m.bias == 0).all() for m in layers)
            for m in layers:
                if m.weight.numel() >= 1000:
                    fan_in = m.weight[0].numel()
                    assert float(m.weight.std()) == pytest.approx(fan_in ** -0.5, rel=0.1)
        else:                 # PyTorch's own initialisation, as before the option existed
            torch.manual_seed(derived_seed(0, INIT, 3))
            expected = torch.nn.utils.parameters_to_vector(build_net(env, c).parameters()).detach().numpy()
            np.testing.assert_array_equal(w, expected)
            torch.random.set_rng_state(state)
    assert torch.equal(torch.random.get_rng_state(), state)   # the global torch RNG is left alone


def test_fitness_is_the_reward_summed_over_robots_and_one_forward_per_step(monkeypatch):
    env = make_env()
    net = CameraNet(env.observation_space("robot_0"), 3, hidden_units=16, conv_channels=8)
    params = torch.nn.utils.parameters_to_vector(net.parameters()).detach().numpy().copy()
    calls = []
    forward = CameraNet.forward
    monkeypatch.setattr(CameraNet, "forward", lambda self, obs: calls.append(1) or forward(self, obs))
    result = play(env, net, params, [7], sample_actions=False)
    assert len(calls) == env.t  # one batched pass per env step for all robots
    assert result["agent_steps"] == env.t * 3

    # the same episode by hand: one robot at a time, rewards summed over robots
    replay = make_env()
    obs, _ = replay.reset(seed=7)
    total = 0.0
    with torch.no_grad():
        while replay.agents:
            actions = {a: int(net(batch_observations(obs, [a], replay.observation_space(a))).argmax())
                       for a in replay.agents}
            obs, rewards, *_ = replay.step(actions)
            total += sum(rewards.values())
    assert result["fitness"] == pytest.approx(total)
    assert result["summary"] == replay.episode_summary()


def test_generation_reports_checkpoints_and_counts_agent_steps(tmp_path, monkeypatch):
    calls = []
    forward = CameraNet.forward
    monkeypatch.setattr(CameraNet, "forward", lambda self, obs: calls.append(1) or forward(self, obs))
    algo = DNEAlgorithm(Config(**SMALL, max_generations=2), make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=10 ** 9)
    algo.learn(ctx)
    assert algo.generation == 2
    assert algo.steps_done == 3 * len(calls)  # every robot of every step of every individual
    assert [m["generation"] for _, m in ctx.reports] == [1, 2]
    step, m = ctx.reports[-1]
    assert step == algo.steps_done == ctx.progress_steps[-1]
    assert m["fitness_best"] == algo.fitness.max() and m["fitness_best_ever"] >= m["fitness_best"]
    assert {"fitness_mean", "fitness_std", "food_nest_distance", "population_mean_food_nest_distance",
            "length", "success", "return_mean"} <= set(m)
    assert any("max_generations" in msg for msg in ctx.messages)
    latest = tmp_path / "checkpoints" / "latest"
    state = json.loads((latest / "state.json").read_text())
    assert state["generation"] == 2 and state["steps_done"] == algo.steps_done
    with np.load(latest / "population.npz") as data:
        assert "population" not in data  # genomes as seed chains (Such et al.), not weights
        ends = np.cumsum(data["chain_lengths"])
        chains = [data["chains"][e - n:e].tolist() for e, n in zip(ends, data["chain_lengths"])]
        np.testing.assert_array_equal(data["fitness"], algo.fitness)
    assert chains == algo.chains and len(chains) == SMALL["population_size"]
    assert all(1 <= len(c) <= 2 for c in chains) and any(len(c) == 2 for c in chains)
    env = make_env()
    n_params = algo.population.shape[1]
    for chain, genome in zip(chains, algo.population):  # rebuilt bit for bit from its seeds
        np.testing.assert_array_equal(genome_from_chain(env, algo.config, chain), genome)
    assert (latest / "population.npz").stat().st_size < n_params * 4  # smaller than one genome
    # every individual, each generation: fitness and summary in population order
    lines = [json.loads(x) for x in (tmp_path / "individuals.jsonl").read_text().splitlines()]
    assert [x["generation"] for x in lines] == [1, 2]
    assert lines[-1]["fitness"] == algo.fitness.tolist()
    assert len(lines[-1]["summary"]["food_nest_distance"]) == SMALL["population_size"]
    elite = int(np.argmax(lines[-1]["fitness"]))
    assert lines[-1]["summary"]["food_nest_distance"][elite] == m["food_nest_distance"]
    assert min(lines[-1]["summary"]["food_nest_distance"]) == m["population_min_food_nest_distance"]

    # act: the elite, greedy, batched over the live robots
    env = make_env()
    obs, _ = env.reset(seed=3)
    actions = algo.act(env, obs)
    assert set(actions) == set(env.agents) and all(type(a) is int for a in actions.values())
    restored = DNEAlgorithm(Config(**SMALL), make_env, seed=0)
    restored.load(str(latest))
    assert restored.act(env, obs) == actions


def test_resume_continues_with_the_same_rng_stream(tmp_path):
    straight = DNEAlgorithm(Config(**SMALL, max_generations=4), make_env, seed=3)
    straight.learn(FakeContext(tmp_path / "a", total_steps=10 ** 9))

    first = DNEAlgorithm(Config(**SMALL, max_generations=2), make_env, seed=3)
    first.learn(FakeContext(tmp_path / "b", total_steps=10 ** 9))
    resumed = DNEAlgorithm(Config(**SMALL, max_generations=4), make_env, seed=3)
    resumed.load(str(tmp_path / "b" / "checkpoints" / "latest"))
    assert resumed.generation == 2 and resumed.steps_done == first.steps_done
    # a generation-3 line left by a run killed before it saved that generation, cut mid-write
    with open(tmp_path / "b" / "individuals.jsonl", "a") as f:
        f.write('{"generation": 3, "fitness": [1.0]}\n{"generation": 4, "fitn')
    ctx = FakeContext(tmp_path / "b", total_steps=10 ** 9)
    resumed.learn(ctx)
    assert [m["generation"] for _, m in ctx.reports] == [3, 4]  # went on at the next generation
    np.testing.assert_array_equal(resumed.population, straight.population)
    np.testing.assert_array_equal(resumed.fitness, straight.fitness)
    assert resumed.rng.bit_generator.state == straight.rng.bit_generator.state
    assert resumed.steps_done == straight.steps_done
    # the stale lines are gone; the file is the straight run's
    assert (tmp_path / "b" / "individuals.jsonl").read_text() == (tmp_path / "a" / "individuals.jsonl").read_text()


def test_should_stop_between_and_within_generations(tmp_path):
    algo = DNEAlgorithm(Config(**SMALL), make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=10 ** 9, stop_after=1)  # true once a generation is reported
    algo.learn(ctx)
    assert algo.generation == 1 and len(ctx.reports) == 1

    class StopMidGeneration(FakeContext):
        polls = 0

        def should_stop(self):
            self.polls += 1
            return self.polls > 3  # the first poll is before the generation starts

    latest = tmp_path / "checkpoints" / "latest"
    before = (latest / "population.npz").read_bytes()
    ctx = StopMidGeneration(tmp_path, total_steps=10 ** 9)
    algo.learn(ctx)
    assert algo.generation == 1 and not ctx.reports  # the half-done generation is dropped
    assert (latest / "population.npz").read_bytes() == before
    state = algo.rng.bit_generator.state
    algo.learn(FakeContext(tmp_path, total_steps=10 ** 9, stop_after=1))  # ... and done again in full
    assert algo.generation == 2 and algo.rng.bit_generator.state != state


def test_budget_patience_and_parallel_workers_agree(tmp_path):
    inline = DNEAlgorithm(Config(**{**SMALL, "population_size": 4}), make_env, seed=5)
    inline.learn(FakeContext(tmp_path / "one", total_steps=1))  # budget: one generation, then stop
    assert inline.generation == 1
    parallel = DNEAlgorithm(Config(**{**SMALL, "population_size": 4, "workers": 2}), make_env, seed=5)
    parallel.learn(FakeContext(tmp_path / "two", total_steps=1))
    np.testing.assert_array_equal(parallel.fitness, inline.fitness)
    np.testing.assert_array_equal(parallel.population, inline.population)
    assert parallel.steps_done == inline.steps_done

    patient = DNEAlgorithm(Config(**SMALL, patience=2, max_generations=30), make_env, seed=5)
    ctx = FakeContext(tmp_path / "p", total_steps=10 ** 9)
    patient.learn(ctx)
    best = [m["fitness_best"] for _, m in ctx.reports]
    assert patient.generation < 30 and any("not improved for 2" in m for m in ctx.messages)
    assert max(best[-2:]) <= max(best[:-2]) < best[-3] + 1e-12  # the record, then two without one


def mean_distance(act, episodes=30, seed=10_000) -> float:
    """Mean final robot-goal distance of ``act(env, obs)`` over fixed toy episodes."""
    distances = []
    for k in range(episodes):
        env = make_env()
        obs, _ = env.reset(seed=seed + k)
        while env.agents:
            obs, *_ = env.step(act(env, obs))
        distances.append(env.episode_summary()["food_nest_distance"])
    return float(np.mean(distances))


def test_learns_the_toy_task(tmp_path):
    config = dict(SMALL, population_size=12, sigma=0.1, episodes_per_individual=2)
    first = DNEAlgorithm(Config(**config, max_generations=1), make_env, seed=0)
    first.learn(FakeContext(tmp_path / "1", total_steps=10 ** 9))
    algo = DNEAlgorithm(Config(**config, max_generations=6), make_env, seed=0)
    algo.learn(FakeContext(tmp_path / "6", total_steps=10 ** 9))
    rng = np.random.default_rng(0)
    random = mean_distance(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    before, after = mean_distance(first.act), mean_distance(algo.act)
    # measured over seeds 0-5: random 3.9; the first elite 2.6-5.4; after 6 generations 0-1.8 (3 s)
    assert after < min(2.5, before - 1.0, random - 1.0), (random, before, after)


def test_runs_on_key_to_door_through_the_runner(tmp_path):
    from harness import run as runner

    pm, registry = build_plugins(builtin=("plugins.backends.pymunk_backend", "tasks.key_to_door", "plugins.dne"),
                                 entry_points=False)
    spec = runner.RunSpec(task="key_to_door", algo="dne", steps=1, sections={
        "task": {"max_steps": 10, "n_robots": 4},
        "dne": {"population_size": 3, "hidden_units": 16, "workers": 1, "progress": False},
        "run": {"eval_episodes": 1, "progress": False}})
    resolved = runner.resolve(spec, registry)
    pickle.loads(pickle.dumps(resolved.make_env))  # what worker processes get
    result = runner.run(spec, results=tmp_path, pm=pm, registry=registry)
    assert result.exit_code == 0, (result.record, (result.run_dir / "log.txt").read_text())
    rows = [json.loads(line) for line in (result.run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["generation"] for r in rows] == [1] and rows[0]["step"] == 3 * 10 * 4
    assert (result.run_dir / "final" / "population.npz").exists()
    assert result.evaluation.episodes[0]["length"] == 10


def test_executor_ray_without_ray_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    import sys

    from harness import run as runner
    from harness.cli import main
    from harness.errors import UsageError

    plugins = build_plugins(builtin=("plugins.backends.pymunk_backend", "tasks.key_to_door", "plugins.dne"),
                            entry_points=False)
    spec = runner.RunSpec(task="key_to_door", algo="dne", steps=1, sections={
        "dne": {"executor": "ray", "population_size": 3}})
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(UsageError, match=r"pip install 'harness-marl\[ray\]'"):
        runner.resolve(spec, plugins[1])
    assert main(["run", "--task", "key_to_door", "--algo", "dne", "--set", "dne.executor=ray",
                 "--results", str(tmp_path)], plugins=plugins) == 2
    assert "dne.executor=ray needs Ray" in capsys.readouterr().err
    assert not list(tmp_path.glob("runs/*"))  # nothing started
    from harness.config import ConfigError

    with pytest.raises(ConfigError, match="'dne.executor': 'dask'; expected one of 'processes', 'ray'"):
        runner.resolve(runner.RunSpec(task="key_to_door", algo="dne", sections={
            "dne": {"executor": "dask"}}), plugins[1])


def test_bfloat16_scores_are_float32_ones_rounded_and_runs_agree_across_workers(tmp_path):
    from plugins.dne import action_scores, bfloat16_copy

    env = make_env()
    net = build_net(env, Config(**SMALL))
    obs, _ = env.reset(seed=3)
    x = batch_observations(obs, list(obs), env.observation_space("robot_0"))
    with torch.no_grad():
        exact, fast = action_scores(net, x), action_scores(net, x, "bfloat16")
        rounded_once = action_scores(bfloat16_copy(net), x, "bfloat16")
    assert fast.dtype == torch.float32 and fast.shape == exact.shape
    # weights rounded once give autocast's scores to the bit, and leave the network as it was
    assert torch.equal(rounded_once, fast)
    assert next(net.parameters()).dtype == torch.float32 and torch.equal(action_scores(net, x), exact)
    assert not torch.equal(fast, exact)  # it is another arithmetic
    np.testing.assert_allclose(fast.numpy(), exact.numpy(), atol=0.05 * float(exact.abs().max()) + 1e-3)

    config = dict(SMALL, population_size=4, precision="bfloat16")
    inline = DNEAlgorithm(Config(**config), make_env, seed=5)
    inline.learn(FakeContext(tmp_path / "one", total_steps=1))
    parallel = DNEAlgorithm(Config(**{**config, "workers": 2}), make_env, seed=5)
    parallel.learn(FakeContext(tmp_path / "two", total_steps=1))
    np.testing.assert_array_equal(parallel.fitness, inline.fitness)
    # the elite acts with the arithmetic it was selected with
    replay = make_env()
    obs, _ = replay.reset(seed=11)
    net = build_net(replay, Config(**config))
    torch.nn.utils.vector_to_parameters(torch.from_numpy(inline.elite().copy()), net.parameters())
    with torch.no_grad():
        want = action_scores(net, batch_observations(obs, list(obs), replay.observation_space("robot_0")),
                             "bfloat16").argmax(1).tolist()
    assert list(inline.act(replay, obs).values()) == want


@pytest.mark.parametrize("native", [True, False])
def test_bfloat16_without_native_support_is_warned_of(tmp_path, monkeypatch, native):
    import plugins.dne as dne

    monkeypatch.setattr(dne, "native_bfloat16", lambda: native)
    for precision in ("bfloat16", "float32"):
        ctx = FakeContext(tmp_path / precision, total_steps=1)
        DNEAlgorithm(Config(**SMALL, precision=precision), make_env, seed=0).learn(ctx)
        warned = [m for m in ctx.messages if "without native bfloat16" in m]
        assert len(warned) == (precision == "bfloat16" and not native), ctx.messages


@pytest.mark.parametrize("layout", ["camera_and_sensors", "camera", "vector"])
def test_bfloat16_copy_gives_autocasts_scores_to_the_bit(layout):
    from plugins.dne import action_scores, bfloat16_copy

    image = spaces.Box(0, 255, (12, 16, 16), np.uint8)
    space = {"camera_and_sensors": spaces.Dict({"image": image, "sensors": spaces.Box(0, 1, (10,), np.float32)}),
             "camera": image, "vector": spaces.Box(-1, 1, (40,), np.float32)}[layout]
    for seed in range(3):
        torch.manual_seed(seed)
        space.seed(seed)
        net = CameraNet(space, 3, hidden_units=32, conv_channels=8)
        x = batch_observations({f"r{i}": space.sample() for i in range(9)}, [f"r{i}" for i in range(9)], space)
        with torch.no_grad():
            autocast = action_scores(net, x, "bfloat16")
            copied = action_scores(bfloat16_copy(net), x, "bfloat16")
        assert torch.equal(copied, autocast)


def test_learns_the_toy_task_in_bfloat16(tmp_path):
    config = dict(SMALL, population_size=12, sigma=0.1, episodes_per_individual=2, precision="bfloat16")
    algo = DNEAlgorithm(Config(**config, max_generations=6), make_env, seed=0)
    algo.learn(FakeContext(tmp_path / "6", total_steps=10 ** 9))
    rng = np.random.default_rng(0)
    random = mean_distance(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    after = mean_distance(algo.act)
    assert after < min(2.5, random - 1.0), (random, after)


def test_elite_candidates_reevaluate_and_carry_over_the_best_mean(tmp_path):
    config = Config(**SMALL, max_generations=3, elite_candidates=2, elite_episodes=2)
    algo = DNEAlgorithm(config, make_env, seed=2)
    ctx = FakeContext(tmp_path / "a", total_steps=10 ** 9)
    algo.learn(ctx)
    lines = [json.loads(x) for x in (tmp_path / "a" / "individuals.jsonl").read_text().splitlines()]
    for g, line in enumerate(lines, start=1):
        chosen = line["elite"]
        order = [int(i) for i in np.argsort(-np.array(line["fitness"]), kind="stable")[:2]]
        # the two fittest, and from generation 2 on the elite carried over (index 0)
        assert chosen["candidates"] == order + ([0] if g > 1 and 0 not in order else [])
        assert chosen["chosen"] == chosen["candidates"][int(np.argmax(chosen["fitness"]))]
        assert len(chosen["summary"]["food_nest_distance"]) == len(chosen["candidates"])
    # the chosen one is what the next generation carries over and what acts
    assert algo.elite_index == lines[-1]["elite"]["chosen"]
    np.testing.assert_array_equal(algo.elite(), algo.population[algo.elite_index])
    _, m = ctx.reports[-1]
    j = lines[-1]["elite"]["candidates"].index(algo.elite_index)
    assert m["elite_mean_fitness"] == lines[-1]["elite"]["fitness"][j]
    # a candidate's mean is play() on the generation's elite seeds
    cand = lines[0]["elite"]["candidates"][0]
    first = DNEAlgorithm(config, make_env, seed=2)
    env = make_env()
    population = first._initial_population(env)
    again = play(env, build_net(env, config), population[cand], first._elite_seeds(0), False)
    assert again["fitness"] == lines[0]["elite"]["fitness"][0]
    # the extra episodes count as agent-steps; generation 1 itself is the plain run's
    plain = DNEAlgorithm(Config(**SMALL, max_generations=1), make_env, seed=2)
    plain.learn(FakeContext(tmp_path / "p", total_steps=10 ** 9))
    one = DNEAlgorithm(Config(**SMALL, max_generations=1, elite_candidates=2, elite_episodes=2), make_env, seed=2)
    one.learn(FakeContext(tmp_path / "o", total_steps=10 ** 9))
    np.testing.assert_array_equal(one.fitness, plain.fitness)       # generation 1 is the same
    assert one.steps_done > plain.steps_done
    # resumed from a checkpoint, the run goes on as the straight one
    part = DNEAlgorithm(Config(**SMALL, max_generations=2, elite_candidates=2, elite_episodes=2), make_env, seed=2)
    part.learn(FakeContext(tmp_path / "b", total_steps=10 ** 9))
    resumed = DNEAlgorithm(config, make_env, seed=2)
    resumed.load(str(tmp_path / "b" / "checkpoints" / "latest"))
    assert resumed.elite_index == part.elite_index
    resumed.learn(FakeContext(tmp_path / "b", total_steps=10 ** 9))
    np.testing.assert_array_equal(resumed.population, algo.population)
    assert resumed.elite_index == algo.elite_index and resumed.steps_done == algo.steps_done
