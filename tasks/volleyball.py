"""2 v 2 beach volleyball (thesis chapter 4; SPEC task 2).

Two teams of two agents play one point per episode over a 3 m net: the ball
drops above one half, and the team on whose side it lands loses. The world is
built through the physics-backend interface only (its vertical axis: gravity,
jumps and a 3D ball); no engine is imported here.

=================  ==========================================================
Agents             ``blue_0``, ``blue_1`` (x < 10) and ``purple_0``, ``purple_1``
                   (x > 10); ``teams()`` → {"blue": [...], "purple": [...]}.
                   One policy plays either side (observations are mirrored).
Action space       MultiDiscrete([3, 3, 3, 2]), ML-Agents-style branches:
                   [0] forward: 0 none, 1 forward, 2 back;
                   [1] side: 0 none, 1 left, 2 right;
                   [2] rotate: 0 none, 1 left (counter-clockwise), 2 right;
                   [3] jump: 0 no, 1 yes (ignored in the air).
                   Moves are 1.5 m/s along the agent's own axes (forward and
                   side together: 1.5 m/s diagonally); turns 3 rad/s.
Observation space  Box(-1, 1, (11 + n_rays·6,)) float32. The 11 base values, in
                   the agent's own frame (forward, left, up), clipped to ±1:
                   [0] heading from the agent's attack direction (toward the
                   net) / π; [1:4] own velocity: forward, left / 1.5 m/s,
                   vertical / jump speed; [4:7] ball velocity / 8 m/s;
                   [7:10] direction from the agent's centre to the ball:
                   its unit vector (``ball_direction``; ``scaled``: the
                   vector / 20 m); [10] ``touched``. Per IR ray
                   (``n_rays``): distance / ``ray_range`` (1: nothing) and
                   a one-hot of what it hit: net, wall, teammate, opponent,
                   ball.
Rewards            ``sparse`` (R_sparse, Eq. 4.6): +1 to each agent of the team
                   that wins the point, −1 to each of the other, on its last step.
                   ``dense`` (R_dense, Eq. 4.7): +1 to each agent of a team on the
                   step the ball, last touched by that team, crosses the net
                   into the opponent's half; nothing else (no ±1 at the end).
Rules              The ball lands on a side → that side's team loses. Double
                   hit: an agent that touches the ball twice in succession
                   before it crosses the net loses the point for its team (a
                   teammate's touch in between is allowed). ``touched`` is 0 at
                   the start, 1 after the agent touches the ball, 0 for
                   everyone each time the ball crosses the net. A touch counts
                   when contact starts (a ball resting on an agent is one touch).
Variants           ``point``; ``n_rays`` = 0 (Sim. 1, default), 6 / 20 / 100 (Sim. 2).
Episode end        the ball lands, or a double hit → terminated (a winner);
                   ``max_steps`` (3000 = 300 s) → truncated, a draw.
Success            blue won the point. The task is competitive: learners are
                   ranked by ratings from matches, not by this.
Numbers            court 20 × 10 m, net 3 m; agents 1 m high, radius 0.5 m,
                   20 kg, 1.5 m/s, jump 2 m (6.3 m/s take-off, 1.3 s in the
                   air); ball radius 0.25 m, restitution 0.8; g = 2.45 m/s² on
                   the ball, 9.81 m/s² on jumping agents; dt = 0.1 s; unhit
                   ball lands in ≈ 22 steps.
=================  ==========================================================

Scene (metres, z up): the court is 0 ≤ x ≤ 20, 0 ≤ y ≤ 10, with border walls
just outside it. The borders are of unbounded height by default
(``border_height``): the court is closed, the ball bounces back off them and
always lands inside. With a finite ``border_height`` a ball may fly out; it
then counts for the side of the net it lands on (x < 10: blue's side), the
same rule as inside. The net is a wall at x = 10, 0.1 m thick, 3 m high and
across the whole width: agents never pass it (walls stop agents at any
height), the ball flies over it or bounces off it.

Agents are vertical cylinders 1 m high and 1 m across, 20 kg, holonomic, with
200 N of traction (they reach 1.5 m/s in 0.15 s). A jump leaves the floor at
sqrt(2 g_a · 2 m) = 6.3 m/s (g_a = ``agent_gravity``) and peaks at 2 m: an
agent's top then reaches 3 m, the net's height, so it never gets over. Agents
start within ±0.5 m of their half's home points (4.5, 3.5) and (4.5, 6.5)
(purple's turned half a turn about the court's centre), facing the net within
±30°.

The ball (0.27 kg) bounces with restitution 0.8 off the floor, the walls, the
net and the agents. At each reset it is dropped at rest from a height drawn in
``drop_height`` (6–8 m) above a half chosen at random, at a point drawn
uniformly 3.5–6.5 m from the net and 3–7 m across: the middle of the half,
where a defender can reach it.

Two choices where the thesis is silent (why: docs/notes/2026-12-volleyball.md,
"From tasks/volleyball.py's docstring"): the ball's gravity is a quarter of
Earth's (``gravity`` = 2.45 m/s²), so a defender running 1.5 m/s can reach a
drop; agents jump at Earth's gravity (``agent_gravity`` = 9.81 m/s²), so a jump
is over within the ball's fall (``agent_gravity=2.45`` is the old jump). The
direction to the ball (observations 7–9) is a unit vector by default
(``ball_direction="unit"``, as the ML-Agents scene observes
``toBall.normalized``); ``scaled`` is the vector divided by 20 m, the earlier
observation, which a run recorded before the option existed keeps
(``Volleyball.stored_defaults``), so its policy sees what it was trained on.

Mirroring: purple's observations are those of blue in the court turned half a
turn about its centre (10, 5). Every vector is in the agent's own frame, the
heading is measured from the agent's attack direction (+x for blue, −x for
purple), and rays class agents as teammate or opponent, so the mirrored
situation gives purple_i the observation blue_i had.

IR sensors (Sim. 2): ``n_rays`` rays spread evenly over a front arc of
``ray_arc`` degrees (one ray: straight ahead), from the agent's rim, in the
floor plane; they see the net, the borders and the other agents (at any
height). The ball is 3D: a ray sees it as a circle of the ball's radius at its
(x, y) while the ball's lowest point is below the net's top (3 m), so a ball
flying high over the court is out of the sensors' sight.
:meth:`Volleyball.entity_layout` says how an observation splits into entities
(the 11 base values, then one per ray) for an attention features extractor.
The rays only append to the 11 base values (``appended_observation_options``),
so a Sim. 1 policy (no rays) acts on those 11 where a Sim. 2 run records
demonstrations from it (``gail.expert=auto`` takes the reference PPO-dense one)
or plays it in a match; Sim. 2 runs with different rays never meet.

The scripted heuristic (``Volleyball.heuristic``:
:class:`tasks.volleyball_heuristic.VolleyballHeuristic`) wins 98 of 100 games
against ``random`` (see its docstring for how, and the numbers); against itself
it plays rallies of several touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from harness.api import Task
from harness.config import ConfigError, Range, option
from harness.heuristic import lazy_policy
from harness.hookspecs import hookimpl
from harness.run.spec import task_entry_points
from harness.sim import geometry
from harness.sim.hits import HIT_ROBOT, HIT_WALL
from harness.sim.physics import RobotSpec

COURT = (0.0, 0.0, 20.0, 10.0)
NET_X, NET_HEIGHT, NET_T = 10.0, 3.0, 0.1
WALL_T = 0.1
AGENT_RADIUS, AGENT_HEIGHT, AGENT_MASS, AGENT_FORCE = 0.5, 1.0, 20.0, 200.0
TURN_RATE = 3.0
HOMES = np.array([[4.5, 3.5], [4.5, 6.5]])   # blue's home points; purple's are mirrored
DROP_DEPTH = (3.5, 6.5)                       # distance of the drop point from the net, m
DROP_ACROSS = (3.0, 7.0)                      # its y on blue's side (mirrored for purple)
BALL_SPEED_SCALE = 8.0
DIST_SCALE = 20.0

TEAMS = ("blue", "purple")
# What an IR ray reports, one-hot columns
RAY_NET, RAY_WALL, RAY_TEAMMATE, RAY_OPPONENT, RAY_BALL = range(5)
N_RAY_TAGS = 5
N_BASE = 11


@dataclass
class VolleyballConfig:
    """Options of ``volleyball`` (``--set task.KEY=VALUE``)."""

    reward: str = option("sparse", "Reward mode: sparse (±1 for the point) or dense (+1 per hit "
                         "over the net into the opponent's half).", choices=("sparse", "dense"))
    n_rays: int = option(0, "Front IR sensors per agent (thesis Sim. 2: 6, 20, 100; 0: none, Sim. 1).",
                         domain="non_negative")
    ray_arc: float = option(120.0, "Front arc the IR rays span, degrees.",
                            domain=Range(0, 360, low_open=True))
    ray_range: float = option(20.0, "IR sensor range, m.", domain="positive")
    max_steps: int = option(3000, "Episode step limit (a draw when reached).", domain="at_least_one")
    dt: float = option(0.1, "Seconds per env step.", domain="positive")
    gravity: float = option(2.45, "Gravity on the ball, m/s² (a quarter of Earth's: see the module "
                            "docstring).", domain="positive")
    agent_gravity: float = option(9.81, "Gravity on the agents' jumps, m/s² (Earth's: a 2 m jump is "
                                  "over in 1.3 s; see the module docstring).", domain="positive")
    agent_speed: float = option(1.5, "Agents' top running speed, m/s (thesis: 1.5).", domain="positive")
    jump_height: float = option(2.0, "Agents' highest jump, m (thesis: 2, below the 3 m net).",
                                domain="positive")
    ball_radius: float = option(0.25, "Ball radius, m.", domain="positive")
    ball_mass: float = option(0.27, "Ball mass, kg.", domain="positive")
    ball_restitution: float = option(0.8, "Ball restitution against floor, walls, net and agents.",
                                     domain="unit_interval")
    drop_height: tuple[float, float] = option((6.0, 8.0), "Range of the ball's drop height, m.",
                                              domain="positive")
    ball_direction: str = option(
        "unit", "Observations 7–9, the direction from the agent to the ball in its own frame: "
                "unit (the unit vector, as ML-Agents' volleyball scene gives it) or scaled (the "
                "vector / 20 m, this task's observation before the unit one; a ball within reach "
                "then reads ±0.05). See the module docstring.", choices=("unit", "scaled"))
    border_height: float | None = option(None, "Height of the court's border walls, m "
                                         "(none: unbounded, the ball never leaves the court).",
                                         domain="positive")

    def __post_init__(self):
        # Checked when the options are built (at resolve, before a run starts).
        c = self
        if c.n_rays < 0:
            raise ConfigError("task.n_rays must be 0 or more")
        if not 0.0 < c.jump_height < NET_HEIGHT:
            raise ConfigError(f"task.jump_height must lie in (0, {NET_HEIGHT}) m: an agent must not "
                              f"jump over the net")
        if not (c.gravity > 0 and c.agent_gravity > 0):
            raise ConfigError("task.gravity and task.agent_gravity are positive accelerations, m/s²")
        if not c.drop_height[0] <= c.drop_height[1] or c.drop_height[0] <= c.ball_radius:
            raise ConfigError("task.drop_height is (low, high) with ball_radius < low <= high")


class Volleyball(Task):
    name = "volleyball"
    description = "2 v 2 beach volleyball over a 3 m net, one point per episode (thesis ch. 4)"
    variants = {"point": "one point per episode: the ball drops above a random half"}
    action_kind = "multi_discrete"
    competitive = True
    # The IR sensors append 6 values a ray after the 11 base ones: an expert without them
    # acts on those 11 where a learner with them records its demonstrations (Sim. 2).
    appended_observation_options = ("n_rays", "ray_arc", "ray_range")
    stored_defaults = {"ball_direction": "scaled"}   # what runs recorded before the option saw
    ranking = ()   # competitive: ranked by ratings from matches
    required_features = frozenset({"vertical", "ball"})
    Config = VolleyballConfig
    heuristic = lazy_policy("tasks.volleyball_heuristic:VolleyballHeuristic")
    metadata = {"name": "volleyball_v0", "render_modes": ["human", "rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, backend, variant: str = "point", config=None, backend_config=None,
                 render_mode: str | None = None):
        c = self._setup(backend, variant, config, render_mode)
        self.backend_config = backend_config
        self.possible_agents = ["blue_0", "blue_1", "purple_0", "purple_1"]
        self.agents = []
        self.team_of = np.array([0, 0, 1, 1])            # 0 blue, 1 purple
        self.side = np.array([1.0, 1.0, -1.0, -1.0])     # attack direction along x
        self._home_heading = np.where(self.side > 0, 0.0, math.pi)   # facing the net
        self.jump_speed = math.sqrt(2.0 * c.agent_gravity * c.jump_height)
        self.robot_spec = RobotSpec(radius=AGENT_RADIUS, mass=AGENT_MASS, max_speed=c.agent_speed,
                                    max_turn_rate=TURN_RATE, max_force=AGENT_FORCE,
                                    drive="holonomic", height=AGENT_HEIGHT)
        self._obs_space = spaces.Box(-1.0, 1.0, (N_BASE + c.n_rays * (1 + N_RAY_TAGS),), np.float32)
        self._act_space = spaces.MultiDiscrete([3, 3, 3, 2])
        half = math.radians(c.ray_arc) / 2
        self._ray_rel = np.linspace(-half, half, c.n_rays) if c.n_rays > 1 else np.zeros(c.n_rays)
        self._rng = np.random.default_rng()
        self.world = None

    def teams(self):
        return {"blue": ["blue_0", "blue_1"], "purple": ["purple_0", "purple_1"]}

    def entity_layout(self) -> list[tuple[str, int, int]]:
        """How an observation splits into entities: (kind, start, stop) slices, the 11 base
        values as one ``"base"`` entity, then one ``"ray"`` entity (6 values) per IR ray."""
        k = 1 + N_RAY_TAGS
        return [("base", 0, N_BASE)] + [("ray", N_BASE + i * k, N_BASE + (i + 1) * k)
                                        for i in range(self.cfg.n_rays)]

    # ---- scene ------------------------------------------------------------------
    def _build_world(self):
        c, rng = self.cfg, self._rng
        w = self.backend_cls(COURT, c.dt, self.backend_config)
        x0, y0, x1, y1 = COURT
        t, hb = WALL_T, c.border_height
        # Borders just outside the court, so its inside is exactly COURT.
        w.add_wall((x0 - t / 2, y0 - t), (x0 - t / 2, y1 + t), t, height=hb)
        w.add_wall((x1 + t / 2, y0 - t), (x1 + t / 2, y1 + t), t, height=hb)
        w.add_wall((x0 - t, y0 - t / 2), (x1 + t, y0 - t / 2), t, height=hb)
        w.add_wall((x0 - t, y1 + t / 2), (x1 + t, y1 + t / 2), t, height=hb)
        self.net_id = w.add_wall((NET_X, y0 - t), (NET_X, y1 + t), NET_T, height=NET_HEIGHT)
        homes = np.concatenate([HOMES, _mirror(HOMES)])
        pos = homes + rng.uniform(-0.5, 0.5, (4, 2))
        heads = np.where(self.side > 0, 0.0, math.pi) + rng.uniform(-math.pi / 6, math.pi / 6, 4)
        w.add_robots(self.robot_spec, pos, heads)
        w.set_gravity(c.gravity, robots=c.agent_gravity)
        serve = int(rng.integers(2))                  # 0: above blue's half, 1: purple's
        p = np.array([NET_X - rng.uniform(*DROP_DEPTH), rng.uniform(*DROP_ACROSS)])
        if serve:
            p = _mirror(p)
        w.add_ball(c.ball_radius, c.ball_mass, c.ball_restitution,
                   (p[0], p[1], rng.uniform(*c.drop_height)), (0.0, 0.0, 0.0))
        self.serve_side = serve
        return w

    # ---- PettingZoo API -------------------------------------------------------------
    def _reset(self, options):
        self.world = self._build_world()
        self.returns = np.zeros(4)
        self.touched = np.zeros(4, np.float32)
        self._contact = np.zeros(4, bool)      # in contact at the end of the last step
        self.last_toucher = -1                 # since the ball last crossed the net (-1: none)
        self._last_event = None                # index in events of the last touch since then
        self._ball_side = 0 if self.world.ball_state()[0][0] < NET_X else 1
        self._z_prev = np.zeros(4)
        self._vz = np.zeros(4)
        self.winner = 0
        self.end_reason = ""
        self.hits = np.zeros(4, int)
        self.attacks = np.zeros(4, int)
        self.passes = np.zeros(2, int)
        self.events: list[dict] = []
        self._lost_point_distance = float("nan")
        self._receive_distances: list[float] = []
        return self._observe(), {a: {} for a in self.agents}

    def step(self, actions):
        c, w = self.cfg, self.world
        act = np.zeros((4, 4), int)
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act[i] = np.asarray(actions[a], int).reshape(4)
        forward = (act[:, 0] == 1).astype(float) - (act[:, 0] == 2)
        lateral = (act[:, 1] == 1).astype(float) - (act[:, 1] == 2)
        turn = (act[:, 2] == 1).astype(float) - (act[:, 2] == 2)
        w.set_robot_commands(forward * c.agent_speed, lateral * c.agent_speed, turn * TURN_RATE)
        jump = act[:, 3] == 1
        if jump.any():
            w.robot_jump(jump, self.jump_speed)
        w.step()
        self.steps += 1
        z = w.robot_heights()
        self._vz = (z - self._z_prev) / c.dt
        self._z_prev = z

        reward = np.zeros(4)
        loser = self._referee(reward)
        done = loser >= 0
        if done:
            self.winner = 1 if loser == 1 else -1
            if c.reward == "sparse":
                reward += np.where(self.team_of == loser, -1.0, 1.0)
        truncated = not done and self.steps >= c.max_steps
        if truncated:
            self.end_reason = "time"
        self.returns += reward
        return self._finish_step(reward, done, truncated)

    def _referee(self, reward) -> int:
        """Apply the rules to the step just taken: touches, the double hit, crossings of the
        net and the landing. Adds dense rewards to ``reward``; returns the team that lost the
        point (0 blue, 1 purple) or -1."""
        w = self.world
        p, _ = w.ball_state()
        contacts = w.ball_robot_contacts()
        started = np.flatnonzero(contacts & ~self._contact)
        self._contact = contacts
        pos = w.robot_positions()
        for i in started.tolist():
            team = self.team_of[i]
            if i == self.last_toucher:
                self._end_point(team, "double_hit", p, pos)
                return team
            self.hits[i] += 1
            self.touched[i] = 1.0
            mate = i ^ 1
            event = {"kind": "hit", "step": self.steps, "agent": self.possible_agents[i],
                     "team": TEAMS[team], "role": "hit", "x": float(pos[i, 0]), "y": float(pos[i, 1]),
                     "ball": [float(v) for v in p],
                     "teammate_distance": float(np.linalg.norm(pos[i] - pos[mate]))}
            self._receive_distances.append(event["teammate_distance"])
            prev = self._last_event
            if self.last_toucher == mate:   # the teammate touched last: a pass
                self.passes[team] += 1
                event["role"] = "catcher"
                if self.events[prev]["role"] == "hit":
                    self.events[prev]["role"] = "passer"
            self.events.append(event)
            self._last_event = len(self.events) - 1
            self.last_toucher = i
        side = 0 if p[0] < NET_X else 1
        if side != self._ball_side:
            hitter = self.last_toucher
            if hitter >= 0 and self.team_of[hitter] == self._ball_side:   # sent over by its team
                self.attacks[hitter] += 1
                self.events[self._last_event]["attack"] = True
                if self.cfg.reward == "dense":
                    reward += (self.team_of == self.team_of[hitter]).astype(float)
            self._ball_side = side
            self.touched[:] = 0.0
            self.last_toucher = -1
            self._last_event = None
        if w.ball_floor_contact():
            self._end_point(side, "landed", p, pos)
            return side
        return -1

    def _end_point(self, loser, reason, p, pos):
        self.end_reason = reason
        mates = pos[self.team_of == loser]
        self._lost_point_distance = float(np.linalg.norm(mates - p[:2], axis=1).mean())
        self.events.append({"kind": "point", "step": self.steps, "loser": TEAMS[loser], "reason": reason,
                            "x": float(p[0]), "y": float(p[1])})

    # ---- observations ---------------------------------------------------------------------
    def _observe(self):
        c, w = self.cfg, self.world
        pos, head, vel = w.robot_states()
        z = w.robot_heights()
        bp, bv = w.ball_state()
        cos, sin = np.cos(head), np.sin(head)
        obs = np.empty((4, self._obs_space.shape[0]), np.float32)
        obs[:, 0] = _wrap(head - self._home_heading) / math.pi
        obs[:, 1] = (cos * vel[:, 0] + sin * vel[:, 1]) / c.agent_speed
        obs[:, 2] = (-sin * vel[:, 0] + cos * vel[:, 1]) / c.agent_speed
        obs[:, 3] = self._vz / self.jump_speed
        obs[:, 4] = (cos * bv[0] + sin * bv[1]) / BALL_SPEED_SCALE
        obs[:, 5] = (-sin * bv[0] + cos * bv[1]) / BALL_SPEED_SCALE
        obs[:, 6] = bv[2] / BALL_SPEED_SCALE
        rel = bp[:2] - pos
        obs[:, 7] = cos * rel[:, 0] + sin * rel[:, 1]
        obs[:, 8] = -sin * rel[:, 0] + cos * rel[:, 1]
        obs[:, 9] = bp[2] - z - AGENT_HEIGHT / 2
        if c.ball_direction == "unit":   # never zero: the ball cannot be at an agent's centre
            obs[:, 7:10] /= np.sqrt(np.einsum("ij,ij->i", obs[:, 7:10], obs[:, 7:10]))[:, None]
        else:
            obs[:, 7:10] /= DIST_SCALE
        obs[:, 10] = self.touched
        if c.n_rays:
            obs[:, N_BASE:] = self._ir(pos, head, bp)
        np.minimum(np.maximum(obs, -1.0, out=obs), 1.0, out=obs)   # np.clip, less its wrapper
        return {a: obs[i] for i, a in enumerate(self.agents)}

    def _ir(self, pos, head, bp):
        """All agents' IR rays in one ray cast: (4, n_rays·6) distances and one-hot tags."""
        c, w = self.cfg, self.world
        k = c.n_rays
        ang = (head[:, None] + self._ray_rel[None, :]).reshape(-1)
        owner = np.repeat(np.arange(4), k)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        o = pos[owner] + AGENT_RADIUS * d
        dist, cls, idx = w.ray_cast(o, ang, c.ray_range, exclude_robot=owner, robot_positions=pos)
        tag = np.full(len(o), -1)
        wall = cls == HIT_WALL
        tag[wall] = np.where(idx[wall] == self.net_id, RAY_NET, RAY_WALL)
        robot = cls == HIT_ROBOT
        same = self.team_of[np.where(robot, idx, 0)] == self.team_of[owner]
        tag[robot] = np.where(same[robot], RAY_TEAMMATE, RAY_OPPONENT)
        if bp[2] - c.ball_radius < NET_HEIGHT:   # in the sensors' plane (see module docstring)
            t = geometry.ray_circles(o, d, bp[None, :2], np.array([c.ball_radius]))[:, 0]
            closer = t < dist
            dist = np.where(closer, t, dist)
            tag[closer] = RAY_BALL
        out = np.zeros((4 * k, 1 + N_RAY_TAGS), np.float32)
        out[:, 0] = dist / c.ray_range
        hit = tag >= 0
        out[np.flatnonzero(hit), 1 + tag[hit]] = 1.0
        # Ray-major inside each agent: [ray 0 (dist, tags), ray 1, ...] as entity_layout says.
        return out.reshape(4, k * (1 + N_RAY_TAGS))

    # What the top view draws over the world's own picture (blue: the default robot colour).
    purple_colour = (150, 60, 170)

    @staticmethod
    def ball_colour(height: float) -> tuple[int, int, int]:
        """The ball's colour at ``height`` m: lighter the higher it flies."""
        return int(min(255, 200 + 8 * height)), int(min(255, 120 + 15 * height)), 30

    def _top_view(self):
        px = 20.0
        img = self.world.render_top(px_per_m=px)
        h, wdt = img.shape[:2]
        ys, xs = np.mgrid[0:h, 0:wdt]
        gx, gy = (xs + 0.5) / px, COURT[3] - (ys + 0.5) / px
        pos = self.world.robot_positions()
        for i in (2, 3):   # purple agents over the default (blue) robot colour
            img[(gx - pos[i, 0]) ** 2 + (gy - pos[i, 1]) ** 2 <= (0.7 * AGENT_RADIUS) ** 2] = \
                self.purple_colour
        bp, _ = self.world.ball_state()
        # The ball: its shadow on the floor, and the ball drawn lighter the higher it flies.
        r = self.cfg.ball_radius
        img[(gx - bp[0]) ** 2 + (gy - bp[1]) ** 2 <= r * r] = self.ball_colour(bp[2])
        return img

    def render_legend(self):
        """(label, colour[, dot colour]) of what the top view draws, for ``harness render``."""
        from harness.sim.render import DEFAULT_COLOURS as c

        return [("blue team (dot: heading)", c["robot"], c["robot_heading"]),
                ("purple team", c["robot"], self.purple_colour),
                ("ball, low", self.ball_colour(0.0)), ("ball, high", self.ball_colour(8.0)),
                ("net and borders", c["wall"])]

    def render_status(self):
        """The point in words, from the episode's state (``harness render``'s header): who
        it was served to, the touches, who touched last, the ball's height; at the end who
        won it and how."""
        bp, _ = self.world.ball_state()
        served = f"dropped over {TEAMS[self.serve_side]}'s half"
        touches = f"touches blue {self.hits[:2].sum()}, purple {self.hits[2:].sum()}"
        last = (f"last touch {self.possible_agents[self.last_toucher]}"
                if self.last_toucher >= 0 else "no touch since the net")
        lines = [f"{served}  ·  {touches}  ·  {last}  ·  ball {bp[2]:.1f} m up"]
        if self.end_reason == "time":
            lines.append("ended: time out, a draw")
        elif self.end_reason:
            winner, loser = ("blue", "purple") if self.winner == 1 else ("purple", "blue")
            how = ("the ball landed on " + loser + "'s side" if self.end_reason == "landed"
                   else "double hit by " + loser)
            lines.append(f"point to {winner}: {how}  ·  score blue {int(self.winner == 1)} - "
                         f"{int(self.winner == -1)} purple")
        else:
            lines.append("score blue 0 - 0 purple  ·  one point an episode")
        return lines

    # ---- metrics ------------------------------------------------------------------------------
    def episode_summary(self):
        """``winner`` +1 blue, −1 purple, 0 draw (time out); ``success`` = blue won;
        ``hits``, ``passes`` and ``attacks_*`` count touches, passes (passer then catcher of one
        team before the ball crosses) and touches that sent the ball over; ``lost_point_distance``
        is the mean distance of the losing team's agents to the ball when the point ended (Fig.
        4.16-4.17; NaN for a draw); ``receive_teammate_distance`` the mean distance between a
        toucher and its teammate at the touches (Fig. 4.18; NaN without touches)."""
        s = {
            "length": float(self.steps),
            "success": float(self.winner == 1),
            "return_mean": float(self.returns.mean()),
            "winner": float(self.winner),
            "score_blue": float(self.winner == 1),
            "score_purple": float(self.winner == -1),
            "double_hit": float(self.end_reason == "double_hit"),
            "hits": float(self.hits.sum()),
            "passes": float(self.passes.sum()),
            "passes_blue": float(self.passes[0]),
            "passes_purple": float(self.passes[1]),
            "lost_point_distance": self._lost_point_distance,
            "receive_teammate_distance": (float(np.mean(self._receive_distances))
                                          if self._receive_distances else float("nan")),
        }
        for i, a in enumerate(self.possible_agents):
            s[f"attacks_{a}"] = float(self.attacks[i])
        return s

    def episode_events(self) -> list[dict]:
        """The episode's events in order, for heat maps: one dict per touch (``kind`` "hit":
        step, agent, team, role "hit" | "passer" | "catcher", the agent's x, y, the ball's
        position, the teammate's distance, ``attack`` when it sent the ball over), and one
        ``kind`` "point" at the end (loser, reason "landed" | "double_hit", the ball's x, y)."""
        return [dict(e) for e in self.events]


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _mirror(p):
    """Points turned half a turn about the court's centre: blue's side to purple's."""
    return np.array([COURT[2], COURT[3]]) - np.asarray(p, float)


parallel_env, env = task_entry_points(Volleyball)  # PettingZoo's entry points


@hookimpl
def harness_register(registry):
    registry.add_task(Volleyball)
