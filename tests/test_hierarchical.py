"""hrl and hil (plugins/hierarchical.py): sub-controller stages, switching, gathered demos."""

from __future__ import annotations

import pytest

from harness import plugins
from harness.api import StageResult
from harness.run import RunSpec, open_store, resolve, run
from plugins.hierarchical import HILAlgorithm, HRLAlgorithm, SwitchingTask
from toy_task import FakeContext, KeyCorridor, corridor_plugins

SMALL = ["ppo.hidden_units=32", "ppo.buffer_size=512", "ppo.batch_size=64", "ppo.learning_rate=1e-3",
         "run.eval_episodes=20", "run.n_envs=4"]


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    """hrl with its sub-controllers trained as stages (10,000 agent-steps each), hil reusing
    them, and flat PPO with the sparse reward given at least as many agent-steps of the
    full task as either high-level controller: hrl 10,000 high-level steps of 6-step
    options (60,000 task steps), hil 40,000 (D(s, a): state-only GAIL solves seed 0 but not
    1-3 at this budget, docs/notes/2026-12-key-to-door.md), flat PPO 60,000. Measured: hrl
    and hil 1.0 success, flat PPO 0.0 (it never sees the reward). About a minute on one core."""
    pm, registry = corridor_plugins()
    results = tmp_path_factory.mktemp("corridor")

    def go(algo, steps, sets):
        return run(RunSpec.from_sources(task="key_corridor", algo=algo, steps=steps,
                                        sets=SMALL + sets), results=results, pm=pm, registry=registry)

    hrl = go("hrl", 10_000, ["hier.subcontroller_steps=10000", "hier.option_steps=6"])
    with open_store(results) as store:
        stages = store.stages(hrl.run_id)
    subs = ",".join(s["run_id"] for s in stages)
    hil = go("hil", 40_000, [f"hier.subcontrollers={subs}", "gail.demo_episodes=10",
                             "gail.learning_rate=1e-3", "gail.use_actions=true"])
    flat = go("ppo", 60_000, [])
    return {"results": results, "hrl": hrl, "hil": hil, "ppo": flat, "stages": stages}


def test_hrl_and_hil_solve_the_two_stage_toy_that_flat_sparse_ppo_does_not(corridor):
    success = {k: corridor[k].evaluation.mean()["success"] for k in ("hrl", "hil", "ppo")}
    assert corridor["ppo"].status == "finished" and success["ppo"] <= 0.1, success
    assert success["hrl"] >= 0.9, success
    assert success["hil"] >= 0.9, success


def test_subcontrollers_are_stage_runs_on_their_subtasks(corridor):
    stages = corridor["stages"]
    assert [(s["stage"], s["variant"], s["algo"], s["status"]) for s in stages] == [
        ("key", "key", "ppo", "finished"), ("door", "door", "ppo", "finished")]
    assert [s["config"]["sections"]["task"]["reward"] for s in stages] == ["key", "door"]
    assert all(s["parent_run"] == corridor["hrl"].run_id for s in stages)
    with open_store(corridor["results"]) as store:
        demos = store.demos()
        assert store.stages(corridor["hil"].run_id) == []  # given, not trained again
    # hil recorded each sub-controller on its own sub-task, then the gathered set
    assert [(d["source"], d["variant"]) for d in demos] == [("run", "key"), ("run", "door"),
                                                            ("hil", "key+door")]
    assert demos[2]["agent_steps"] == demos[0]["agent_steps"] + demos[1]["agent_steps"]


def test_switching_task_holds_a_choice_for_an_option_and_sums_its_rewards():
    class Always:
        def __init__(self, action):
            self.action = action

        def act(self, env, observations):
            return dict.fromkeys(observations, self.action)

    env = SwitchingTask(KeyCorridor(config={"size": 2, "n_robots": 1}), [Always(0), Always(2)],
                        option_steps=2)
    obs, _ = env.reset(seed=0)
    assert env.action_space("robot_0").n == 2
    obs, rewards, *_ = env.step({"robot_0": 0})  # two steps left: onto the key cell
    assert obs["robot_0"].tolist() == [-1.0, 1.0] and rewards["robot_0"] == 0.0
    obs, rewards, terms, *_ = env.step({"robot_0": 1})  # two steps right: back to 0
    obs, rewards, terms, *_ = env.step({"robot_0": 1})  # and through the door: home
    assert rewards["robot_0"] == 1.0 and not terms["robot_0"]
    assert env.episode_summary()["success"] == 1.0 and env.episode_summary()["length"] == 6
    while env.agents:  # home until the episode ends, paid nothing more
        obs, rewards, terms, truncs, _ = env.step({"robot_0": 0})
        assert rewards["robot_0"] == 0.0
    assert truncs["robot_0"] and env.inner.t == 50 and obs["robot_0"].tolist() == [1.0, 1.0]


class StageRecorder(FakeContext):
    def __init__(self, run_dir):
        super().__init__(run_dir, total_steps=100)
        self.results_dir = str(run_dir)
        self.stages = []

    def run_stage(self, stage, *, algo, steps, variant=None, sections=None):
        self.stages.append((stage, algo, steps, variant, sections))
        return StageResult(stage, "r", "", "interrupted")


@pytest.mark.parametrize("algo", ["hrl", "hil"])
def test_key_to_door_subcontrollers_keep_the_fixed_button_when_the_high_level_is_random(
        tmp_path, algo):
    registry = plugins.get()[1]
    resolved = resolve(RunSpec.from_sources(task="key_to_door", algo=algo,
                                            sets=["task.button=random"]), registry)
    assert resolved.task_config.button == "random" and resolved.steps == 500_000
    assert resolved.algo_config.hier_subcontroller_steps == 500_000
    algorithm = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    ctx = StageRecorder(tmp_path)
    algorithm.learn(ctx)  # the first stage comes back interrupted: learn returns
    assert algorithm.model is None and algorithm.steps_done == 0
    (stage, sub_algo, steps, variant, sections), = ctx.stages
    assert (stage, sub_algo, steps, variant) == ("opendoor", "ppo", 500_000, "door_opening")
    assert sections["task"]["button"] == "fixed" and sections["task"]["reward"] == "opendoor"


def test_tasks_without_subtasks_are_refused():
    registry = plugins.get()[1]
    why = HRLAlgorithm.supports(registry.task("collective_transport"))
    assert why and "declares its sub-tasks" in why
    assert "no self-play" in HILAlgorithm.supports(registry.task("volleyball"))


class StopAfterFirstRecording(FakeContext):
    """Asked to stop once the first sub-controller's demonstrations are written."""

    def __init__(self, run_dir, results_dir, registry, stop=True):
        super().__init__(run_dir, total_steps=100)
        self.results_dir, self.registry, self.stop = str(results_dir), registry, stop

    def log(self, message):
        self.messages.append(message)

    def should_stop(self):
        return self.stop and any("recording" in m for m in self.messages)


def test_hil_stopped_between_its_recordings_resumes_from_the_recorded_part(corridor, tmp_path):
    registry = corridor_plugins()[1]
    subs = ",".join(s["run_id"] for s in corridor["stages"])
    resolved = resolve(RunSpec.from_sources(task="key_corridor", algo="hil", sets=SMALL + [
        f"hier.subcontrollers={subs}", "gail.demo_episodes=3"]), registry)
    hil = resolved.algo_cls(resolved.algo_config, resolved.make_env, 0)
    gathered = str(tmp_path / "demos.npz")
    ctx = StopAfterFirstRecording(tmp_path, corridor["results"], registry)
    assert hil._record_demos(ctx, gathered) is None  # stopped before the second sub-controller
    first = tmp_path / "demos-key.npz"
    assert first.exists() and not (tmp_path / "demos-door.npz").exists()
    stamp = first.stat().st_mtime_ns
    ctx = StopAfterFirstRecording(tmp_path, corridor["results"], registry, stop=False)
    assert hil._record_demos(ctx, gathered) == gathered
    assert first.stat().st_mtime_ns == stamp  # kept, not recorded again
    assert any("were recorded before" in m for m in ctx.messages)
    assert sum("recording 3 episodes of sub-controller" in m for m in ctx.messages) == 1
    from harness import demos as hdemos

    assert hdemos.load(gathered).episodes == 6
