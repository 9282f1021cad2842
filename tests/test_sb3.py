"""The SB3 glue (plugins/sb3/): the core reads without it, and a new SB3 algorithm is a few lines."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from dataclasses import dataclass

import pytest
from stable_baselines3 import A2C

from harness.config import option
from plugins.sb3.base import SB3Algorithm

from toy_task import FakeContext, GoToGoal

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _import_with_blocked(modules: str, blocked: tuple[str, ...]) -> subprocess.CompletedProcess:
    """Import ``modules`` (a Python expression giving names) in a fresh interpreter in
    which importing any of ``blocked`` fails."""
    code = (f"import sys\nfor name in {blocked!r}: sys.modules[name] = None\n"
            "import importlib\n"
            f"for name in {modules}: importlib.import_module(name)\n")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": ROOT})


def test_the_core_imports_no_stable_baselines3():
    every_module = ("['harness.' + m.name for m in __import__('pkgutil').iter_modules("
                    "__import__('harness').__path__) if m.name != '__main__']")
    done = _import_with_blocked(every_module, ("stable_baselines3",))
    assert done.returncode == 0, done.stderr


def test_the_self_play_schedule_imports_no_framework():
    """harness.selfplay needs no SB3 (any algorithm may use it); its Elo rule is the
    leaderboard's (leaderboard.ratings, the ground floor, which needs none either)."""
    done = _import_with_blocked("['harness.selfplay', 'leaderboard.ratings']",
                                ("stable_baselines3", "torch"))
    assert done.returncode == 0, done.stderr


@dataclass
class A2CConfig:
    learning_rate: float = option(7e-4, "RMSprop learning rate.")
    n_steps: int = option(5, "Vec steps per update.")
    device: str = option("cpu", "Torch device.")


class A2CAlgorithm(SB3Algorithm):
    """All a subclass must say: the SB3 class and its hyperparameters."""

    name = "a2c_toy"
    Config = A2CConfig
    sb3_class = A2C

    def _hyperparameters(self, num_envs):
        return dict(learning_rate=self.config.learning_rate, n_steps=self.config.n_steps)


def make_env(seed):
    return GoToGoal()


def test_a_minimal_subclass_trains_checkpoints_resumes_and_acts(tmp_path):
    algo = A2CAlgorithm(A2CConfig(), make_env, seed=0)
    ctx = FakeContext(tmp_path, total_steps=600, stop_after=300, checkpoint_every=150)
    algo.learn(ctx)
    assert 300 <= algo.steps_done < 306 and ctx.checkpoints == [150, 300]  # 6 sub-envs
    assert any("a2c_toy: stopped" in m for m in ctx.messages)
    assert [m for _, m in ctx.reports] and all("success" in m for _, m in ctx.reports)
    latest = tmp_path / "checkpoints" / "latest"
    state = json.loads((latest / "state.json").read_text())
    assert state["algorithm"] == "a2c_toy" and state["steps_done"] == algo.steps_done
    assert len(state["episode_counts"]) == 2 and sorted(os.listdir(latest)) == ["model.zip", "state.json"]
    with zipfile.ZipFile(latest / "model.zip") as z:  # deflated, SB3's members all there
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
        assert {"data", "policy.pth", "policy.optimizer.pth"} <= set(z.namelist())

    resumed = A2CAlgorithm(A2CConfig(), make_env, seed=0)
    resumed.load(str(latest))
    env = GoToGoal()
    obs, _ = env.reset(seed=1)
    assert resumed.act(env, obs) == algo.act(env, obs)  # the model read lazily from model.zip
    ctx2 = FakeContext(tmp_path, total_steps=600)
    resumed.learn(ctx2)
    assert resumed.steps_done >= 600 and ctx2.progress_steps[0] > algo.steps_done
    assert all(n >= k for n, k in zip(resumed.venv.episode_counts, state["episode_counts"]))


def test_act_before_learn_or_load_and_a_checkpoint_without_model(tmp_path):
    algo = A2CAlgorithm(A2CConfig(), make_env, seed=0)
    env = GoToGoal()
    obs, _ = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="a2c_toy: act.. before learn.. or load"):
        algo.act(env, obs)
    with pytest.raises(RuntimeError, match="nothing to save"):
        algo.save(str(tmp_path))
    (tmp_path / "state.json").write_text(json.dumps({"steps_done": 5}))
    with pytest.raises(FileNotFoundError, match="no model.zip"):
        algo.load(str(tmp_path))


def test_leaderboard_imports_neither_torch_nor_harness():
    import subprocess
    import sys

    code = ("import sys, leaderboard, leaderboard.store, leaderboard.ratings, leaderboard.report; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'harness', "
            "'stable_baselines3'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_fast_multicategorical_is_sb3s_distribution_with_finite_gradients():
    import torch
    from stable_baselines3.common.distributions import MultiCategoricalDistribution

    from plugins.sb3.distributions import FastMultiCategorical

    torch.manual_seed(0)
    dims = [3, 3, 3, 2]
    logits = torch.randn(6, sum(dims), requires_grad=True)
    sb3 = MultiCategoricalDistribution(dims).proba_distribution(logits)
    fast = FastMultiCategorical(dims).proba_distribution(logits)
    actions = sb3.sample()
    assert torch.allclose(sb3.log_prob(actions), fast.log_prob(actions))
    assert torch.allclose(sb3.entropy(), fast.entropy())
    assert torch.equal(sb3.mode(), fast.mode())
    (fast.log_prob(actions).sum() + fast.entropy().sum()).backward()
    assert torch.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0
    # Sampling follows the probabilities of each branch.
    many = FastMultiCategorical(dims).proba_distribution(logits[:1].detach().repeat(20_000, 1))
    drawn = many.sample()
    assert drawn.shape == (20_000, 4) and (drawn < torch.tensor(dims)).all()
    freq = torch.stack([(drawn[:, 3] == k).float().mean() for k in range(2)])
    assert torch.allclose(freq, torch.softmax(logits[0, 9:].detach(), -1), atol=0.02)


def test_fast_categorical_is_torchs_categorical_bit_for_bit():
    """The Discrete distribution swapped in for speed computes what SB3's computes: the same
    log-probabilities, entropies, modes, gradients and (from one generator state) samples."""
    import torch
    from stable_baselines3.common.distributions import CategoricalDistribution

    from plugins.sb3.distributions import FastCategorical

    torch.manual_seed(0)
    logits = torch.randn(128, 7) * 3
    a_in, b_in = logits.clone().requires_grad_(), logits.clone().requires_grad_()
    sb3 = CategoricalDistribution(7).proba_distribution(a_in)
    fast = FastCategorical(7).proba_distribution(b_in)
    torch.manual_seed(1)
    drawn_sb3 = sb3.sample()
    torch.manual_seed(1)
    drawn_fast = fast.sample()
    assert torch.equal(drawn_sb3, drawn_fast) and drawn_fast.shape == (128,)
    assert torch.equal(sb3.log_prob(drawn_sb3), fast.log_prob(drawn_sb3))
    assert torch.equal(sb3.entropy(), fast.entropy())
    assert torch.equal(sb3.mode(), fast.mode())
    (sb3.log_prob(drawn_sb3).sum() + sb3.entropy().sum()).backward()
    (fast.log_prob(drawn_sb3).sum() + fast.entropy().sum()).backward()
    assert torch.equal(a_in.grad, b_in.grad)
