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
