"""Robot cameras (the ray-cast fast path) on every registered backend: objects appear
where they are, in their colour, and the floor shows the zones a robot looks at."""

import math

import numpy as np
import pytest

from harness import plugins
from harness.sim.camera import FLOOR, FOOD, NEST, PALETTE, ROBOT, SKY, WALL, CameraSpec, pixel_fractions
from harness.sim.physics import BodySpec, RobotSpec

_, REGISTRY = plugins.build(entry_points=False)
BACKENDS = sorted(REGISTRY.backends)
ROBOT_SPEC = RobotSpec(radius=0.5, mass=5.0, max_speed=1.0, max_turn_rate=1.0, max_force=50.0, height=1.0)


def world(backend, robots, headings, food=(), zones=()):
    w = REGISTRY.backends[backend]((-20, -20, 20, 20), 0.1)
    for name, c, r in zones:
        w.add_zone(name, c, radius=r)
    w.add_robots(ROBOT_SPEC, robots, headings)
    for p in food:
        w.add_body(BodySpec("disc", 2.0, 50.0, 500.0, height=0.7), p)
    return w


@pytest.mark.parametrize("backend", BACKENDS)
def test_food_seen_where_it_is(backend):
    # robot 0 looks along +x at food 5 m ahead; robot 1, also facing +x, has it 90° to its left
    w = world(backend, [[0, 0], [5, -5]], [0.0, 0.0], food=[[5, 0]])
    spec = CameraSpec(width=64, height=48, fov_deg=90)
    rgb, lab = w.robot_cameras(spec, labels=True)
    assert rgb.shape == (2, 48, 64, 3) and rgb.dtype == np.uint8 and lab.shape == (2, 48, 64)
    # robot 0: food in the middle columns, below the horizon (food 0.7 m < camera 1 m)
    mid = lab[0, :, 28:36]
    assert (mid == FOOD).any() and not (lab[0, :, :8] == FOOD).any() and not (lab[0, :, -8:] == FOOD).any()
    rows = np.flatnonzero((lab[0] == FOOD).any(axis=1))
    assert rows.min() > 24                           # all of it below the horizon row
    assert tuple(rgb[0, rows[0] + 1, 32]) == tuple(PALETTE[FOOD])
    assert not (lab[1] == FOOD).any()                # outside its 90° field of view
    # turned to face +y, robot 1 has the food dead ahead
    w.set_robot_poses([[0, 0], [5, -5]], [0.0, math.pi / 2])
    lab = w.robot_cameras(spec, labels=True)[1]
    assert (lab[1][:, 28:36] == FOOD).any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_left_is_left(backend):
    # food ahead-left of the robot appears in the left half of its image
    w = world(backend, [[0, 0]], [0.0], food=[[6, 3]])
    lab = w.robot_cameras(CameraSpec(width=64, height=32), labels=True)[1][0]
    cols = np.flatnonzero((lab == FOOD).any(axis=0))
    assert len(cols) and cols.max() < 32


@pytest.mark.parametrize("backend", BACKENDS)
def test_nest_pixels_only_when_nest_in_view(backend):
    zones = [("nest", (6.0, 0.0), 3.0)]
    w = world(backend, [[0, 0], [0, 5]], [0.0, math.pi / 2], zones=zones)
    lab = w.robot_cameras(CameraSpec(width=32, height=32), labels=True)[1]
    nest = pixel_fractions(lab, NEST)
    assert nest[0] > 0.02 and nest[1] == 0.0          # robot 1 looks away from the nest
    assert (lab[0][:16] == SKY).all()                # no walls: the top half is sky
    assert set(np.unique(lab[0][16:])) <= {FLOOR, NEST}


@pytest.mark.parametrize("backend", BACKENDS)
def test_low_food_does_not_hide_the_robot_behind_it(backend):
    w = world(backend, [[0, 0], [9, 0]], [0.0, math.pi], food=[[4, 0]])
    w.add_wall((14, -10), (14, 10), 0.2, height=2.0)
    lab = w.robot_cameras(CameraSpec(width=32, height=64), labels=True)[1][0]
    col = lab[:, 16]
    assert FOOD in col and ROBOT in col and WALL in col
    # nearest at the bottom of the column: food lowest, then the robot above it, wall above that
    first = {k: np.flatnonzero(col == k).max() for k in (FOOD, ROBOT, WALL)}
    assert first[FOOD] > first[ROBOT] > first[WALL]


@pytest.mark.parametrize("backend", BACKENDS)
def test_camera_resolution_is_configurable_and_fast_path_batches(backend):
    w = world(backend, [[i, 0] for i in range(-10, 10, 2)], np.zeros(10))
    assert w.robot_cameras(CameraSpec(width=16, height=8)).shape == (10, 8, 16, 3)
    assert w.robot_cameras().shape == (10, 128, 128, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_native_renderer_is_refused_clearly_where_not_offered(backend):
    from harness.sim.physics import UnsupportedFeature

    w = world(backend, [[0, 0]], [0.0])
    if "camera_native" in w.features:
        pytest.skip(f"backend {backend!r} offers a native renderer")
    with pytest.raises(UnsupportedFeature, match="camera_native"):
        w.robot_cameras(CameraSpec(renderer="native"))
