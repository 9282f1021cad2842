"""Key-to-door collective transport (thesis chapter 5; SPEC task 3).

A swarm must open a door by crowding a button, then push heavy food through the
door into the goal area. The world is built through the physics-backend
interface only; no engine is imported here.

=================  ==========================================================
Agents             ``robot_0`` … ``robot_{n-1}`` (default 9), one shared policy
Action space       Discrete(7): 0 forward, 1 backward, 2 left, 3 right,
                   4 turn clockwise, 5 turn counter-clockwise, 6 stay
Observation space  Box(-1, 1, (4 + 12·(1 + 4),)) float32, default 64 values:
                   velocity in the robot's frame (forward, lateral) / max speed;
                   compass (sin, cos of heading); per distance sensor the
                   distance / range (1 = nothing within 4 m) and, with
                   ``ray_tags`` (default), a one-hot of what it hit
                   (wall, door, robot, food). 12 sensors 30° apart, range 4 m.
Rewards            ``sparse``: R_sparse = 2.5 to every robot on the step the
                   door opens and on each step a food item reaches the goal.
                   ``opendoor``: R_opendoor = 1 per step a robot is on the button.
                   ``transport``: R_transport = v_F · d_FtoG per touched moving food
                   (d_FtoG straight to the goal's centre, or by the door:
                   ``transport_direction``).
                   ``dense``: R_opendoor + R_transport.
Variants           ``full`` — open the door, then deliver all food;
                   ``door_opening`` — the episode ends when the door opens;
                   ``transport`` — the door starts open; deliver all food.
Episode end        success (see variant) → terminated; ``max_steps`` (4000) → truncated
Success            full/transport: all food in the goal; door_opening: door open
=================  ==========================================================

Scene (metres; the thesis gives no dimensions, its top-view figures put the
button near (550, 150) and the goal near (850, 300), read here as centimetres):
a 10 × 5 room; an inner wall at x = 7 with a 1.5 m door centred at y = 3
separates the goal area (x ≥ 7.5, 1.5 ≤ y ≤ 4.5) from the main room. The nest
(radius 1 m) is at (1.2, 2.5); the button (radius 0.5 m, room for about seven
robots) at (5.5, 1.5), or at a random place in the room with ``button=random``.
Robots: diameter 0.3 m, holonomic, 1 m/s, 2 rad/s. One env step is 0.1 s
(ML-Agents' decision period of 5 physics steps of 0.02 s).

Thresholds are physical, not scripted: the door opens while more than four
robots (``button_robots_needed`` = 5) stand on the button; a food item's floor
friction is (``food_robots_needed`` − 0.5) × a robot's traction, so one robot
cannot move it and four pushing together can. By default the door stays open
once opened (``door_latch``), as in the thesis's procedure where robots leave
the button to push food; with ``door_latch=false`` it closes again when the
button has too few robots and the doorway is clear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from harness.api import Metric, Task
from harness.config import ConfigError, option
from harness.heuristic import lazy_policy
from harness.hookspecs import hookimpl
from harness.run.spec import task_entry_points
from harness.sim import compiled
from harness.sim.hits import HIT_BARRIER, HIT_BODY, HIT_ROBOT, HIT_WALL
from harness.sim.physics import (BodySpec, RobotSpec, in_zone_worlds, ray_cast_worlds, ray_origins,
                                 set_robot_commands_worlds)

FORWARD, BACKWARD, LEFT, RIGHT, TURN_CW, TURN_CCW, STAY = range(7)
# (forward, lateral, turn) unit commands of the seven actions
_ACTION_TABLE = np.array([
    [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1], [0, 0, 1], [0, 0, 0]], dtype=float)
# hit class -> one-hot column (none maps to no column)
_TAG_OF_HIT = {HIT_WALL: 0, HIT_BARRIER: 1, HIT_ROBOT: 2, HIT_BODY: 3}
N_TAGS = 4

ROOM = (0.0, 0.0, 10.0, 5.0)
INNER_WALL_X = 7.0
DOOR_Y, DOOR_WIDTH = 3.0, 1.5
FOOD_LAYOUT_TRIES = 50
GOAL_CENTER, GOAL_HALF = (8.75, 3.0), (1.25, 1.5)
NEST_CENTER, NEST_RADIUS = (1.2, 2.5), 1.0
BUTTON_FIXED, BUTTON_RADIUS = (5.5, 1.5), 0.5
WALL_T = 0.1


@dataclass
class KeyToDoorConfig:
    """Options of ``key_to_door`` (``--set task.KEY=VALUE``)."""

    reward: str = option("sparse", "Reward mode: sparse (R_sparse), dense (R_opendoor + R_transport), "
                         "opendoor or transport.", choices=("sparse", "dense", "opendoor", "transport"))
    n_robots: int = option(9, "Robots in the swarm (thesis: 9; scalability 4, 6, 9, 18, 36).",
                           domain="at_least_one")
    n_food: int = option(3, "Food items (thesis: 3; flexibility 2, 3, 4, 6, 8).", domain="at_least_one")
    food_shape: str = option("disc", "Food shape: disc (cylinder), box (cube), triangle (prism), pentagram.",
                             choices=("disc", "box", "triangle", "pentagram"))
    food_size: float = option(0.6, "Food width across, m (thesis: not given; twice a robot).",
                              domain="positive")
    food_mass: float = option(5.0, "Food mass, kg.", domain="positive")
    transport_direction: str = option(
        "straight", "The d_FtoG of R_transport (Eq. 5.3, 'the direction from the food to the goal "
        "area'): straight, the unit vector to the goal's centre (walls or not); or door, along the "
        "way through the door: where the straight line to the goal's centre does not clear the "
        "doorway by half the item's width, toward the nearest point of the doorway that does "
        "(docs/notes/2026-12-transport-signal.md: for 25 % of items the straight line does not).",
        choices=("straight", "door"))
    sparse_bonus: bool = option(
        False, "Add R_sparse (2.5 to every robot when the door opens or a food item reaches the "
        "goal) to the opendoor, transport and dense rewards: the sub-task's own success paid beside "
        "its dense reward (our reading; R_transport alone pays a crowd on a jammed item as much as "
        "a delivery, docs/notes/2026-12-transport-signal.md). Off: the thesis's dense rewards as "
        "written.")
    food_robots_needed: int = option(4, "Robots needed to move a food item (thesis: more than three).",
                                     domain="at_least_one")
    button: str = option("fixed", "Button position: fixed at (5.5, 1.5) or random in the room.",
                         choices=("fixed", "random"))
    button_robots_needed: int = option(5, "Robots on the button that open the door (thesis: more than four).",
                                       domain="at_least_one")
    door_latch: bool = option(True, "The door stays open once opened.")
    max_steps: int = option(4000, "Episode step limit (thesis: 4000).", domain="at_least_one")
    robot_radius: float = option(0.15, "Robot radius, m (thesis: 0.3 m diameter).", domain="positive")
    robot_mass: float = option(1.0, "Robot mass, kg.", domain="positive")
    robot_force: float = option(10.0, "Robot traction, N.", domain="positive")
    max_speed: float = option(1.0, "Robot top speed, m/s.", domain="positive")
    max_turn_rate: float = option(2.0, "Robot top turn rate, rad/s.", domain="positive")
    n_sensors: int = option(12, "Distance sensors (thesis: 12, 30° apart).", domain="at_least_one")
    sensor_range: float = option(4.0, "Distance-sensor range, m (thesis: 4).", domain="positive")
    ray_tags: bool = option(True, "Each sensor also reports what it hit (wall, door, robot, food).")
    ray_casts: str = option("numpy", "How the distance sensors cast their rays: numpy (the reference) "
                            "or compiled (numba kernels with the same formulas, the 'fast' extra; the "
                            "same observations in every episode compared, raw distances within ~1e-12 "
                            "m; see harness.sim.compiled).", choices=("numpy", "compiled"))
    dt: float = option(0.1, "Seconds per env step.", domain="positive")

    def __post_init__(self):
        # Checked when the options are built (at resolve, before a run starts).
        c = self
        if c.n_robots < 1 or c.n_food < 1 or c.n_sensors < 1:
            raise ConfigError("task.n_robots, task.n_food and task.n_sensors must be at least 1")


class KeyToDoor(Task):
    name = "key_to_door"
    description = "Open a door by crowding a button, then push heavy food to the goal (thesis ch. 5)"
    variants = {
        "full": "open the door, then push all food into the goal area",
        "door_opening": "sub-task: the episode ends when the door opens",
        "transport": "sub-task: the door starts open; push all food into the goal area",
    }
    subtasks = {
        "opendoor": ("door_opening", {"reward": "opendoor", "button": "fixed"}),
        "transport": ("transport", {"reward": "transport", "button": "fixed"}),
    }
    """The thesis's two sub-controllers (ch. 5): each trained with the fixed button, as in
    Experiments 5-6, whatever button the high-level controller then sees."""
    action_kind = "discrete"
    competitive = False
    ranking = (Metric("success", True, "success rate"), Metric("length", False, "episode length"))
    Config = KeyToDoorConfig
    heuristic = lazy_policy("tasks.key_to_door_heuristic:KeyToDoorHeuristic")
    metadata = {"name": "key_to_door_v0", "render_modes": ["human", "rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, backend, variant: str = "full", config=None, backend_config=None,
                 render_mode: str | None = None):
        c = self._setup(backend, variant, config, render_mode)
        if c.ray_casts == "compiled":
            compiled.require()   # a clear error now, not at the first observation
        self.backend_config = backend_config
        self.possible_agents = [f"robot_{i}" for i in range(c.n_robots)]
        self.agents = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        n_obs = 4 + c.n_sensors * (1 + (N_TAGS if c.ray_tags else 0))
        self._obs_space = spaces.Box(-1.0, 1.0, (n_obs,), np.float32)
        self._act_space = spaces.Discrete(7)
        self.robot_spec = RobotSpec(radius=c.robot_radius, mass=c.robot_mass, max_speed=c.max_speed,
                                    max_turn_rate=c.max_turn_rate, max_force=c.robot_force,
                                    drive="holonomic", height=2 * c.robot_radius)
        self.food_spec = BodySpec(shape=c.food_shape, size=c.food_size, mass=c.food_mass,
                                  ground_friction=(c.food_robots_needed - 0.5) * c.robot_force,
                                  contact_friction=1.0, height=0.3)
        self._rng = np.random.default_rng()
        self.world = None

    # ---- scene --------------------------------------------------------------
    def _place_food(self, button):
        """Food positions drawn one by one, each clear of the button, the nest and the
        food before it. Random sequential placement can fill the room before the last
        item fits (8 items of 0.6 m do on some seeds), so a layout that gets stuck is
        drawn again from the start; the first draw, when it succeeds, is unchanged."""
        c, rng = self.cfg, self._rng
        half = c.food_size / 2
        for _layout in range(FOOD_LAYOUT_TRIES):
            placed = []
            for _ in range(c.n_food):
                for _attempt in range(1000):
                    p = np.array([rng.uniform(2.6 + half, INNER_WALL_X - 0.5 - half),
                                  rng.uniform(0.5 + half, ROOM[3] - 0.5 - half)])
                    if np.linalg.norm(p - button) < BUTTON_RADIUS + half + 0.3:
                        continue
                    if np.linalg.norm(p - NEST_CENTER) < NEST_RADIUS + half + 0.2:
                        continue
                    if all(np.linalg.norm(p - q) > c.food_size + 0.3 for q in placed):
                        placed.append(p)
                        break
                else:
                    break  # stuck: draw the layout again
            if len(placed) == c.n_food:
                return placed
        raise ValueError(f"cannot place {c.n_food} food items of size {c.food_size} m "
                         f"in the room ({FOOD_LAYOUT_TRIES} layouts tried); lower task.n_food "
                         f"or task.food_size")

    def _nest_positions(self, n):
        """n robot positions: the points of a randomly shifted hexagonal lattice nearest the
        nest's centre (large swarms spill out of the nest into the room's left end)."""
        r = self.cfg.robot_radius
        spacing = 2 * r + 0.08
        shift = self._rng.uniform(0, spacing, 2)
        xs = np.arange(-1, int(ROOM[2] / spacing) + 1) * spacing
        ys = np.arange(-1, int(ROOM[3] / (spacing * 0.866)) + 1) * spacing * 0.866
        gx, gy = np.meshgrid(xs, ys)
        gx = gx + (np.arange(len(ys))[:, None] % 2) * spacing / 2
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1) + shift
        margin = r + 0.05
        ok = ((pts[:, 0] > margin) & (pts[:, 0] < 2.6) & (pts[:, 1] > margin)
              & (pts[:, 1] < ROOM[3] - margin))
        pts = pts[ok]
        if len(pts) < n:
            raise ValueError(f"{n} robots do not fit the nest end of the room (at most {len(pts)}); "
                             f"lower task.n_robots")
        order = np.argsort(np.linalg.norm(pts - NEST_CENTER, axis=1), kind="stable")
        pts = pts[order[:n]]
        self._rng.shuffle(pts)
        return pts

    def _build_world(self):
        c = self.cfg
        w = self.backend_cls(ROOM, c.dt, self.backend_config)
        x0, y0, x1, y1 = ROOM
        t = WALL_T
        # Outer walls sit just outside the room so its inside is exactly ROOM.
        w.add_wall((x0 - t / 2, y0 - t), (x0 - t / 2, y1 + t), t)
        w.add_wall((x1 + t / 2, y0 - t), (x1 + t / 2, y1 + t), t)
        w.add_wall((x0 - t, y0 - t / 2), (x1 + t, y0 - t / 2), t)
        w.add_wall((x0 - t, y1 + t / 2), (x1 + t, y1 + t / 2), t)
        lo, hi = DOOR_Y - DOOR_WIDTH / 2, DOOR_Y + DOOR_WIDTH / 2
        w.add_wall((INNER_WALL_X, y0), (INNER_WALL_X, lo), t)
        w.add_wall((INNER_WALL_X, hi), (INNER_WALL_X, y1), t)
        self.door = w.add_barrier((INNER_WALL_X, lo), (INNER_WALL_X, hi), t)
        if c.button == "fixed":
            button = np.array(BUTTON_FIXED)
        else:
            while True:
                button = np.array([self._rng.uniform(2.6, INNER_WALL_X - 0.8),
                                   self._rng.uniform(0.7, y1 - 0.7)])
                if np.linalg.norm(button - NEST_CENTER) > NEST_RADIUS + BUTTON_RADIUS + 0.3:
                    break
        w.add_zone("nest", NEST_CENTER, radius=NEST_RADIUS)
        w.add_zone("button", button, radius=BUTTON_RADIUS)
        w.add_zone("goal", GOAL_CENTER, half_extents=GOAL_HALF)
        w.add_robots(self.robot_spec, self._nest_positions(c.n_robots),
                     self._rng.uniform(-math.pi, math.pi, c.n_robots))
        for p in self._place_food(button):
            w.add_body(self.food_spec, p, float(self._rng.uniform(-math.pi, math.pi)))
        if self.variant == "transport":
            w.set_barrier(self.door, False)
        return w

    # ---- PettingZoo API -------------------------------------------------------
    def _reset(self, options):
        self.world = self._build_world()
        self.door_open = self.variant == "transport"
        self.door_open_step = 0 if self.door_open else -1
        self.delivered = np.zeros(self.cfg.n_food, bool)
        self.returns = np.zeros(self.cfg.n_robots)
        self._touching = np.zeros((self.cfg.n_robots, self.cfg.n_food), bool)
        # The seed of the scripted heuristic's own generator (tasks/key_to_door_heuristic.py),
        # drawn every episode whoever plays, so the heuristic's draws leave this one untouched.
        self.heuristic_seed = self._rng.integers(2 ** 63)
        obs = self._observe()
        return obs, {a: {} for a in self.agents}

    def _observe(self):
        obs = self._observe_copies([self])[0]
        return {a: obs[i] for i, a in enumerate(self.agents)}

    @staticmethod
    def _observe_copies(envs):
        """Observations of every robot of every copy, (N, n_robots, n_obs) float32: one sensor
        sweep over all copies (:func:`harness.sim.physics.ray_cast_worlds`), one array."""
        c = envs[0].cfg
        states = [e.world.robot_states() for e in envs]
        pos = np.array([s[0] for s in states])
        head = np.array([s[1] for s in states])
        vel = np.array([s[2] for s in states])
        n_w, n, k = len(envs), c.n_robots, c.n_sensors
        o, ang, owner = ray_origins(pos.reshape(-1, 2), head.reshape(-1), k, 2 * math.pi / k,
                                    c.robot_radius)
        sweep = compiled.ray_cast_worlds if c.ray_casts == "compiled" else ray_cast_worlds
        dist, cls, _ = sweep([e.world for e in envs], o.reshape(n_w, n * k, 2),
                             ang.reshape(n_w, n * k), c.sensor_range,
                             exclude_robot=owner[:n * k], robot_positions=pos)
        cos, sin = np.cos(head), np.sin(head)
        obs = np.empty((n_w, n, envs[0]._obs_space.shape[0]), np.float32)
        obs[..., 0] = (cos * vel[..., 0] + sin * vel[..., 1]) / c.max_speed
        obs[..., 1] = (-sin * vel[..., 0] + cos * vel[..., 1]) / c.max_speed
        obs[..., 2] = sin
        obs[..., 3] = cos
        obs[..., 4:4 + k] = (dist / c.sensor_range).reshape(n_w, n, k)
        if c.ray_tags:
            obs[..., 4 + k:] = _TAG_ONEHOT[cls].reshape(n_w, n, k * N_TAGS)
        np.clip(obs[..., :2], -1.0, 1.0, out=obs[..., :2])
        return obs

    def step(self, actions):
        return self.step_copies([self], [actions])[0]

    @classmethod
    def step_copies(cls, envs, actions):
        idx = np.stack([np.fromiter((a.get(x, STAY) for x in e.possible_agents), int, e.cfg.n_robots)
                        for e, a in zip(envs, actions)])
        live = [e.agents for e in envs]
        obs, reward, terminated, truncated = cls.step_arrays(envs, idx)
        out = []
        for i, e in enumerate(envs):
            e.agents = live[i]  # _finish_step reports the agents of the step, then empties them
            out.append(e._finish_step(reward[i], bool(terminated[i]), bool(truncated[i]),
                                      obs={a: obs[i, j] for j, a in enumerate(live[i])}))
        return out

    @classmethod
    def step_arrays(cls, envs, actions):
        """Step copies of the task together; ``actions`` (N, n_robots) action indices. Returns
        observations (N, n_robots, n_obs) float32, rewards (N, n_robots), terminated and
        truncated (N,). Physics runs per copy; the commands, the rules, the rewards, the
        sensor sweep and the observations once for all copies, as arrays over copies; each
        copy ends exactly where its own ``step`` would."""
        if any(not e.agents for e in envs):
            raise RuntimeError("step_arrays needs every copy mid-episode; reset the finished ones")
        c = envs[0].cfg
        cmd = _ACTION_TABLE[np.asarray(actions)]
        worlds = [e.world for e in envs]
        set_robot_commands_worlds(worlds, cmd[..., 0] * c.max_speed, cmd[..., 1] * c.max_speed,
                                  cmd[..., 2] * c.max_turn_rate)
        for env, w in zip(envs, worlds):
            w.step()
            env.steps += 1
        reward, terminated, truncated = cls._rules_copies(envs)
        obs = cls._observe_copies(envs)
        for i in np.flatnonzero(terminated | truncated):
            envs[i].agents = []
        return obs, reward, terminated, truncated

    @staticmethod
    def _rules_copies(envs):
        """The door, deliveries and rewards of every copy after a physics step, as arrays
        over copies: (reward (N, n_robots), done (N,), truncated (N,))."""
        c = envs[0].cfg
        worlds = [e.world for e in envs]
        pos = np.array([w.robot_positions() for w in worlds])
        on_button = in_zone_worlds(worlds, "button", pos)
        crowd = on_button.sum(axis=1)
        door_open = np.array([e.door_open for e in envs])
        sparse = np.zeros(len(envs))
        for i in np.flatnonzero(~door_open & (crowd >= c.button_robots_needed)):
            env = envs[i]
            env.door_open, env.door_open_step = True, env.steps
            env.world.set_barrier(env.door, False)
            sparse[i] += 2.5
        if not c.door_latch and envs[0].variant == "full":
            for i in np.flatnonzero(door_open & (crowd < c.button_robots_needed)):
                if envs[i]._doorway_clear():
                    envs[i].door_open = False
                    envs[i].world.set_barrier(envs[i].door, True)
        food_pos = np.array([w.body_positions() for w in worlds])
        food_vel = np.array([w.body_velocities() for w in worlds])
        delivered = np.array([e.delivered for e in envs])
        newly = in_zone_worlds(worlds, "goal", food_pos) & ~delivered
        sparse += 2.5 * newly.sum(axis=1)
        delivered |= newly
        touching = np.array([w.robot_body_contacts() for w in worlds])
        reward = KeyToDoor._reward(c, sparse, on_button, touching, food_pos, food_vel)
        for i, env in enumerate(envs):
            env.delivered = delivered[i]
            env._touching = touching[i]
            env.returns += reward[i]
        if envs[0].variant == "door_opening":
            done = np.array([e.door_open for e in envs])
        else:
            done = delivered.all(axis=1)
        steps = np.array([e.steps for e in envs])
        return reward, done, ~done & (steps >= c.max_steps)

    @staticmethod
    def _reward(c, sparse, on_button, touching, food_pos, food_vel):
        """Rewards (N, n_robots) of N copies: ``sparse`` (N,), ``on_button`` (N, n),
        ``touching`` (N, n, food), food positions and velocities (N, food, 2)."""
        mode = c.reward
        n_w, n = on_button.shape
        if mode == "sparse":
            return np.repeat(sparse[:, None], n, axis=1)
        r = np.zeros((n_w, n))
        if mode in ("opendoor", "dense"):
            r += on_button
        if mode in ("transport", "dense"):
            to_goal = KeyToDoor._transport_direction(c, food_pos)
            progress = np.einsum("...fk,...fk->...f", food_vel, to_goal)
            moving = np.linalg.norm(food_vel, axis=-1) > 1e-2
            push = np.where(moving, progress, 0.0)
            # Copy by copy: the same matrix-vector product as one copy alone, bit for bit.
            r += np.array([t @ p for t, p in zip(touching, push)])
        if c.sparse_bonus:
            r += sparse[:, None]
        return r

    @staticmethod
    def _transport_direction(c, food_pos):
        """R_transport's d_FtoG, unit vectors (..., food, 2), under ``transport_direction``."""
        goal = np.asarray(GOAL_CENTER)
        target = np.broadcast_to(goal, food_pos.shape)
        if c.transport_direction == "door":
            # Where the straight line from the food to the goal's centre crosses the inner
            # wall; food west of the wall whose crossing is not clear of the door's jambs by
            # half its width heads for the nearest crossing that is.
            half = c.food_size / 2
            lo, hi = DOOR_Y - DOOR_WIDTH / 2 + half, DOOR_Y + DOOR_WIDTH / 2 - half
            x, y = food_pos[..., 0], food_pos[..., 1]
            cross = y + (INNER_WALL_X - x) / (goal[0] - x) * (goal[1] - y)
            detour = (x < INNER_WALL_X) & ((cross < lo) | (cross > hi))
            waypoint = np.stack([np.full_like(x, INNER_WALL_X), np.clip(cross, lo, hi)], axis=-1)
            target = np.where(detour[..., None], waypoint, target)
        to_goal = target - food_pos
        return to_goal / (np.linalg.norm(to_goal, axis=-1, keepdims=True) + 1e-9)

    def _doorway_clear(self):
        w = self.world
        half = np.array([0.3 + self.cfg.food_size / 2, DOOR_WIDTH / 2])
        ctr = np.array([INNER_WALL_X, DOOR_Y])
        inside = lambda p: np.all(np.abs(p - ctr) <= half, axis=-1)  # noqa: E731
        return not (inside(w.robot_positions()).any() or inside(w.body_positions()).any())

    def _top_view(self):
        return self.world.render_top(px_per_m=40.0)

    def render_legend(self):
        """(label, colour[, dot colour]) of what the top view draws, for ``harness render``."""
        from harness.sim.render import DEFAULT_COLOURS as c

        # The door is drawn while it is closed, so not in the transport variant.
        door = [] if self.variant == "transport" else [("door (closed)", c["barrier"])]
        return [("robot (dot: heading)", c["robot"], c["robot_heading"]), ("food", c["body"]),
                ("nest", c["zone"]["nest"]),
                (f"button ({self.cfg.button_robots_needed} robots open the door)",
                 c["zone"]["button"]), *door, ("goal", c["zone"]["goal"]), ("wall", c["wall"])]

    def render_status(self):
        """The episode's progress in words, from its state (``harness render``'s header)."""
        c, w = self.cfg, self.world
        on_button = int(w.zones["button"].contains(w.robot_positions()).sum())
        if self.door_open:
            door = (f"door open since step {self.door_open_step}" if self.door_open_step > 0
                    else "door open from the start")
        else:
            door = f"door closed: {on_button} of {c.button_robots_needed} robots on the button"
        lines = [door]
        if self.variant != "door_opening":
            d = np.linalg.norm(w.body_positions() - np.asarray(GOAL_CENTER), axis=1)
            lines.append(f"food in the goal {int(self.delivered.sum())}/{c.n_food}, mean "
                         f"food-goal distance {d.mean():.1f} m")
        if not self.agents:
            done = self.door_open if self.variant == "door_opening" else self.delivered.all()
            goal = "the door is open" if self.variant == "door_opening" else "all food in the goal"
            lines.append(f"ended: {goal} (success)" if done else "ended: out of time (step limit)")
        return lines

    # ---- metrics ----------------------------------------------------------------
    def episode_summary(self):
        c = self.cfg
        success = self.door_open if self.variant == "door_opening" else bool(self.delivered.all())
        return {
            "length": float(self.steps),
            "success": float(success),
            "return_mean": float(self.returns.mean()),
            "door_open": float(self.door_open),
            "door_open_step": float(self.door_open_step if self.door_open_step >= 0 else c.max_steps),
            "food_delivered": float(self.delivered.sum()),
        }

# hit class -> its one-hot row (HIT_NONE -> zeros)
_TAG_ONEHOT = np.zeros((5, N_TAGS), np.float32)
for _hit, _col in _TAG_OF_HIT.items():
    _TAG_ONEHOT[_hit, _col] = 1.0


parallel_env, env = task_entry_points(KeyToDoor)  # PettingZoo's entry points


@hookimpl
def harness_register(registry):
    registry.add_task(KeyToDoor)
