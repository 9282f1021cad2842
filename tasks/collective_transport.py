"""Collective transport with camera inputs (thesis chapter 3; SPEC task 1).

A swarm of camera-equipped robots must push four heavy food items into the nest
in the middle of a square arena. The world is built through the physics-backend
interface only; no engine is imported here.

=================  ==========================================================
Agents             ``robot_0`` … ``robot_{n-1}`` (default 36), one shared policy
Action space       Discrete(3): 0 forward, 1 rotate left, 2 rotate right
                   (differential drive); ``stay_action`` adds 3 stay
Observation space  Dict with exactly two keys:
                   ``image``: Box(0, 255, (4·3, H, W)) uint8, the last 4 RGB
                   camera frames stacked channel-first, oldest first (default
                   H = W = 32; thesis 128; 90° field of view);
                   ``sensors``: Box(0, 1, (8 + 2,)) float32, 8 infrared
                   distances / 1 m (45° apart, the first straight ahead,
                   1 = nothing within 1 m) and the compass as
                   (sin h + 1) / 2, (cos h + 1) / 2.
Rewards            ``distance`` (Table 3.1), per robot and step: −0.1, plus 0.2
                   on the step it comes into contact with food
                   (``touch_reward=contact``; ``step``: every step it touches
                   food; ``first``: its first contact in the episode only),
                   plus 2 if a food item it touches moves toward the
                   nest (faster than 0.05 m/s along the line to the nest
                   centre; ``push_reward=progress``: if it comes 0.05 m/s × dt
                   nearer the nest than it has been before in the episode);
                   the rows add. See "Choices" below.
                   ``image`` (Table 3.2): 1.5 if food covers more than 45 % of
                   its image; 2.5 instead if nest pixels are in view as well
                   (the larger applies: the second row restates the first's
                   condition; ``nest_view=fov``: the nest lies in the field of
                   view, see Camera). No step cost.
                   DNE's fitness is the sum over robots of the episode's
                   rewards (``episode_summary()["return_sum"]``).
Variants           ``standard`` — the open arena;
                   ``obstacles`` — three walls between foods and nest, none
                   in front of thesis Food 3 (index 2) (thesis 3.5.1).
Episode end        all food in the nest → terminated (``end_on_success``);
                   ``max_steps`` (2000) → truncated
Success            every food centre within ``in_nest_distance`` (5 m, the nest
                   radius) of the nest centre
=================  ==========================================================

Scene (metres, the nest centre at the origin): a 50 × 50 arena inside four
walls 2 m high; the nest is a floor zone of radius 5 m. Food items 0–3 (standing
for the thesis's Food 1–4) are discs 5 m across and 0.7 m high on a ring of radius
``food_ring_radius`` (15 m) at 45°, 135°, 225° and 315°, each moved by up to
``food_jitter_deg`` (15°) round the ring and ``food_jitter_m`` (1 m) along the
radius, seeded. Obstacles (variant ``obstacles``): walls 6 m long, 0.5 m thick
and 1.5 m high (above the cameras, so they hide what is behind them), across the
line from foods 0, 1 and 3 to the nest, 9 m from the centre.

Robots: 1 m across and 1 m high, differential drive, top speed 1 m/s, turn rate
1.5 rad/s (8.6° a step), 10 kg, traction 50 N. They start on a randomly shifted
hexagonal lattice (1.1 m pitch) inside the nest, at random places and headings.
A food item's floor friction is (``food_robots_needed`` − 0.5) × a robot's
traction: the thesis only says one robot cannot move it; by default two robots
pushing together can (within about ±20° of each other; three within ±60°), one
cannot. One env step is 0.1 s.

Choices where the thesis is silent (issue #16; why, with the measurements:
docs/notes/2026-12-collective-transport.md, "From tasks/collective_transport.py's
docstring"): Table 3.1's 0.2 "if agent touches food" is paid once per contact
(``touch_reward=contact``), not on every step of it; "too heavy to be moved by
one robot alone" is read as its minimum (``food_robots_needed=2``);
``push_reward=velocity`` (the default, the reading every earlier result used)
pays the +2 while a touched item moves nestward, ``progress`` only for ground
it has not covered before in the episode.

Camera: a pinhole on the robot's top (1 m) looking along its heading, drawn by
the backend's ray-cast fast path (``World.robot_cameras``, one call for all
robots per step), out to 75 m (the arena's diagonal). That renderer draws each
object as its near face; food is lower than the camera, so the task also paints
its top surface (``_paint_food_tops``), as a 3D renderer would show it. Without
it a robot touching a food sees at most ~20 % food and the 45 % threshold
could never be met; with it a robot touching a food and facing its centre sees
~46 % (at 32 or more rows; at 16 rows 44.5 %, so the image reward needs
``camera_height`` >= 32). Limits of that pass: something standing behind a food
within a few metres of it shows through the food's top. Labels come with every
image, so the image reward counts food and nest pixels exactly. With
``ray_casts=compiled`` the cameras, the food tops and the IR sensors are cast by
numba kernels (:mod:`harness.sim.compiled`, the ``fast`` extra) with the same
rules and formulas (docs/notes/2026-12-speed.md, "Fourth round: compiled ray
casts").

The same geometry decides where Table 3.2's second row pays (``python
scripts/image_reward_poses.py [--nest-view fov] [--camera 128]``: one robot touching a food
item and facing its centre from 108 poses round it, the item moved from the ring to the nest
centre). Food fills more than 45 % of an image only within ~0.3 m of an item and facing its
centre, and from there the item's top hides the floor out to ~17 m beyond it (the camera is
0.3 m above the food, whose far rim is ~5.5 m away). Read literally (``nest_view=pixels``),
2.5 is paid where nest floor shows past the item's side: with the 32 × 32 camera in 22-31 %
of the poses while the item is 7.5-15 m from the nest centre (from 25-75° either side of the
line beyond it) and in none once it is on the nest's rim or inside (it hides the floor round
it); with 128 × 128 (the thesis's camera: one pixel of floor is enough) in 30-39 % at every
distance. Either way an item at the nest pays no more than one on the ring. With
``nest_view=fov`` the nest counts as in view when it lies in the camera's field of view
(hidden or not): 2.5 in 39 % of the poses with the item on the ring (from beyond it, the nest
ahead), 50 % at 10 m, 83 % at 7.5 m and all of them from the nest's rim in, at either camera
size; the reading that pays more the nearer the item is to the nest, the one the thesis's
results suggest.

Read literally (``nest_view=pixels``), the image reward pays looking at food more
than delivering it: it has no step cost and all food in the nest ends the episode
(``end_on_success``), so the scripted heuristic, which delivers all four items in
about 500 steps, earns 41.84 per robot (1,506 summed over the 36 robots: DNE's
fitness) where random play earns 21.74 (783; 20 episodes each, seed 0:
``ref:collective_transport-standard-pymunk-heuristic-image`` and ``-random-image``),
while DNE's best individual scored 2,829 in generation 1 with no item in the nest
(``ref:collective_transport-standard-pymunk-dne-image-s0``; docs/reproduction.md,
3.7-image-*, for what DQN and DNE made of it). Ending the episode on success is this
task's choice: chapter 3 says only that an episode has 2,000 steps (3.3.5). Under
``nest_view=fov`` with ``end_on_success=false`` looking at food pays more the nearer the
items are to the nest, to the episode's end: every robot touching and facing an item inside
the nest earns 2.5 a step, round an item on the ring only those on the 39 % of its round
beyond it.

Fault tolerance (SPEC: evaluate it): with ``failed_robots`` = K > 0, K robots
(a seeded choice made at reset) stop for good from step ``fail_at`` on: their
commands are forced to zero (their brakes hold with their full traction), they
stay in the arena as obstacles, and they keep their agents, observations and
rewards; nothing in the API marks them (``episode_summary()["failed_robots"]``
counts them).

Heuristic (``CollectiveTransport.heuristic``:
tasks/collective_transport_heuristic.py, privileged state): the swarm splits into four
groups by where robots stand in the nest, one per food item, and each group pushes
its item to a spot of its own 3.6 m from the nest centre (with obstacles: to the
centre, first round the obstacle's end that has more room); once all food is in (an
episode played on, ``end_on_success=false``) it holds. Its numbers:
docs/reference-results.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from gymnasium import spaces

from harness.api import Metric, Task
from harness.config import ConfigError, Range, option
from harness.heuristic import lazy_policy
from harness.hookspecs import hookimpl
from harness.run.spec import task_entry_points
from harness.sim import compiled
from harness.sim.camera import FLOOR, FOOD, NEST, PALETTE, CameraSpec, _pinhole, pixel_fractions
from harness.sim.physics import BodySpec, RobotSpec, ray_origins

FORWARD, ROTATE_LEFT, ROTATE_RIGHT, STAY = range(4)
# (forward, turn) unit commands of the actions; STAY is also what a missing action does
_ACTION_TABLE = np.array([[1, 0], [0, 1], [0, -1], [0, 0]], dtype=float)

ARENA_HALF = 25.0
WALL_T, WALL_HEIGHT = 0.5, 2.0
NEST_CENTER, NEST_RADIUS = np.zeros(2), 5.0
N_FOOD, FOOD_SIZE, FOOD_HEIGHT = 4, 5.0, 0.7
FOOD_ANGLES_DEG = (45.0, 135.0, 225.0, 315.0)
ROBOT_RADIUS, ROBOT_HEIGHT = 0.5, 1.0
LATTICE_PITCH = 1.1
MAX_ROBOTS = 50          # a 1.1 m lattice puts at least 54 robots inside the nest, whatever its shift
N_IR, IR_RANGE = 8, 1.0
N_FRAMES = 4
CAMERA_RANGE = 75.0
IMAGE_FOOD_SHARE = 0.45
PUSH_SPEED = 0.05        # m/s toward the nest that counts as "pushing food to the nest"
OBSTACLE_FOODS = (0, 1, 3)   # no obstacle in front of thesis Food 3 (index 2)
OBSTACLE_RADIUS, OBSTACLE_LENGTH, OBSTACLE_T, OBSTACLE_HEIGHT = 9.0, 6.0, 0.5, 1.5


@dataclass
class CollectiveTransportConfig:
    """Options of ``collective_transport`` (``--set task.KEY=VALUE``)."""

    reward: str = option("distance", "Reward mode: distance (Table 3.1) or image (Table 3.2).",
                         choices=("distance", "image"))
    touch_reward: str = option("contact", "When the distance reward pays a robot 0.2 for touching food: "
                               "contact (once, on the step it comes into contact), step (every "
                               "step it touches food) or first (on its first contact with food in the "
                               "episode only).", choices=("contact", "step", "first"))
    push_reward: str = option("velocity", "When the distance reward pays a robot touching a food item 2 "
                              "for pushing it to the nest: velocity (the item moves toward the nest "
                              "faster than 0.05 m/s this step) or progress (the item comes at least "
                              "0.05 m/s x dt nearer the nest than it has been before in the episode).",
                              choices=("velocity", "progress"))
    n_robots: int = option(36, f"Robots in the swarm (thesis: 36; scalability 6, 12, 24, 36, 48; "
                           f"the nest holds {MAX_ROBOTS}).", domain="at_least_one")
    food_robots_needed: int = option(2, "Robots that must push together to move a food item "
                                     "(thesis: more than one).", domain="at_least_one")
    food_mass: float = option(50.0, "Food mass, kg.", domain="positive")
    food_contact_friction: float = option(1.0, "Friction coefficient between food and robots (robots "
                                          "slide round a food item they push more than atan of it off "
                                          "its centre).", domain="non_negative")
    food_ring_radius: float = option(15.0, "Distance of the food centres from the nest centre, m.",
                                     domain="positive")
    food_jitter_deg: float = option(15.0, "Largest random turn of a food item round the ring, degrees.",
                                    domain=Range(0, 180))
    food_jitter_m: float = option(1.0, "Largest random shift of a food item along the radius, m.",
                                  domain="non_negative")
    in_nest_distance: float = option(NEST_RADIUS, "A food item is in the nest when its centre is this "
                                     "close to the nest centre, m (default: the nest radius).",
                                     domain="positive")
    end_on_success: bool = option(True, "End the episode (terminated) once all food is in the nest.")
    max_steps: int = option(2000, "Episode step limit (thesis: 2000).", domain="at_least_one")
    robot_mass: float = option(10.0, "Robot mass, kg.", domain="positive")
    robot_force: float = option(50.0, "Robot traction, N.", domain="positive")
    max_speed: float = option(1.0, "Robot top speed, m/s.", domain="positive")
    max_turn_rate: float = option(1.5, "Robot top turn rate, rad/s.", domain="positive")
    camera_width: int = option(32, "Camera image width, pixels (thesis: 128).", domain="at_least_one")
    camera_height: int = option(32, "Camera image height, pixels (thesis: 128).", domain="at_least_one")
    camera_fov: float = option(90.0, "Camera horizontal field of view, degrees (thesis: 90).",
                               domain=Range(0, 180, low_open=True, high_open=True))
    ray_casts: str = option("numpy", "How the cameras and IR sensors cast their rays: numpy (the "
                            "reference) or compiled (numba kernels with the same formulas, the 'fast' "
                            "extra; the same images and observations in every episode compared, raw "
                            "distances within ~1e-12 m; see harness.sim.compiled).",
                            choices=("numpy", "compiled"))
    nest_view: str = option("pixels", "When the image reward counts the nest as in view: pixels (nest "
                            "pixels in the image, Table 3.2 read literally) or fov (the nest lies in the "
                            "camera's field of view, hidden by food or not).", choices=("pixels", "fov"))
    stay_action: bool = option(False, "Add a fourth action, stay (the thesis names only forward, "
                               "rotate left and rotate right).")
    failed_robots: int = option(0, "Robots that fail (stop for good) at step fail_at.",
                                domain="non_negative")
    fail_at: int = option(1000, "Step from which the failed robots stop.", domain="non_negative")
    dt: float = option(0.1, "Seconds per env step.", domain="positive")

    def __post_init__(self):
        # Checked when the options are built (at resolve, before a run starts).
        c = self
        if not 1 <= c.n_robots <= MAX_ROBOTS:
            raise ConfigError(f"task.n_robots must lie in 1..{MAX_ROBOTS} (robots start inside the "
                              f"nest, which holds {MAX_ROBOTS}), not {c.n_robots}")
        if c.food_robots_needed < 1:
            raise ConfigError(f"task.food_robots_needed must be at least 1, not {c.food_robots_needed}")
        if not 0 <= c.failed_robots <= c.n_robots:
            raise ConfigError(f"task.failed_robots must lie in 0..task.n_robots ({c.n_robots}), "
                              f"not {c.failed_robots}")
        if c.fail_at < 0 or c.max_steps < 1:
            raise ConfigError("task.fail_at must be at least 0 and task.max_steps at least 1")
        if c.camera_width < 1 or c.camera_height < 1 or not 0 < c.camera_fov < 180:
            raise ConfigError(f"the camera needs at least 1×1 pixels and a field of view in (0, 180)°, "
                              f"not {c.camera_width}×{c.camera_height} at {c.camera_fov}°")
        reach = c.food_ring_radius + c.food_jitter_m + FOOD_SIZE / 2
        if c.food_ring_radius - c.food_jitter_m - FOOD_SIZE / 2 < NEST_RADIUS or reach > ARENA_HALF - 1.5:
            raise ConfigError(f"task.food_ring_radius ± task.food_jitter_m puts food in the nest or "
                              f"against the walls; keep the ring within "
                              f"{NEST_RADIUS + FOOD_SIZE / 2 + c.food_jitter_m:g}.."
                              f"{ARENA_HALF - 1.5 - FOOD_SIZE / 2 - c.food_jitter_m:g} m")


class CollectiveTransport(Task):
    name = "collective_transport"
    description = "Push four heavy food items into the nest, seeing through robot cameras (thesis ch. 3)"
    variants = {
        "standard": "four food items around the nest in an open arena",
        "obstacles": "three walls between foods and nest, none in front of thesis Food 3 (index 2)",
    }
    action_kind = "discrete"
    observation_kind = "dict"   # camera images and sensor values
    competitive = False
    same_results_options = ("ray_casts",)  # compiled kernels: numpy's images and sensors
    ranking = (Metric("food_nest_distance", False, "mean food–nest distance"),
               Metric("length", False, "episode length"))
    Config = CollectiveTransportConfig
    heuristic = lazy_policy("tasks.collective_transport_heuristic:CollectiveTransportHeuristic")
    frame_stack = N_FRAMES
    """Its "image" stacks this many RGB frames, oldest first, a reset repeating the first:
    what plugins/sb3/replay.py's compact replay buffer relies on."""
    metadata = {"name": "collective_transport_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": 10, "is_parallelizable": True}

    def __init__(self, backend, variant: str = "standard", config=None, backend_config=None,
                 render_mode: str | None = None):
        c = self._setup(backend, variant, config, render_mode)
        self.backend_config = backend_config
        self.possible_agents = [f"robot_{i}" for i in range(c.n_robots)]
        self.agents = []
        self.camera = CameraSpec(width=c.camera_width, height=c.camera_height, fov_deg=c.camera_fov,
                                 max_range=CAMERA_RANGE,
                                 renderer="compiled" if c.ray_casts == "compiled" else "raycast")
        if c.ray_casts == "compiled":
            compiled.require()   # a clear error now, not at the first frame
        self._obs_space = spaces.Dict({
            "image": spaces.Box(0, 255, (N_FRAMES * 3, c.camera_height, c.camera_width), np.uint8),
            "sensors": spaces.Box(0.0, 1.0, (N_IR + 2,), np.float32),
        })
        self._act_space = spaces.Discrete(4 if c.stay_action else 3)
        self.robot_spec = RobotSpec(radius=ROBOT_RADIUS, mass=c.robot_mass, max_speed=c.max_speed,
                                    max_turn_rate=c.max_turn_rate, max_force=c.robot_force,
                                    drive="differential", height=ROBOT_HEIGHT)
        self.food_spec = BodySpec(shape="disc", size=FOOD_SIZE, mass=c.food_mass,
                                  ground_friction=(c.food_robots_needed - 0.5) * c.robot_force,
                                  contact_friction=c.food_contact_friction, height=FOOD_HEIGHT)
        self._rng = np.random.default_rng()
        self.world = None

    # ---- scene --------------------------------------------------------------
    def _food_positions(self):
        c, rng = self.cfg, self._rng
        jitter = rng.uniform(-c.food_jitter_deg, c.food_jitter_deg, N_FOOD)
        ang = np.radians(np.array(FOOD_ANGLES_DEG) + jitter)
        rad = c.food_ring_radius + rng.uniform(-c.food_jitter_m, c.food_jitter_m, N_FOOD)
        return NEST_CENTER + rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)

    def _nest_positions(self, n):
        """n robot positions drawn from a randomly shifted hexagonal lattice inside the nest."""
        p = LATTICE_PITCH
        k = int(NEST_RADIUS / p) + 2
        xs, ys = np.arange(-k, k + 1) * p, np.arange(-k - 1, k + 2) * p * math.sqrt(3) / 2
        gx, gy = np.meshgrid(xs, ys)
        gx = gx + (np.arange(len(ys))[:, None] % 2) * p / 2
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1) + self._rng.uniform(0, p, 2)
        pts = pts[np.linalg.norm(pts, axis=1) <= NEST_RADIUS - ROBOT_RADIUS - 0.1]
        return NEST_CENTER + pts[self._rng.choice(len(pts), n, replace=False)]

    def _build_world(self):
        c = self.cfg
        h, t = ARENA_HALF, WALL_T
        w = self.backend_cls((-h, -h, h, h), c.dt, self.backend_config)
        # Walls sit just outside the arena so its inside is exactly 50 × 50 m.
        for a, b in (((-h - t / 2, -h - t), (-h - t / 2, h + t)), ((h + t / 2, -h - t), (h + t / 2, h + t)),
                     ((-h - t, -h - t / 2), (h + t, -h - t / 2)), ((-h - t, h + t / 2), (h + t, h + t / 2))):
            w.add_wall(a, b, t, height=WALL_HEIGHT)
        w.add_zone("nest", NEST_CENTER, radius=NEST_RADIUS)
        food = self._food_positions()
        # (centre, unit axis (counter-clockwise round the nest), half length, side to pass it
        # on) per obstacle: the scene's map, which the scripted heuristic reads
        self.obstacles = []
        if self.variant == "obstacles":
            at = np.arctan2(food[:, 1] - NEST_CENTER[1], food[:, 0] - NEST_CENTER[0])
            others = np.array([at[k] for k in OBSTACLE_FOODS])
            for k in OBSTACLE_FOODS:
                radial = np.array([math.cos(at[k]), math.sin(at[k])])
                centre = NEST_CENTER + OBSTACLE_RADIUS * radial
                axis = np.array([-radial[1], radial[0]])
                half = OBSTACLE_LENGTH / 2
                w.add_wall(centre - half * axis, centre + half * axis, OBSTACLE_T, height=OBSTACLE_HEIGHT)
                # pass on the side with more room before the next obstacle round the nest
                gaps = (others - at[k]) % (2 * np.pi)
                gaps = gaps[gaps > 1e-9]
                side = 1.0 if gaps.min() >= 2 * np.pi - gaps.max() else -1.0
                self.obstacles.append((centre, axis, half, side))
        w.add_robots(self.robot_spec, self._nest_positions(c.n_robots),
                     self._rng.uniform(-math.pi, math.pi, c.n_robots))
        for p in food:
            w.add_body(self.food_spec, p)
        return w

    # ---- PettingZoo API -------------------------------------------------------
    def _reset(self, options):
        c = self.cfg
        self.world = self._build_world()
        self.returns = np.zeros(c.n_robots)
        self._touching = np.zeros(c.n_robots, bool)   # robots touching food after the last step
        self._touched = np.zeros(c.n_robots, bool)    # robots that have touched food this episode
        self.failed = np.zeros(c.n_robots, bool)   # robots stopped so far
        self._will_fail = np.zeros(c.n_robots, bool)
        self._will_fail[self._rng.choice(c.n_robots, c.failed_robots, replace=False)] = True
        frame, self._labels = self._camera()
        self._frames = np.tile(frame, (1, N_FRAMES, 1, 1))
        self._closest = self.food_nest_distances().copy()   # each item's nearest approach so far
        return self._observe(), {a: {} for a in self.agents}

    def _camera(self):
        """This step's frames (n, 3, H, W) and label images (n, H, W), food tops painted."""
        w = self.world
        rgb, drawn = w.robot_cameras(self.camera, labels=True)
        args = (w.robot_positions(), w.robot_headings(), self.camera, ROBOT_HEIGHT, w.body_positions(),
                FOOD_SIZE / 2, FOOD_HEIGHT)
        if self.camera.renderer == "compiled":
            labels = compiled.paint_disc_tops(drawn, rgb, *args)   # both, in place
        else:
            labels = _paint_food_tops(drawn, *args)
            rgb[labels != drawn] = PALETTE[FOOD]
        return rgb.transpose(0, 3, 1, 2), labels

    def _observe(self):
        w = self.world
        pos, head = w.robot_positions(), w.robot_headings()
        o, ang, owner = ray_origins(pos, head, N_IR, 2 * math.pi / N_IR, ROBOT_RADIUS)
        cast = w.ray_cast if self.cfg.ray_casts == "numpy" else partial(compiled.ray_cast, w)
        dist, _, _ = cast(o, ang, IR_RANGE, exclude_robot=owner, robot_positions=pos)
        sensors = np.empty((len(pos), N_IR + 2), np.float32)
        sensors[:, :N_IR] = (dist / IR_RANGE).reshape(len(pos), N_IR)
        sensors[:, N_IR] = (np.sin(head) + 1) / 2
        sensors[:, N_IR + 1] = (np.cos(head) + 1) / 2
        np.clip(sensors, 0.0, 1.0, out=sensors)
        frames = self._frames
        return {a: {"image": frames[i], "sensors": sensors[i]} for i, a in enumerate(self.agents)}

    def step(self, actions):
        c, w = self.cfg, self.world
        idx = np.fromiter((actions.get(a, STAY) for a in self.possible_agents), int, c.n_robots)
        cmd = _ACTION_TABLE[idx]
        if self.steps >= c.fail_at:
            self.failed |= self._will_fail
            cmd[self.failed] = 0.0
        w.set_robot_commands(cmd[:, 0] * c.max_speed, np.zeros(c.n_robots), cmd[:, 1] * c.max_turn_rate)
        w.step()
        self.steps += 1

        frame, self._labels = self._camera()
        # A fresh stack each step: observations handed out earlier (replay buffers) never change.
        self._frames = np.concatenate([self._frames[:, 3:], frame], axis=1)
        reward = self._reward()
        self.returns += reward

        done = bool(self.food_in_nest().all()) and c.end_on_success
        truncated = not done and self.steps >= c.max_steps
        return self._finish_step(reward, done, truncated)

    def _reward(self):
        w = self.world
        if self.cfg.reward == "image":
            food_share = pixel_fractions(self._labels, FOOD)
            nest_seen = ((self._labels == NEST).any(axis=(1, 2)) if self.cfg.nest_view == "pixels"
                         else self._nest_in_fov())
            return np.where(food_share > IMAGE_FOOD_SHARE, np.where(nest_seen, 2.5, 1.5), 0.0)
        touching = w.robot_body_contacts()
        if self.cfg.push_reward == "progress":
            d = self.food_nest_distances()
            toward = self._closest - d > PUSH_SPEED * self.cfg.dt
            np.minimum(self._closest, d, out=self._closest)
        else:
            to_nest = NEST_CENTER - w.body_positions()
            to_nest /= np.linalg.norm(to_nest, axis=1, keepdims=True) + 1e-9
            toward = np.einsum("fk,fk->f", w.body_velocities(), to_nest) > PUSH_SPEED
        touches = touching.any(axis=1)
        paid_touch = {"contact": touches & ~self._touching, "step": touches,
                      "first": touches & ~self._touched}[self.cfg.touch_reward]
        self._touching = touches
        self._touched |= touches
        return -0.1 + 0.2 * paid_touch + 2.0 * (touching & toward).any(axis=1)

    def _nest_in_fov(self):
        """(n,) whether any camera column's ray crosses the nest within the camera's range."""
        w = self.world
        pos, head = w.robot_positions(), w.robot_headings()
        col = np.arctan(_pinhole(self.camera)[0])
        ang = (head[:, None] + col[None, :]).ravel()
        t_in, t_out = w.zones["nest"].ray_interval(np.repeat(pos, len(col), axis=0),
                                                   np.stack([np.cos(ang), np.sin(ang)], axis=1))
        crosses = (t_out >= 0) & (t_in <= t_out) & (t_in <= CAMERA_RANGE)
        return crosses.reshape(len(pos), len(col)).any(axis=1)

    def food_nest_distances(self):
        """(4,) distance of each food centre from the nest centre, m (kept after close())."""
        if self.world is not None:
            self._food_dist = np.linalg.norm(self.world.body_positions() - NEST_CENTER, axis=1)
        return self._food_dist

    def food_in_nest(self):
        return self.food_nest_distances() <= self.cfg.in_nest_distance

    def _top_view(self):
        return self.world.render_top(px_per_m=12.0)

    def render_legend(self):
        """(label, colour[, dot colour]) of what the top view draws, for ``harness render``."""
        from harness.sim.render import DEFAULT_COLOURS as c

        obstacles = [("obstacle", c["wall"])] if self.variant == "obstacles" else []
        return [("robot (dot: heading)", c["robot"], c["robot_heading"]), ("food", c["body"]),
                ("nest", c["zone"]["nest"]), *obstacles]

    def render_status(self):
        """The transport in words, from the episode's state (``harness render``'s header)."""
        c = self.cfg
        # Computed here, not by food_nest_distances(), which keeps what it measures.
        d = np.linalg.norm(self.world.body_positions() - NEST_CENTER, axis=1)
        lines = [f"food in the nest {int((d <= c.in_nest_distance).sum())}/{len(d)}  ·  mean "
                 f"food-nest distance {d.mean():.1f} m"]
        if c.failed_robots:
            lines.append(f"{int(self.failed.sum())} of {c.failed_robots} failing robots stopped "
                         f"(from step {c.fail_at})")
        if not self.agents:
            lines.append("ended: all food in the nest (success)" if (d <= c.in_nest_distance).all()
                         else "ended: out of time (step limit)")
        return lines

    # ---- metrics ----------------------------------------------------------------
    def episode_summary(self):
        d = self.food_nest_distances()
        out = {
            "length": float(self.steps),
            "success": float(self.food_in_nest().all()),
            "return_mean": float(self.returns.mean()),
            "return_sum": float(self.returns.sum()),     # DNE's fitness
            "food_nest_distance": float(d.mean()),
            "food_in_nest": float(self.food_in_nest().sum()),
            "failed_robots": float(self.failed.sum()),
        }
        out.update({f"food_nest_distance_{k}": float(d[k]) for k in range(N_FOOD)})
        return out


def _paint_food_tops(labels, pos, head, spec, cam_z, food_pos, food_radius, food_height):
    """Label FOOD where a camera pixel looks down on the top of a food disc.

    The ray-cast renderer draws objects as their near faces, so pixels above a
    low object's face show the floor behind it. A pixel whose ray meets the
    plane z = food_height inside a disc, and that the renderer left showing
    floor or sky (nothing nearer covers it), sees that disc's top. In each
    column a disc's top covers one run of rows, found by a sorted search; the
    runs are painted through a cumulative sum, so the cost is per column and
    disc, not per pixel and disc. The geometry is the renderer's
    (harness.sim.camera._pinhole: columns at arctan(x), rows at slope y, depth =
    distance · cos of the column's angle). The camera sees the whole arena
    (CAMERA_RANGE), so its range never cuts a top short.
    """
    n, H, W = labels.shape
    x, y = _pinhole(spec)
    below = np.flatnonzero(y < 0)
    if cam_z <= food_height or len(below) == 0 or len(food_pos) == 0:
        return labels
    col = np.arctan(x)
    ang = head[:, None] + col[None, :]                                   # (n, W)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)                    # (n, W, 2)
    f = pos[:, None, :] - food_pos[None, :, :]                           # (n, k, 2)
    b = np.einsum("nwc,nkc->nwk", d, f)                                  # (n, W, k)
    disc = b * b - (np.einsum("nkc,nkc->nk", f, f) - food_radius ** 2)[:, None, :]
    root = np.sqrt(np.maximum(disc, 0.0))
    cos = np.cos(col)[None, :, None]
    hit = disc > 0
    d_in = np.where(hit, np.maximum(-b - root, 0.0), np.inf) * cos     # depth range over the disc
    d_out = np.where(hit, -b + root, -np.inf) * cos
    # depth at which each row below the horizon meets the food-top plane; it falls row by row
    neg_depth = -(cam_z - food_height) / -y[below]
    j0 = np.searchsorted(neg_depth, -d_out.ravel(), "left")             # first row with depth <= d_out
    j1 = np.searchsorted(neg_depth, -d_in.ravel(), "right")             # rows with depth >= d_in
    hb = len(below)
    run = np.zeros((n * W, hb + 1), np.int16)
    rows = np.repeat(np.arange(n * W), len(food_pos))
    ok = j0 < j1
    np.add.at(run, (rows[ok], j0[ok]), 1)
    np.add.at(run, (rows[ok], j1[ok]), -1)
    top = np.cumsum(run[:, :hb], axis=1, dtype=np.int16).reshape(n, W, hb).transpose(0, 2, 1) > 0
    sub = labels[:, below, :]
    open_view = (sub <= FLOOR) | (sub >= NEST)                           # sky, floor or a floor zone
    labels = labels.copy()
    labels[:, below, :] = np.where(top & open_view, FOOD, sub)
    return labels


parallel_env, env = task_entry_points(CollectiveTransport)  # PettingZoo's entry points


@hookimpl
def harness_register(registry):
    registry.add_task(CollectiveTransport)
