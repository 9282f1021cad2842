"""Probes of volleyball's hitting physics and serve, on the task's own world (its g, dt, sizes).

    python -m benchmarks.investigations.volleyball_probe --backend pymunk
    python -m benchmarks.investigations.volleyball_probe --backend pymunk --set task.agent_gravity=2.45   # the old jump

What each line measures (agents as the thesis's: 1 m high, 20 kg, 1.5 m/s, 2 m jump; ball 0.27 kg,
restitution 0.8):

- run: an agent at full speed (1.5 m/s) runs into a ball hanging at its mid-height: the ball's
  speed after (a rigid 20 kg body hitting a 0.27 kg one gives it (1 + e) · 1.5 = 2.7 m/s) and how
  far it flies before it lands.
- jump: an agent jumps into a ball hanging 0.6 m above its top (ball at rest), centred and at the
  rim on the net's side: the ball's velocity after, its peak, where it lands (net at 5 m ahead).
- drop: the ball dropped from 7 m onto a standing agent's top: rebound / impact speed (e = 0.8).
- touches: balls dropped (6-8 m) at uniformly random points within reach of blue_0 standing 5.5 m
  from the net (its home), blue_0 standing still, jumping once at a random step, or pressing
  jump as uniform random actions do (half the steps); the fraction of the touches that send
  the ball over the net (the dense reward's event).
- serve: over many resets, the ball's drop point against the nearer defender of its side: the
  fraction a defender can reach in time at 1.5 m/s, and the fraction that falls onto one standing.
- jump air time against the ball's fall time from the drop height.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from harness import plugins  # noqa: E402
from tasks.volleyball import AGENT_HEIGHT, AGENT_RADIUS, NET_X, Volleyball  # noqa: E402

FAR = np.array([[1.0, 1.0], [1.0, 9.0], [19.0, 1.0], [19.0, 9.0]])   # agents out of the way
FACING = np.array([0.0, 0.0, math.pi, math.pi])


def _env(backend, sets):
    _, registry = plugins.build(entry_points=False)
    cfg = {"reward": "dense"}
    for kv in sets:
        key, value = kv.split("=", 1)
        cfg[key.removeprefix("task.")] = float(value) if key != "task.reward" else value
    return Volleyball(backend=registry.backends[backend], config=cfg)


def _stage(env, blue0, ball, velocity=(0.0, 0.0, 0.0), seed=0):
    env.reset(seed=seed)
    robots = FAR.copy()
    robots[0] = blue0
    env.world.set_robot_poses(robots, FACING)
    env.world.set_ball_state(ball, velocity)


def _fly(env, forward=0.0, jump_at=None, limit=300):
    """Step the world (blue_0 runs ``forward`` m/s, jumps at step ``jump_at``); the ball's
    position and velocity at its first touch, its peak after, and where it lands."""
    w = env.world
    touch = None
    peak = -np.inf
    for k in range(limit):
        w.set_robot_commands(np.array([forward, 0, 0, 0]), np.zeros(4), np.zeros(4))
        if k == jump_at:
            w.robot_jump(np.array([True, False, False, False]), env.jump_speed)
        w.step()
        p, v = w.ball_state()
        if touch is None and w.ball_robot_contacts()[0]:
            touch = (p.copy(), v.copy())
            forward = 0.0        # the hit is done: stop, so it does not chase the ball
        if touch is not None:
            peak = max(peak, p[2])
        if w.ball_floor_contact():
            return touch, peak, p
    return touch, peak, w.ball_state()[0]


def probe_hits(env):
    r = env.cfg.ball_radius
    x0 = NET_X - 5.0
    print("run into a hanging ball at 1.5 m/s (its centre 0.9 m up):")
    _stage(env, (x0 - 1.0, 5.0), (x0, 5.0, 0.9))
    (p, v), _, land = _fly(env, forward=env.cfg.agent_speed)
    print(f"  ball after: ({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}) m/s, horizontal {math.hypot(v[0], v[1]):.2f} m/s; "
          f"lands {land[0] - p[0]:.2f} m on")
    for name, dx in (("centred", 0.0), ("at the rim, net side", AGENT_RADIUS + 0.1)):
        print(f"jump ({env.jump_speed:.2f} m/s take-off) into a ball at rest 0.6 m above the top, {name}:")
        _stage(env, (x0, 5.0), (x0 + dx, 5.0, AGENT_HEIGHT + r + 0.6))
        touch, peak, land = _fly(env, jump_at=0)
        if touch is None:
            print("  no touch")
            continue
        p, v = touch
        crossed = "over the net" if land[0] > NET_X else "short of the net"
        print(f"  ball after: ({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}) m/s; peak {peak:.2f} m; lands "
              f"{land[0] - x0:.2f} m ahead ({crossed})")
    _stage(env, (x0, 5.0), (x0, 5.0, 7.0))
    (p, v), _, _ = _fly(env)
    impact = math.sqrt(2 * env.cfg.gravity * (7.0 - p[2]))
    print(f"drop from 7 m onto a standing agent's top: rebound {v[2]:.2f} / impact {impact:.2f} m/s = "
          f"{v[2] / impact:.2f}")


def probe_touches(env, n, seed):
    rng = np.random.default_rng(seed)
    home = (NET_X - 5.5, 5.0)
    reach = AGENT_RADIUS + env.cfg.ball_radius
    air_steps = int(2 * env.jump_speed / env.cfg.agent_gravity / env.cfg.dt) + 1
    for mode in ("standing", "jumping once, at a random step", "jumping as random actions do"):
        touched = over = 0
        for k in range(n):
            rho, phi = reach * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
            _stage(env, home, (home[0] + rho * math.cos(phi), home[1] + rho * math.sin(phi),
                               rng.uniform(*env.cfg.drop_height)), seed=k)
            jump_at = int(rng.integers(0, 22))
            while env.agents:
                act = np.zeros(4, int)
                if mode.startswith("jumping once"):
                    act[3] = env.steps == jump_at
                elif mode.startswith("jumping as"):
                    act[3] = rng.integers(2)     # the jump branch of a uniform random action
                env.step({a: act if a == "blue_0" else np.zeros(4, int) for a in env.agents})
            s = env.episode_summary()
            touched += s["hits"] > 0
            over += s["attacks_blue_0"] > 0
        print(f"touches, agent {NET_X - home[0]:.1f} m from the net {mode}, {n} drops within reach: "
              f"{touched} touched, {over} sent over the net ({over / max(touched, 1):.1%} of touches)")
    print(f"a full jump lasts {air_steps} steps ({2 * env.jump_speed / env.cfg.agent_gravity:.2f} s); "
          f"the ball falls from {env.cfg.drop_height[0]:.0f}-{env.cfg.drop_height[1]:.0f} m in "
          f"{math.sqrt(2 * (env.cfg.drop_height[0] - AGENT_HEIGHT) / env.cfg.gravity):.2f}-"
          f"{math.sqrt(2 * (env.cfg.drop_height[1] - AGENT_HEIGHT) / env.cfg.gravity):.2f} s to an agent's top")


def probe_serve(env, n):
    reachable = onto = 0
    for k in range(n):
        env.reset(seed=k)
        p, _ = env.world.ball_state()
        pos = env.world.robot_positions()
        side = env.serve_side
        d = np.linalg.norm(pos[2 * side:2 * side + 2] - p[:2], axis=1).min()
        t = math.sqrt(2 * (p[2] - AGENT_HEIGHT) / env.cfg.gravity)
        reach = AGENT_RADIUS + env.cfg.ball_radius
        reachable += d - reach <= env.cfg.agent_speed * (t - 0.3)
        onto += d < reach
    print(f"serve, {n} resets: a defender can get under the ball in time in {reachable / n:.0%}, "
          f"it falls onto a standing defender in {onto / n:.0%}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--backend", default="pymunk")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="task.KEY=VALUE")
    ap.add_argument("--drops", type=int, default=300, help="random drops per touch probe")
    ap.add_argument("--serves", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    env = _env(args.backend, args.sets)
    c = env.cfg
    print(f"volleyball on {args.backend}: g {c.gravity} (ball), {c.agent_gravity} (agents) m/s², "
          f"dt {c.dt} s, jump {c.jump_height} m at {env.jump_speed:.2f} m/s")
    probe_hits(env)
    probe_touches(env, args.drops, args.seed)
    probe_serve(env, args.serves)
    return 0


if __name__ == "__main__":
    sys.exit(main())
