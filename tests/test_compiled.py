"""The compiled ray casts (harness.sim.compiled; collective_transport's task.ray_casts=compiled).

The renderer's and ray cast's agreement with the numpy path on every backend, over scenes
with every shape, is a conformance test (harness.sim.conformance,
test_compiled_renderer_draws_what_raycast_draws); here: the task option end to end, and the
error without numba.
"""

import numpy as np
import pytest

from harness import plugins
from harness.config import ConfigError
from harness.sim import compiled


def _task():
    return plugins.get()[1].task("collective_transport")


@pytest.mark.parametrize("backend", ["pymunk", "pybullet"])
def test_compiled_ray_casts_give_the_numpy_episode(backend):
    pytest.importorskip("numba")
    reg = plugins.get()[1]
    envs = [_task()(backend=reg.backends[backend], config={"ray_casts": r, "camera_width": 16,
                                                           "camera_height": 16})
            for r in ("numpy", "compiled")]
    first = [e.reset(seed=4)[0] for e in envs]
    rng = np.random.default_rng(0)
    seen = set()
    for step in range(60):
        if step:
            act = {a: int(rng.integers(3)) for a in envs[0].agents}
            out = [e.step(act) for e in envs]
            (a, ra, *_), (b, rb, *_) = out
            assert ra == rb
        else:
            a, b = first
        for k in a:
            assert (a[k]["image"] == b[k]["image"]).all()
            np.testing.assert_allclose(a[k]["sensors"], b[k]["sensors"], rtol=0, atol=1e-6)
        assert (envs[0]._labels == envs[1]._labels).all()
        seen |= set(np.unique(envs[0]._labels))
    assert len(seen) >= 4          # sky, floor, nest, robots or food: a scene, not a blank


def test_without_numba_the_option_is_refused_naming_the_extra(monkeypatch):
    monkeypatch.setattr(compiled, "available", lambda: False)
    monkeypatch.setattr(compiled, "_KERNELS", None)
    reg = plugins.get()[1]
    with pytest.raises(ConfigError, match=r"numba.*harness-marl\[fast\]"):
        _task()(backend=reg.backends["pymunk"], config={"ray_casts": "compiled"})
    # the numpy path needs nothing
    env = _task()(backend=reg.backends["pymunk"], config={"ray_casts": "numpy", "camera_width": 8,
                                                         "camera_height": 8})
    env.reset(seed=0)


def test_an_unknown_ray_cast_name_lists_the_valid_ones():
    reg = plugins.get()[1]
    with pytest.raises(ConfigError, match="numpy.*compiled"):
        _task()(backend=reg.backends["pymunk"], config={"ray_casts": "jit"})


@pytest.mark.parametrize("backend", ["pymunk", "pybullet"])
def test_key_to_door_compiled_sweep_gives_the_numpy_copies(backend):
    # four copies stepped together (one sensor sweep over all), a door opened in none of them
    # at first and barriers present; resets on the way
    pytest.importorskip("numba")
    reg = plugins.get()[1]
    cls = reg.task("key_to_door")
    sets = [[cls(backend=reg.backends[backend], config={"ray_casts": r, "max_steps": 50})
             for _ in range(4)] for r in ("numpy", "compiled")]
    for envs in sets:
        for i, e in enumerate(envs):
            e.reset(seed=i)
    rng = np.random.default_rng(1)
    for t in range(120):
        act = rng.integers(0, 7, (4, 9))
        out = []
        for envs in sets:
            for i, e in enumerate(envs):
                if not e.agents:
                    e.reset(seed=10 + t * 4 + i)
            out.append(cls.step_arrays(envs, act))
        (oa, ra, *_), (ob, rb, *_) = out
        np.testing.assert_allclose(oa, ob, rtol=0, atol=1e-6)
        assert (ra == rb).all()
    # a world whose barrier was removed: the compiled sweep masks it as numpy's does
    from harness.sim import compiled
    from harness.sim.physics import ray_cast_worlds

    worlds = [e.world for e in sets[0]]
    assert worlds[0]._barrier_frames            # the door
    centre = np.asarray(worlds[0]._barrier_frames[0][0], float)
    for w in worlds:
        w.set_barrier(0, True)
    worlds[1].set_barrier(0, False)
    # rays from around the door, the same in every world
    o = np.broadcast_to(centre + rng.uniform(-2, 2, (300, 2)), (4, 300, 2)).copy()
    ang = np.broadcast_to(rng.uniform(-np.pi, np.pi, 300), (4, 300)).copy()
    want = ray_cast_worlds(worlds, o, ang, 4.0)
    got = compiled.ray_cast_worlds(worlds, o, ang, 4.0)
    assert (want[1][1] != want[1][0]).sum() > 10      # the removed door changes what rays meet
    assert (got[1] == want[1]).all() and (got[2] == want[2]).all()
    assert np.abs(got[0] - want[0]).max() < 1e-9
