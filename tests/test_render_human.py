"""``render_mode="human"``: PettingZoo's render_test on every built-in task with a dummy display,
no window without a display, the top view drawn box by box, and ``--render human``."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from pettingzoo.test import render_test

import tasks.collective_transport as collective_transport
import tasks.key_to_door as key_to_door
import tasks.volleyball as volleyball
from harness import plugins
from harness.cli import main
from harness.sim import geometry, window

pytest.importorskip("pygame")

REGISTRY = plugins.build(entry_points=False)[1]
SMALL = {  # a small collective transport keeps the test quick
    collective_transport: {"config": {"n_robots": 6, "camera_width": 16, "camera_height": 16}}}
MODULES = (key_to_door, volleyball, collective_transport)


@pytest.fixture
def dummy_display(monkeypatch):
    """SDL's dummy video driver: a window that draws nowhere, as on a headless CI machine."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


@pytest.fixture
def frames(monkeypatch):
    """Frames that reached a window, counted as they are shown."""
    shown = []
    original = window.TopViewWindow.show

    def show(self, frame):
        shown.append(frame.shape)
        original(self, frame)
        assert self.is_open  # the dummy driver opened a window

    monkeypatch.setattr(window.TopViewWindow, "show", show)
    return shown


@pytest.mark.parametrize("backend", sorted(REGISTRY.backends))
@pytest.mark.parametrize("module", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_pettingzoo_render_test_passes(module, backend, dummy_display, frames):
    kwargs = {"backend": backend, **SMALL.get(module, {})}
    render_test(lambda render_mode=None: module.env(render_mode=render_mode, **kwargs))
    assert frames and all(len(shape) == 3 and shape[2] == 3 for shape in frames)


def test_no_display_no_window(monkeypatch, caplog):
    for name in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(window.sys, "platform", "linux")
    env = key_to_door.parallel_env(render_mode="human")
    with caplog.at_level(logging.WARNING, logger="harness.sim.window"):
        env.reset(seed=0)
        assert env.render() is None
        env.step({a: 0 for a in env.agents})
    assert env._window is not None and not env._window.is_open
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1 and "there is no display" in warnings[0]  # said once, not per step
    env.close()


def _every_pixel(world, px_per_m):
    """The top view as drawn before it was clipped to each shape's box: every shape
    tested against every pixel. The reference the fast drawing must match exactly."""
    from harness.sim.render import DEFAULT_COLOURS as col

    x0, y0, x1, y1 = world.bounds
    w, h = int(round((x1 - x0) * px_per_m)), int(round((y1 - y0) * px_per_m))
    gx, gy = np.meshgrid(x0 + (np.arange(w) + 0.5) / px_per_m, y1 - (np.arange(h) + 0.5) / px_per_m)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    img = np.empty((len(pts), 3), np.uint8)
    img[:] = col["floor"]

    def polys(ps, colour):
        if len(ps):
            img[geometry.points_in_polygons(pts, np.asarray(ps)).any(axis=1)] = colour

    def discs(centres, r, colour):
        for c, rr in zip(np.asarray(centres).reshape(-1, 2), np.broadcast_to(r, (len(centres),))):
            img[((pts - c) ** 2).sum(axis=1) <= rr * rr] = colour

    for name, z in world.zones.items():
        img[z.contains(pts)] = col["zone"].get(name, (200, 200, 120))
    polys([wall[:, 0] for wall in world._walls], col["wall"])
    polys([b[:, 0] for b, p in zip(world._barriers, world._barrier_present) if p], col["barrier"])
    pos, ang = world.body_positions(), world.body_angles()
    for i, spec in enumerate(world.body_specs):
        if geometry.outline(spec.shape, spec.size) is None:
            discs(pos[i:i + 1], spec.size / 2, col["body"])
        else:
            for piece in geometry.convex_pieces(spec.shape, spec.size):
                polys([geometry.transform(piece[None], pos[i:i + 1], ang[i:i + 1])[0]], col["body"])
    rp, rh = world.robot_positions(), world.robot_headings()
    r = world.robot_spec.radius
    discs(rp, r, col["robot"])
    discs(rp + 0.6 * r * np.stack([np.cos(rh), np.sin(rh)], axis=1), 0.3 * r, col["robot_heading"])
    return img.reshape(h, w, 3)


@pytest.mark.parametrize("module, kwargs", [
    (key_to_door, {}), (collective_transport, {"variant": "obstacles", **SMALL[collective_transport]})])
def test_the_top_view_is_the_every_pixel_drawing(module, kwargs):
    env = module.parallel_env(render_mode="rgb_array", **kwargs)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(8):
        env.step({a: int(rng.integers(env.action_space(a).n)) for a in env.agents})
    px = 40.0 if module is key_to_door else 12.0
    assert np.array_equal(env.world.render_top(px_per_m=px), _every_pixel(env.world, px))
    env.close()


def test_run_and_eval_render_human(results, dummy_display, frames, capsys):
    registry = plugins.build(entry_points=False)
    argv = ["--results", str(results)]
    assert main(["run", "--task", "key_to_door", "--algo", "heuristic", "--render", "human",
                 "--set", "task.max_steps=15", "--set", "run.eval_episodes=2", *argv],
                plugins=registry) == 0
    # each step and each reset of the two episodes, and make_env's first reset
    assert len(frames) == 2 * (15 + 1) + 1
    run_id = capsys.readouterr().out.split(":")[0]
    frames.clear()
    assert main(["eval", run_id, "--episodes", "1", "--render", "human", *argv],
                plugins=registry) == 0
    assert len(frames) == 15 + 1 + 1
    out = capsys.readouterr().out
    assert out.startswith(f"{run_id}: success 0, length 15") and "not recorded" in out


def test_render_refused_where_a_task_cannot_draw(toy_cli, capsys, results):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_random", "--render", "human") == 2
    assert ("task 'toy_walk' cannot render 'human'; its render modes: (none)"
            in capsys.readouterr().err)
    assert not results.exists()
