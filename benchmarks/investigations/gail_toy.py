"""GAIL alone (no environment reward) imitating a scripted expert on the 1-D toy of
``tests/test_gail.py``, per seed: action agreement with the expert and return, against
uniform random actions.

    OMP_NUM_THREADS=1 python -m benchmarks.investigations.gail_toy --seeds 0 1 2 3
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

import test_gail as toy  # noqa: E402

from plugins.ppo_gail import Config, PPOGAILAlgorithm  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--gail-learning-rate", type=float, default=1e-3)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    toy.record_expert(tmp / "expert.npz", episodes=40)
    rng = np.random.default_rng(0)
    chance, random_return = toy.play(lambda env, obs: {a: int(rng.integers(3)) for a in obs})
    print(f"uniform random: agreement {chance:.2f}, return per robot {random_return:.2f}")
    print("| seed | agreement with the expert | return per robot |\n|---|---|---|")
    for seed in args.seeds:
        config = Config(gail_demos=str(tmp / "expert.npz"), gail_use_actions=True,
                        gail_hidden_units=64, hidden_units=64, buffer_size=1024, batch_size=128,
                        n_epochs=4, learning_rate=1e-3, ent_coef=0.0, gamma=0.9, gail_gamma=0.9,
                        gail_learning_rate=args.gail_learning_rate)
        algo = PPOGAILAlgorithm(config, toy.make_forever, seed=seed)
        algo.learn(toy.FakeContext(tmp / f"s{seed}", total_steps=args.steps, n_envs=4))
        agreement, ret = toy.play(algo.act)
        print(f"| {seed} | {agreement:.2f} | {ret:.2f} |", flush=True)


if __name__ == "__main__":
    main()
