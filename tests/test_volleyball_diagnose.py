"""The probes of ``benchmarks/investigations/volleyball_diagnose.py``
(docs/notes/2026-12-volleyball.md, "volleyball PPO-dense: why it learns nothing"): the ``onto``
serve drops the ball onto a blue agent, and ``dist_scale`` rescales only the ball's relative
position."""

import numpy as np

from benchmarks.investigations.volleyball_diagnose import make_env_fn


def test_onto_serve_drops_the_ball_onto_a_blue_agent():
    env = make_env_fn("onto", 20.0)(0)
    for seed in range(20):
        env.reset(seed=seed)
        bp, bv = env.world.ball_state()
        pos = env.world.robot_positions()
        assert bp[0] < 10.0 and np.allclose(bv, 0.0)
        assert np.linalg.norm(pos[:2] - bp[:2], axis=1).min() <= 0.4 + 1e-9
        assert 6.0 <= bp[2] <= 8.0


def test_dist_scale_changes_only_the_ball_position():
    plain, scaled = make_env_fn("normal", 20.0)(0), make_env_fn("normal", 4.0)(0)
    a, _ = plain.reset(seed=3)
    b, _ = scaled.reset(seed=3)
    for agent in a:
        assert np.array_equal(a[agent][:7], b[agent][:7]) and a[agent][10] == b[agent][10]
        assert np.allclose(np.clip(a[agent][7:10] * 5.0, -1, 1), b[agent][7:10], atol=1e-5)


def test_unit_direction_is_the_unit_vector_along_the_scaled_one():
    plain, unit = make_env_fn("normal", 20.0)(0), make_env_fn("normal", 20.0, direction="unit")(0)
    a, _ = plain.reset(seed=5)
    b, _ = unit.reset(seed=5)
    for agent in a:
        assert np.array_equal(a[agent][:7], b[agent][:7]) and a[agent][10] == b[agent][10]
        assert abs(np.linalg.norm(b[agent][7:10]) - 1.0) < 1e-5
        v = a[agent][7:10] / np.linalg.norm(a[agent][7:10])
        assert np.allclose(v, b[agent][7:10], atol=1e-5)
