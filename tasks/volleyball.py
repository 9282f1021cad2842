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
                   [7:10] vector from the agent's centre to the ball / 20 m;
                   [10] ``touched``. Per IR ray (``n_rays``): distance /
                   ``ray_range`` (1: nothing) and a one-hot of what it hit:
                   net, wall, teammate, opponent, ball.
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

The ball's gravity is a quarter of Earth's (``gravity`` = 2.45 m/s²); the
thesis gives none. At Earth's gravity a ball dropped from 6 m lands in 1.1 s,
in which an agent running 1.5 m/s (the thesis's speed) covers 1.6 m, so a
defender could reach only drops that fall on it. A quarter g doubles the
ball's time scales while its heights stay (the drop, the 3 m net) — the floaty
ball of game-engine volleyball scenes. With dt = 0.1 s (ML-Agents' decision
period of 5 physics steps of 0.02 s) an unhit ball lands after about 22 steps,
as the thesis's sparse-reward PPO agents' ≈ 20-step episodes (they never hit
the ball).

Agents jump at Earth's gravity (``agent_gravity`` = 9.81 m/s²), not the
ball's: a 2 m jump takes off at 6.3 m/s and is over in 1.3 s (13 steps), within
the ball's 2.0–2.4 s fall from the drop height to an agent's top. Game-engine
volleyball scenes do the same: Ultimate Volleyball (the ML-Agents scene with
the thesis's action branches and run speed) pulls falling agents down with an
extra force "to make jumps look less floaty" while its ball falls with the
scene's gravity. Under the ball's quarter g a jump would take off at 3.1 m/s
and last 2.6 s, longer than a whole unhit point; uniform random actions press
jump on half the steps, so a random agent was airborne from the first step or
two and sinking when the ball arrived, and none of its touches sent the ball
over the net: not one dense reward in 1500 random points (issue #16). With the
agents' own g, 13 % of such touches go over and about 3 % of random points
earn a dense reward, a signal PPO can learn from, while the heuristic still
wins nearly every point against random (``benchmarks/volleyball_probe.py``,
``benchmarks/learning_signal.py``; docs/RESULTS.md). Every height and speed
the thesis gives stays as it is; ``agent_gravity=2.45`` is the old jump.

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

The scripted heuristic (:meth:`Volleyball.heuristic_actions`) wins 98 % of
points against ``random`` (see its docstring for how, and the numbers);
against itself it plays rallies of several touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from harness import geometry
from harness.api import Task
from harness.config import option
from harness.hookspecs import hookimpl
from harness.physics import HIT_ROBOT, HIT_WALL, RobotSpec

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
    n_rays: int = option(0, "Front IR sensors per agent (thesis Sim. 2: 6, 20, 100; 0: none, Sim. 1).")
    ray_arc: float = option(120.0, "Front arc the IR rays span, degrees.")
    ray_range: float = option(20.0, "IR sensor range, m.")
    max_steps: int = option(3000, "Episode step limit (a draw when reached).")
    dt: float = option(0.1, "Seconds per env step.")
    gravity: float = option(2.45, "Gravity on the ball, m/s² (a quarter of Earth's: see the module "
                            "docstring).")
    agent_gravity: float = option(9.81, "Gravity on the agents' jumps, m/s² (Earth's: a 2 m jump is "
                                  "over in 1.3 s; see the module docstring).")
    agent_speed: float = option(1.5, "Agents' top running speed, m/s (thesis: 1.5).")
    jump_height: float = option(2.0, "Agents' highest jump, m (thesis: 2, below the 3 m net).")
    ball_radius: float = option(0.25, "Ball radius, m.")
    ball_mass: float = option(0.27, "Ball mass, kg.")
    ball_restitution: float = option(0.8, "Ball restitution against floor, walls, net and agents.")
    drop_height: tuple[float, float] = option((6.0, 8.0), "Range of the ball's drop height, m.")
    border_height: float | None = option(None, "Height of the court's border walls, m "
                                         "(none: unbounded, the ball never leaves the court).")


class Volleyball(Task):
    name = "volleyball"
    description = "2 v 2 beach volleyball over a 3 m net, one point per episode (thesis ch. 4)"
    variants = {"point": "one point per episode: the ball drops above a random half"}
    action_kind = "discrete"
    competitive = True
    ranking = ()   # competitive: ranked by ratings from matches
    required_features = frozenset({"vertical", "ball"})
    Config = VolleyballConfig
    metadata = {"name": "volleyball_v0", "render_modes": ["rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, backend="pymunk", variant: str = "point", config=None, backend_config=None,
                 render_mode: str | None = None):
        c = self._setup(backend, variant, config, render_mode)
        if c.n_rays < 0:
            raise ValueError("task.n_rays must be 0 or more")
        if not 0.0 < c.jump_height < NET_HEIGHT:
            raise ValueError(f"task.jump_height must lie in (0, {NET_HEIGHT}) m: an agent must not "
                             f"jump over the net")
        if not (c.gravity > 0 and c.agent_gravity > 0):
            raise ValueError("task.gravity and task.agent_gravity are positive accelerations, m/s²")
        if not c.drop_height[0] <= c.drop_height[1] or c.drop_height[0] <= c.ball_radius:
            raise ValueError("task.drop_height is (low, high) with ball_radius < low <= high")
        self.backend_config = backend_config
        self.possible_agents = ["blue_0", "blue_1", "purple_0", "purple_1"]
        self.agents = []
        self.team_of = np.array([0, 0, 1, 1])            # 0 blue, 1 purple
        self.side = np.array([1.0, 1.0, -1.0, -1.0])     # attack direction along x
        self.jump_speed = math.sqrt(2.0 * c.agent_gravity * c.jump_height)
        # The heuristic's contact model: jump moments over one jump's air time, and a time
        # step that keeps the ball's travel per step near 4 cm at Earth's g or any other.
        self._jump_delays = int(math.ceil(2 * self.jump_speed / c.agent_gravity / c.dt)) + 1
        self._tau = 0.004 * math.sqrt(9.81 / c.gravity)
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
    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.world = self._build_world()
        self.agents = list(self.possible_agents)
        self.steps = 0
        self.returns = np.zeros(4)
        self.touched = np.zeros(4, np.float32)
        self._contact = np.zeros(4, bool)      # in contact at the end of the last step
        self._last_toucher = -1                # since the ball last crossed the net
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
        self._stand_cache = None
        self._jump_plan = None          # (receiver, env step of its jump; inf: no jump)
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
        obs = self._observe()
        agents = self.agents
        rewards = {a: float(reward[i]) for i, a in enumerate(agents)}
        terms = dict.fromkeys(agents, done)
        truncs = dict.fromkeys(agents, truncated)
        infos = {a: {} for a in agents}
        if done or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos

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
            if i == self._last_toucher:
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
            if self._last_toucher == mate:   # the teammate touched last: a pass
                self.passes[team] += 1
                event["role"] = "catcher"
                if self.events[prev]["role"] == "hit":
                    self.events[prev]["role"] = "passer"
            self.events.append(event)
            self._last_event = len(self.events) - 1
            self._last_toucher = i
        side = 0 if p[0] < NET_X else 1
        if side != self._ball_side:
            hitter = self._last_toucher
            if hitter >= 0 and self.team_of[hitter] == self._ball_side:   # sent over by its team
                self.attacks[hitter] += 1
                self.events[self._last_event]["attack"] = True
                if self.cfg.reward == "dense":
                    reward += (self.team_of == self.team_of[hitter]).astype(float)
            self._ball_side = side
            self.touched[:] = 0.0
            self._last_toucher = -1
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
        base = np.where(self.side > 0, 0.0, math.pi)
        obs[:, 0] = _wrap(head - base) / math.pi
        obs[:, 1] = (cos * vel[:, 0] + sin * vel[:, 1]) / c.agent_speed
        obs[:, 2] = (-sin * vel[:, 0] + cos * vel[:, 1]) / c.agent_speed
        obs[:, 3] = self._vz / self.jump_speed
        obs[:, 4] = (cos * bv[0] + sin * bv[1]) / BALL_SPEED_SCALE
        obs[:, 5] = (-sin * bv[0] + cos * bv[1]) / BALL_SPEED_SCALE
        obs[:, 6] = bv[2] / BALL_SPEED_SCALE
        rel = bp[:2] - pos
        obs[:, 7] = (cos * rel[:, 0] + sin * rel[:, 1]) / DIST_SCALE
        obs[:, 8] = (-sin * rel[:, 0] + cos * rel[:, 1]) / DIST_SCALE
        obs[:, 9] = (bp[2] - z - AGENT_HEIGHT / 2) / DIST_SCALE
        obs[:, 10] = self.touched
        if c.n_rays:
            obs[:, N_BASE:] = self._ir(pos, head, bp)
        np.clip(obs, -1.0, 1.0, out=obs)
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

    def render(self):
        if self.render_mode != "rgb_array" or self.world is None:
            return None
        px = 20.0
        img = self.world.render_top(px_per_m=px)
        h, wdt = img.shape[:2]
        ys, xs = np.mgrid[0:h, 0:wdt]
        gx, gy = (xs + 0.5) / px, COURT[3] - (ys + 0.5) / px
        pos = self.world.robot_positions()
        for i in (2, 3):   # purple agents over the default (blue) robot colour
            img[(gx - pos[i, 0]) ** 2 + (gy - pos[i, 1]) ** 2 <= (0.7 * AGENT_RADIUS) ** 2] = (150, 60, 170)
        bp, _ = self.world.ball_state()
        # The ball: its shadow on the floor, and the ball drawn lighter the higher it flies.
        r = self.cfg.ball_radius
        img[(gx - bp[0]) ** 2 + (gy - bp[1]) ** 2 <= r * r] = (
            int(min(255, 200 + 8 * bp[2])), int(min(255, 120 + 15 * bp[2])), 30)
        return img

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

    # ---- scripted heuristic ------------------------------------------------------------------------
    def heuristic_actions(self):
        """Scripted players (privileged state). The team on whose side the ball will come down
        sends its agent nearer that point (and allowed to touch the ball: not the last
        toucher) to stand just behind it, so that the ball strikes the front rim of the
        agent's top and glances toward the net; the agent jumps at the moment that, by the
        task's own model of the contact (:meth:`_hit_quality`), sends the ball over the net
        with room to spare, into the opponents' half, far from them. Its teammate keeps its
        distance at the home point of the other lane; with the ball bound for the other half
        both wait at their home points, facing the net.

        Against ``random`` it wins 98 of 100 games, sides swapped every game
        (``harness match heuristic random --task volleyball --games 100``, pymunk;
        docs/RESULTS.md); ``tests/test_volleyball.py::test_heuristic_beats_random`` plays
        10 a side. The points it loses it could not reach in time, or the contact went
        otherwise than its model said."""
        c, w = self.cfg, self.world
        pos, head, vel = w.robot_states()
        z = w.robot_heights()
        bp, bv = w.ball_state()
        target = np.concatenate([HOMES, _mirror(HOMES)])
        jump = np.zeros(4, bool)
        anchor = _descent_point(bp, bv, c.gravity, 1.8)
        anchor_side = 0 if anchor[0] < NET_X else 1
        team = anchor_side
        members = np.flatnonzero(self.team_of == team)
        eligible = [i for i in members.tolist() if i != self._last_toucher]
        if eligible:
            d = np.linalg.norm(pos[eligible] - anchor, axis=1)
            i = eligible[int(np.argmin(d))]
            opponents = pos[self.team_of != team]
            stand, jump_now = self._plan_receiver(i, pos[i], vel[i], z[i], bp, bv, opponents)
            target[i] = stand
            jump[i] = jump_now
            # The teammate keeps its distance: it waits at the home point of the other lane.
            st = stand if self.side[i] > 0 else _mirror(stand)
            cover = HOMES[0] if st[1] > 5.0 else HOMES[1]
            target[i ^ 1] = cover if self.side[i] > 0 else _mirror(cover)
        want_head = np.where(self.side > 0, 0.0, math.pi)
        acts = _steer(target, want_head, pos, vel, head, AGENT_FORCE / AGENT_MASS, c.agent_speed, c.dt)
        acts[:, 3] = jump
        return {a: acts[i].copy() for i, a in enumerate(self.agents)}

    def heuristic_action(self, agent):
        return self.heuristic_actions()[agent]

    def _plan_receiver(self, i, q, v, z, bp, bv, opponents):
        """Where receiver i should stand and whether it jumps now: (stand (2,), jump)."""
        c = self.cfg
        s = self.side[i]
        if z > 1e-6:
            return q, False            # in the air: hold still, the contact is on its way
        if float(np.linalg.norm(v)) < 0.3:
            # In place: pick the jump moment (or none) that works best from exactly here, and
            # keep to it while it still works (a plan remade each step would drift).
            t_jump = np.concatenate([np.arange(self._jump_delays) * c.dt, [np.inf]])
            qual = self._hit_quality(bp, bv, np.repeat(q[None], len(t_jump), axis=0), t_jump,
                                     s, opponents)
            plan = self._jump_plan
            if plan is not None and plan[0] == i:
                k = plan[1] - self.steps if np.isfinite(plan[1]) else len(qual) - 1
                if 0 <= k < len(qual) and qual[k] > _FEASIBLE:
                    return q, k == 0
            best = int(np.argmax(qual))
            if qual[best] > _FEASIBLE:
                self._jump_plan = (i, self.steps + best if best < len(qual) - 1 else np.inf)
                return q, best == 0
            # Nothing works from here (the agent stops within ~5 cm of its aim, and the band
            # that works can be narrower): one step's nudge (~10 cm) to where the most does.
            nudges = q + _NUDGE * np.stack([np.cos(_NUDGE_DIRS), np.sin(_NUDGE_DIRS)], axis=1)
            qual = self._hit_quality(bp, bv, np.repeat(nudges, len(t_jump), axis=0),
                                     np.tile(t_jump, len(nudges)), s, opponents)
            qual = qual.reshape(len(nudges), len(t_jump))
            qual[:, :2] = _INFEASIBLE          # the nudge takes a step or two to settle
            count = (qual > _FEASIBLE).sum(axis=1) * self._inside_half(nudges, s)
            if count.max() > 0:
                return nudges[int(np.argmax(count))], False
        # The stand holds while the ball flies as predicted (no touch, no bounce since).
        cached = self._stand_cache
        if (cached is not None and cached[0] == i and np.allclose(cached[1], bp, atol=1e-6)
                and np.allclose(cached[2], bv, atol=1e-6)):
            stand = cached[3]
        else:
            stand = self._choose_stand(i, q, bp, bv, opponents)
        g, dt = c.gravity, c.dt
        nxt_p = bp + bv * dt - np.array([0.0, 0.0, 0.5 * g * dt * dt])
        self._stand_cache = (i, nxt_p, bv - np.array([0.0, 0.0, g * dt]), stand)
        return stand, False

    def _choose_stand(self, i, q, bp, bv, opponents):
        """The standing point, behind where the ball comes down, from which the most jump
        moments send the ball over, also a few centimetres nearer or farther (the agent
        stops within about 5 cm of where it aims); ties: the nearest."""
        c = self.cfg
        s = self.side[i]
        anchor = _descent_point(bp, bv, c.gravity, 1.8)
        r = c.ball_radius
        deltas = AGENT_RADIUS + np.arange(-2, 2 + int(0.5 * r / 0.025)) * 0.025
        phis = np.radians([-40.0, -20.0, 0.0, 20.0, 40.0])
        u = s * np.stack([np.cos(phis), np.sin(phis)], axis=1)           # (P, 2) toward the target
        stands = anchor[None, None, :] - deltas[None, :, None] * u[:, None, :]   # (P, D, 2)
        P, D = stands.shape[:2]
        stands = stands.reshape(-1, 2)
        t_jump = np.concatenate([np.arange(self._jump_delays) * c.dt, [np.inf]])
        qual = self._hit_quality(bp, bv, np.repeat(stands, len(t_jump), axis=0),
                                 np.tile(t_jump, len(stands)), s, opponents)
        qual = qual.reshape(P, D, len(t_jump))
        # The jump must come after the agent stands there.
        arrive = np.linalg.norm(stands - q, axis=1).reshape(P, D) / c.agent_speed + 0.3
        late = t_jump[None, None, :] < arrive[:, :, None]
        late[:, :, -1] = False
        qual = np.where(late, _INFEASIBLE, qual)
        qual = np.concatenate([_window_min(qual[:, :, :-1]), qual[:, :, -1:]], axis=2)
        near = qual.copy()                  # also 2 grid points (5 cm) nearer and farther
        for shift in (1, 2):
            near[:, shift:] = np.minimum(near[:, shift:], qual[:, :-shift])
            near[:, :-shift] = np.minimum(near[:, :-shift], qual[:, shift:])
        count = (near > _FEASIBLE).sum(axis=2).reshape(-1).astype(float)
        inside = self._inside_half(stands, s)
        score = np.where(inside, count - 0.05 * np.linalg.norm(stands - q, axis=1), -np.inf)
        if not np.isfinite(score).any() or score.max() <= 0:
            # Nothing works from anywhere we can reach: get under the ball anyway.
            return np.clip(anchor - s * np.array([AGENT_RADIUS + 0.2 * r, 0.0]), *self._half_box(s))
        return stands[int(np.argmax(score))]

    def _half_box(self, s):
        m = AGENT_RADIUS + 0.02
        if s > 0:
            return np.array([m, m]), np.array([NET_X - NET_T / 2 - m, COURT[3] - m])
        return np.array([NET_X + NET_T / 2 + m, m]), np.array([COURT[2] - m, COURT[3] - m])

    def _inside_half(self, pts, s):
        lo, hi = self._half_box(s)
        return np.all((pts >= lo) & (pts <= hi), axis=1)

    def _hit_quality(self, bp, bv, stands, t_jump, s, opponents):
        """How well each candidate (standing on the floor, still, at ``stands`` (C, 2), jumping
        ``t_jump`` s from now, inf: no jump) returns the ball: > _FEASIBLE when it goes over the net with
        room to spare and lands in the opponents' half; higher farther from the net's line,
        the back line and the opponents. The contact is the task's model of the 2.5D physics
        (a cylinder agent, the ball reflected with restitution relative to the agent); a
        backend resolves contacts on its own steps, so this is an estimate."""
        c = self.cfg
        g, ga, r, J = c.gravity, c.agent_gravity, c.ball_radius, self.jump_speed
        R, H = AGENT_RADIUS, AGENT_HEIGHT
        C = len(stands)
        # Times at which the ball may touch an agent: its centre below the highest top + r.
        t_end = _time_to_height(bp[2], bv[2], g, r)
        # Samples on a grid fixed in episode time, so that plans made on successive steps
        # see the same contacts.
        now = self.steps * c.dt
        k0 = math.floor(now / self._tau) + 1
        ts = np.arange(k0, k0 + int(t_end / self._tau) + 2) * self._tau - now
        bz = bp[2] + bv[2] * ts - 0.5 * g * ts * ts
        near = bz < H + c.jump_height + r + 0.05
        ts, bz = ts[near], bz[near]
        if len(ts) == 0:
            return np.full(C, _INFEASIBLE)
        bxy = bp[:2] + bv[:2] * ts[:, None]                               # (S, 2)
        # Agent heights over time (C, S).
        tt = ts[None, :] - t_jump[:, None]
        flying = (tt > 0) & (tt < 2 * J / ga)
        zt = np.where(flying, J * tt - 0.5 * ga * tt * tt, 0.0)
        vzt = np.where(flying, J - ga * tt, 0.0)
        d = bxy[None, :, :] - stands[:, None, :]                           # (C, S, 2)
        rho = np.sqrt((d * d).sum(-1))
        out = np.maximum(rho - R, 0.0)
        dz = bz[None, :] - np.clip(bz[None, :], zt, zt + H)
        dist2 = out * out + dz * dz
        # A backend finds a contact on its own steps, up to a few centimetres deep, and pushes
        # the ball out along the normal there: evaluate both the exact contact and one 40 %
        # of a radius deep, and keep the worse.
        quality = np.full(C, np.inf)
        for depth_frac in (0.0, CONTACT_DEPTH):
            reach = r * (1.0 - depth_frac)
            touching = dist2 < reach * reach
            j = np.argmax(touching, axis=1)
            q = self._after_hit(touching.any(axis=1), j, ts, bxy, bz, bv, d, rho, out, dz, dist2,
                                vzt, stands, t_jump, s, opponents)
            quality = np.minimum(quality, q)
        return quality

    def _after_hit(self, hit, j, ts, bxy, bz, bv, d, rho, out, dz, dist2, vzt, stands, t_jump,
                   s, opponents):
        """The ball's flight after contact at sample j of each candidate, scored."""
        c = self.cfg
        g, ga, e, r, J = c.gravity, c.agent_gravity, c.ball_restitution, c.ball_radius, self.jump_speed
        R, H = AGENT_RADIUS, AGENT_HEIGHT
        C = len(stands)
        rows = np.arange(C)
        dist = np.sqrt(dist2[rows, j]) + 1e-12
        radial = d[rows, j] / (rho[rows, j, None] + 1e-12)
        n = np.concatenate([radial * out[rows, j, None], dz[rows, j, None]], axis=1) / dist[:, None]
        th = ts[j]
        vb = np.concatenate([np.broadcast_to(bv[:2], (C, 2)), (bv[2] - g * th)[:, None]], axis=1)
        vr = np.zeros((C, 3))
        vr[:, 2] = vzt[rows, j]
        rel = vb - vr
        vn = (rel * n).sum(1)
        rel = rel - ((1 + e) * np.minimum(vn, 0.0))[:, None] * n
        vo = rel + vr
        po = np.concatenate([bxy[j], bz[j, None]], axis=1) + (r - dist)[:, None] * n
        # Over the net with room, into the opponents' half.
        t_land = _time_to_height(po[:, 2], vo[:, 2], g, r)
        vx_att = s * vo[:, 0]
        gap = s * (NET_X - po[:, 0])
        t_net = np.where(vx_att > 0.1, gap / np.maximum(vx_att, 0.1), np.inf)
        with np.errstate(invalid="ignore"):
            z_net = po[:, 2] + vo[:, 2] * t_net - 0.5 * g * t_net * t_net
        clears = (t_net < t_land) & (z_net > NET_HEIGHT + r + 0.2)
        land = po[:, :2] + vo[:, :2] * t_land[:, None]
        land[:, 0] = _fold(land[:, 0], COURT[0] + r, COURT[2] - r, e)
        land[:, 1] = _fold(land[:, 1], COURT[1] + r, COURT[3] - r, e)
        depth = s * (land[:, 0] - NET_X)
        depth_q = np.minimum(depth - 1.0, 9.5 - depth)
        # No second touch by the same agent (its jump may catch the ball up again).
        us = np.arange(1, 13) * 0.05
        later = th[:, None] + us[None, :]
        pz = po[:, 2, None] + vo[:, 2, None] * us - 0.5 * g * us * us
        pxy = po[:, None, :2] + vo[:, None, :2] * us[None, :, None]
        tt = later - t_jump[:, None]
        fl = (tt > 0) & (tt < 2 * J / ga)
        zl = np.where(fl, J * tt - 0.5 * ga * tt * tt, 0.0)
        dd = pxy - stands[:, None, :]
        o2 = np.maximum(np.sqrt((dd * dd).sum(-1)) - R, 0.0)
        dz2 = pz - np.clip(pz, zl, zl + H)
        again = ((o2 * o2 + dz2 * dz2) < (r + 0.03) ** 2).any(axis=1)
        ok = hit & clears & (depth_q > 0) & ~again
        opp = np.linalg.norm(land[:, None, :] - opponents[None, :, :], axis=2).min(axis=1)
        with np.errstate(invalid="ignore"):
            q = (0.5 * np.minimum(z_net - NET_HEIGHT - r, 1.0) + np.minimum(depth_q, 3.0) / 3.0
                 + 0.5 * np.minimum(opp, 4.0) / 4.0)
        return np.where(ok, q, _INFEASIBLE)


_INFEASIBLE = -10.0
_FEASIBLE = 0.0
_NUDGE = 0.1                                       # m: one step's move from rest at the default dt
_NUDGE_DIRS = np.radians(np.arange(0, 360, 45))
# A backend finds a contact on its own steps, up to a few centimetres deep (pymunk: up to a
# ball radius per ball step), and pushes the ball out along the normal there. The heuristic
# also scores each hit as found this deep, in ball radii, and keeps the worse; 0.3 won
# the most balls dropped on its own side in a sweep of 0-0.4 during development.
CONTACT_DEPTH = 0.3


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _mirror(p):
    """Points turned half a turn about the court's centre: blue's side to purple's."""
    return np.array([COURT[2], COURT[3]]) - np.asarray(p, float)


def _time_to_height(z, vz, g, h):
    """When a body at height z rising at vz comes down through height h (0 if already below)."""
    disc = np.maximum(vz * vz + 2.0 * g * (z - h), 0.0)
    return np.maximum((vz + np.sqrt(disc)) / g, 0.0)


def _descent_point(bp, bv, g, h):
    """Where (x, y) the ball comes down through height h, walls folded in."""
    t = float(_time_to_height(bp[2], bv[2], g, h))
    x = bp[0] + bv[0] * t
    y = bp[1] + bv[1] * t
    return np.array([float(_fold(np.array([x]), COURT[0], COURT[2], 1.0)[0]),
                     float(_fold(np.array([y]), COURT[1], COURT[3], 1.0)[0])])


def _fold(x, lo, hi, e):
    """Positions past a wall folded back in, shortened by restitution e (one bounce)."""
    x = np.where(x > hi, hi - e * (x - hi), x)
    return np.where(x < lo, lo + e * (lo - x), x)


def _window_min(q):
    """Each value's minimum with its neighbours along the last axis: a plan that also works
    a step early or late."""
    if q.shape[-1] < 2:
        return q
    pad = np.full(q.shape[:-1] + (1,), _INFEASIBLE)
    left = np.concatenate([q[..., :1], q[..., :-1]], axis=-1)
    right = np.concatenate([q[..., 1:], pad], axis=-1)
    return np.minimum(np.minimum(left, q), right)


def _steer(target, want_head, pos, vel, head, accel, vmax, dt):
    """MultiDiscrete actions that take each agent to ``target`` and turn it roughly to
    ``want_head``: per body axis, the command (toward, none, away) for this step after which
    braking would stop the agent nearest the target."""
    cos, sin = np.cos(head), np.sin(head)
    d = target - pos
    delta = np.stack([cos * d[:, 0] + sin * d[:, 1], -sin * d[:, 0] + cos * d[:, 1]], axis=1)
    v = np.stack([cos * vel[:, 0] + sin * vel[:, 1], -sin * vel[:, 0] + cos * vel[:, 1]], axis=1)
    err = []
    for u in (0.0, 1.0, -1.0):
        dv = u * vmax - v
        t_acc = np.minimum(np.abs(dv) / accel, dt)
        v1 = v + np.sign(dv) * accel * t_acc
        travel = v * t_acc + 0.5 * np.sign(dv) * accel * t_acc ** 2 + v1 * (dt - t_acc)
        err.append(np.abs(delta - travel - v1 * np.abs(v1) / (2 * accel)))
    err = np.stack(err)                               # (3 commands, n, 2 axes)
    err[0] -= 0.02                                    # standing still wins near-ties
    choice = np.argmin(err, axis=0)                   # 0 none, 1 +axis, 2 -axis
    acts = np.zeros((len(pos), 4), int)
    acts[:, 0] = choice[:, 0]                         # forward branch: 1 forward, 2 back
    acts[:, 1] = choice[:, 1]                         # side branch: 1 left (+y body), 2 right
    # Only roughly: moves are along the body axes whatever the heading, and a turn step is
    # 0.3 rad at the default dt.
    turn = _wrap(want_head - head)
    acts[:, 2] = np.where(np.abs(turn) > 0.4, np.where(turn > 0, 1, 2), 0)
    return acts


def parallel_env(**kwargs):
    return Volleyball(**kwargs)


def env(**kwargs):
    from pettingzoo.utils.conversions import parallel_to_aec
    return parallel_to_aec(Volleyball(**kwargs))


@hookimpl
def harness_register(registry):
    registry.add_task(Volleyball)
