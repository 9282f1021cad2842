"""Why does PPO with the dense reward learn nothing on volleyball? Small, decisive experiments
(issue #16, item 3; docs/notes/2026-12-volleyball.md, "volleyball PPO-dense: why it learns nothing").

    python -m benchmarks.investigations.volleyball_diagnose obs                     # observations and actions
    python -m benchmarks.investigations.volleyball_diagnose gaps                    # touch → crossing delays
    python -m benchmarks.investigations.volleyball_diagnose baseline --serve onto   # random play: the start
    python -m benchmarks.investigations.volleyball_diagnose train --serve onto --hp small --steps 1000000
    python -m benchmarks.investigations.volleyball_diagnose train --serve onto --hp small --steps 1000000 --dist-scale 2
    python -m benchmarks.investigations.volleyball_diagnose train --serve onto --hp small --steps 1000000 \
        --gamma 0.99 --lam 0.98
    python -m benchmarks.investigations.volleyball_diagnose train --hp small --steps 1200000
    python -m benchmarks.investigations.volleyball_diagnose train --serve mix --hp small --steps 3000000 --minutes 50

``obs``: statistics of the 11 base observation values over random play (are they of order 1?),
and what each action branch does to a blue and a purple agent (does "forward" lead to the net
for both sides after the mirroring?).

``train``: Stable-Baselines3 PPO, the ``ppo`` plugin's networks (actor and critic 2 × 256 tanh,
separate), one policy for blue's two agents, over :class:`plugins.sb3.vec.SharedPolicyVecEnv`;
purple plays uniform random actions (``--opponent random``: a fixed opponent, no self-play).
The dense reward. It prints a curve per window of learner agent-steps: episodes, mean length,
blue's touches per episode, balls blue sent over the net per episode, and the dense reward per
blue agent and episode (the same count: +1 to both blue agents per crossing).

Probes, in this script only (the task is unchanged):
``--serve onto``: the ball always drops on blue's side, onto a blue agent (within 0.4 m of its
centre, the thesis's 6–8 m drop height): a smaller version of the task that PPO must solve —
stand, then jump as the ball comes down.
``--serve mix``: a curriculum by mixing: each point is served onto a blue agent with probability
``--onto-share`` (0.5), else normally; the table's last column reads the normal serves alone.
``--direction``: the task's ``ball_direction`` — ``scaled`` (the default here: experiments 1–8
ran on it, the task's observation before experiment 9) or ``unit`` (the task's default since).
``--dist-scale S`` (with ``scaled``): the ball's relative position (observations 7–9) divided by
S metres instead of the task's 20 m. ``--normalize``: observations normalised by their running
mean and variance (SB3's VecNormalize), as ML-Agents' ``normalize: true`` does.
``play MODEL``: blue plays a model saved by ``train --save``, greedy or sampled, against random.
``--hp``: ``table43`` (buffer 20480, batch 2048, lr 2e-4, 3 epochs, clip 0.15) or ``small``
(buffer 4096, batch 512, lr 3e-4, 6 epochs, clip 0.2); both entropy 0.005; ``--gamma`` (0.96,
Table 4.3) and ``--lam`` (GAE λ, 0.95) set the credit horizon.
``--minutes`` stops training early (the table says at which step).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the checkout, for a run by path

from harness.run.spec import make_task  # noqa: E402
from tasks import volleyball as vb  # noqa: E402

BLUE = ("blue_0", "blue_1")
PURPLE = ("purple_0", "purple_1")
HP = {
    "table43": dict(n_buffer=20480, batch_size=2048, learning_rate=2e-4, n_epochs=3, clip_range=0.15),
    "small": dict(n_buffer=4096, batch_size=512, learning_rate=3e-4, n_epochs=6, clip_range=0.2),
}


class ProbeVolleyball(vb.Volleyball):
    """The volleyball task with the probes' serve and observation scale (this script only)."""

    serve_mode = "normal"
    onto_share = 0.5
    """With ``serve_mode="mix"``: the share of points served onto a blue agent."""
    dist_scale = vb.DIST_SCALE

    def _build_world(self):
        self.served_onto = self.serve_mode == "onto" or (
            self.serve_mode == "mix" and self._rng.uniform() < self.onto_share)
        if not self.served_onto:
            return super()._build_world()
        c, rng = self.cfg, self._rng
        w = self.backend_cls(vb.COURT, c.dt, self.backend_config)
        x0, y0, x1, y1 = vb.COURT
        t, hb = vb.WALL_T, c.border_height
        w.add_wall((x0 - t / 2, y0 - t), (x0 - t / 2, y1 + t), t, height=hb)
        w.add_wall((x1 + t / 2, y0 - t), (x1 + t / 2, y1 + t), t, height=hb)
        w.add_wall((x0 - t, y0 - t / 2), (x1 + t, y0 - t / 2), t, height=hb)
        w.add_wall((x0 - t, y1 + t / 2), (x1 + t, y1 + t / 2), t, height=hb)
        self.net_id = w.add_wall((vb.NET_X, y0 - t), (vb.NET_X, y1 + t), vb.NET_T, height=vb.NET_HEIGHT)
        homes = np.concatenate([vb.HOMES, vb._mirror(vb.HOMES)])
        pos = homes + rng.uniform(-0.5, 0.5, (4, 2))
        heads = np.where(self.side > 0, 0.0, math.pi) + rng.uniform(-math.pi / 6, math.pi / 6, 4)
        w.add_robots(self.robot_spec, pos, heads)
        w.set_gravity(c.gravity, robots=c.agent_gravity)
        k = int(rng.integers(2))                      # onto blue_0 or blue_1
        r, a = 0.4 * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p = pos[k] + r * np.array([math.cos(a), math.sin(a)])
        w.add_ball(c.ball_radius, c.ball_mass, c.ball_restitution,
                   (p[0], p[1], rng.uniform(*c.drop_height)), (0.0, 0.0, 0.0))
        self.serve_side = 0
        return w

    def _observe(self):
        obs = super()._observe()
        if self.dist_scale != vb.DIST_SCALE and self.cfg.ball_direction == "scaled":
            w = self.world
            pos, head, _ = w.robot_states()
            z = w.robot_heights()
            bp, _ = w.ball_state()
            cos, sin = np.cos(head), np.sin(head)
            rel = bp[:2] - pos
            s = self.dist_scale
            for i, a in enumerate(self.possible_agents):
                if a in obs:
                    o = obs[a]
                    o[7] = (cos[i] * rel[i, 0] + sin[i] * rel[i, 1]) / s
                    o[8] = (-sin[i] * rel[i, 0] + cos[i] * rel[i, 1]) / s
                    o[9] = (bp[2] - z[i] - vb.AGENT_HEIGHT / 2) / s
                    np.clip(o, -1.0, 1.0, out=o)
        return obs

    def episode_summary(self):
        s = super().episode_summary()
        s["hits_blue"] = float(self.hits[:2].sum())
        s["over_blue"] = float(self.attacks[:2].sum())
        s["return_blue"] = float(self.returns[:2].mean())
        s["served_onto"] = float(self.served_onto)
        return s


def make_env_fn(serve: str, dist_scale: float, backend: str = "pymunk", onto_share: float = 0.5,
                direction: str = "scaled"):
    def make(seed: int):
        env = make_task(ProbeVolleyball, backend=backend,
                        config={"reward": "dense", "ball_direction": direction})
        env.serve_mode, env.dist_scale, env.onto_share = serve, dist_scale, onto_share
        return env
    return make


# ---- obs: observation statistics and action semantics -------------------------------------
NAMES = ["heading/pi", "v_fwd/1.5", "v_left/1.5", "v_up/jump", "ball_v_fwd/8", "ball_v_left/8",
         "ball_v_up/8", "ball_fwd/20", "ball_left/20", "ball_up/20", "touched"]


def cmd_obs(args) -> int:
    env = make_env_fn("normal", vb.DIST_SCALE)(0)
    rng = np.random.default_rng(args.seed)
    rows, near = [], []
    for ep in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + ep)
        while env.agents:
            for a in env.agents:
                rows.append(obs[a])
                d = math.hypot(obs[a][7], obs[a][8]) * vb.DIST_SCALE
                if d < 1.0:   # ball within 1 m horizontally: where a touch can happen
                    near.append(obs[a])
            obs, *_ = env.step({a: rng.integers([3, 3, 3, 2]) for a in env.agents})
    x, xn = np.array(rows), np.array(near)
    print(f"{args.episodes} random points, {len(x)} agent-observations; "
          f"{len(xn)} with the ball within 1 m horizontally")
    print("| value | mean | std | min | max | |x|≥0.99 | std, ball within 1 m |")
    print("|---|---|---|---|---|---|---|")
    for j, n in enumerate(NAMES):
        c = x[:, j]
        print(f"| [{j}] {n} | {c.mean():+.3f} | {c.std():.3f} | {c.min():+.3f} | {c.max():+.3f} | "
              f"{np.mean(np.abs(c) >= 0.99):.3f} | {xn[:, j].std() if len(xn) else float('nan'):.3f} |")
    # Action semantics: one branch at a time, 10 steps, displacement in the court's frame.
    print("\nAction semantics: 10 steps of one action from the start pose (ball far above);"
          " displacement (court x, y), change of heading, last obs[1:4]")
    print("| agent | action | dx | dy | dheading | obs v_fwd | obs v_left | obs v_up (max) |")
    print("|---|---|---|---|---|---|---|---|")
    tests = {"forward": [1, 0, 0, 0], "back": [2, 0, 0, 0], "left": [0, 1, 0, 0], "right": [0, 2, 0, 0],
             "rotate left": [0, 0, 1, 0], "jump": [0, 0, 0, 1]}
    for agent in ("blue_0", "purple_0"):
        i = env.possible_agents.index(agent)
        for name, act in tests.items():
            obs, _ = env.reset(seed=1)
            p0, h0 = env.world.robot_positions()[i].copy(), env.world.robot_states()[1][i]
            vup = 0.0
            for _ in range(10):
                acts = {a: np.zeros(4, int) for a in env.agents}
                acts[agent] = np.array(act)
                obs, *_ = env.step(acts)
                vup = max(vup, float(obs[agent][3]))
            p1, h1 = env.world.robot_positions()[i], env.world.robot_states()[1][i]
            print(f"| {agent} (heading {math.degrees(h0):.0f}°) | {name} | {p1[0] - p0[0]:+.2f} | "
                  f"{p1[1] - p0[1]:+.2f} | {math.degrees(vb._wrap(h1 - h0)):+.0f}° | {obs[agent][1]:+.2f} | "
                  f"{obs[agent][2]:+.2f} | {vup:+.2f} |")
    return 0


def cmd_gaps(args) -> int:
    """Random play (all four agents): steps from each touch that sent the ball over the net to
    the crossing, the delay the dense reward's credit must bridge."""
    env = make_env_fn("normal", vb.DIST_SCALE)(0)
    rng = np.random.default_rng(args.seed)
    gaps = []
    for ep in range(args.episodes):
        env.reset(seed=args.seed + ep)
        before = env.attacks.copy()
        touch_step = {}
        while env.agents:
            env.step({a: rng.integers([3, 3, 3, 2]) for a in env.agents})
            for e in env.events:
                if e["kind"] == "hit":
                    touch_step[e["agent"]] = e["step"]
            for i in np.flatnonzero(env.attacks - before):
                gaps.append(env.steps - touch_step[env.possible_agents[i]])
            before = env.attacks.copy()
    g = np.array(gaps)
    print(f"{len(g)} crossings in {args.episodes} random points (seed {args.seed}); steps from the "
          f"touch to the crossing: mean {g.mean():.1f}, median {np.median(g):.0f}, {g.min()}–{g.max()}; "
          f"mean 0.96^gap {(0.96 ** g).mean():.2f}, mean (0.96·0.95)^gap {((0.96 * 0.95) ** g).mean():.3f}")
    return 0


def cmd_baseline(args) -> int:
    """Uniform random actions on both sides: the curve's starting point for a serve."""
    env = make_env_fn(args.serve, args.dist_scale)(0)
    rng = np.random.default_rng(args.seed)
    out = []
    for ep in range(args.episodes):
        env.reset(seed=args.seed + ep)
        while env.agents:
            env.step({a: rng.integers([3, 3, 3, 2]) for a in env.agents})
        out.append(env.episode_summary())
    m = lambda k: np.mean([s[k] for s in out])  # noqa: E731
    print(f"serve={args.serve}, random vs random, {args.episodes} points, seed {args.seed}")
    print("| episodes | mean length | blue touches / ep | blue over the net / ep "
          "| dense reward / blue agent / ep | blue won |")
    print("|---|---|---|---|---|---|")
    print(f"| {len(out)} | {m('length'):.1f} | {m('hits_blue'):.3f} | {m('over_blue'):.3f} | "
          f"{m('return_blue'):.3f} | {100 * m('success'):.0f} % |")
    return 0


# ---- play: a saved policy for blue against random purple -------------------------------------
def cmd_play(args) -> int:
    """Blue plays a model saved by ``train --save`` (greedy or sampled actions), purple random."""
    import pickle

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    model = PPO.load(args.model, device="cpu")
    norm = None
    if Path(args.model + ".vecnormalize.pkl").exists():
        with open(args.model + ".vecnormalize.pkl", "rb") as f:
            norm = pickle.load(f)
    env = make_env_fn("normal", vb.DIST_SCALE, direction=args.direction)(0)
    rng = np.random.default_rng(args.seed + 777)
    out = []
    for ep in range(args.points):
        obs, _ = env.reset(seed=args.seed + ep)
        while env.agents:
            batch = np.stack([obs[a] for a in BLUE])
            if norm is not None:
                batch = norm.normalize_obs(batch)
            blue, _ = model.predict(batch, deterministic=args.actions == "greedy")
            acts = {a: rng.integers([3, 3, 3, 2]) for a in PURPLE if a in env.agents}
            acts.update({a: blue[i] for i, a in enumerate(BLUE) if a in env.agents})
            obs, *_ = env.step(acts)
        out.append(env.episode_summary())
    m = lambda k: np.mean([s[k] for s in out])  # noqa: E731
    print(f"| {Path(args.model).name} | {args.actions} | {len(out)} | {m('length'):.1f} | "
          f"{m('hits_blue'):.3f} | {m('over_blue'):.3f} | {100 * m('success'):.1f} % |")
    return 0


# ---- train: PPO against a fixed random opponent ---------------------------------------------
def cmd_train(args) -> int:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed

    from plugins.sb3.distributions import use_fast_distribution
    from plugins.sb3.vec import SharedPolicyVecEnv

    torch.set_num_threads(1)
    set_random_seed(args.seed)
    rng = np.random.default_rng(args.seed + 12345)

    def random_purple(envs, observations):
        return [{a: rng.integers([3, 3, 3, 2]) for a in env.agents if a in PURPLE} for env in envs]

    venv = SharedPolicyVecEnv(make_env_fn(args.serve, args.dist_scale, onto_share=args.onto_share,
                                          direction=args.direction),
                              n_envs=args.n_envs, seed=args.seed,
                              agents=list(BLUE), other_actions=random_purple)
    if args.normalize:   # ML-Agents' `normalize: true`: running mean and variance of each input
        from stable_baselines3.common.vec_env import VecNormalize
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=5.0)
    hp = dict(HP[args.hp])
    n_steps = max(1, hp.pop("n_buffer") // venv.num_envs)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, gamma=args.gamma, gae_lambda=args.lam, ent_coef=0.005,
                policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=torch.nn.Tanh),
                device="cpu", verbose=0, seed=None, **hp)
    use_fast_distribution(model.policy)
    episodes: list[tuple[int, dict]] = []
    t0 = time.time()

    class Collect(BaseCallback):
        _shown = 0

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                s = info.get("episode_summary")
                if s is not None:
                    episodes.append((self.num_timesteps, s))
            if args.progress and self.num_timesteps // args.progress > self._shown:
                self._shown = self.num_timesteps // args.progress
                last = [s for step, s in episodes if step > self.num_timesteps - args.progress]
                if last:
                    print(f"[{self.num_timesteps:,} steps, {time.time() - t0:.0f} s] last {len(last)} episodes: "
                          f"length {np.mean([s['length'] for s in last]):.1f}, touches "
                          f"{np.mean([s['hits_blue'] for s in last]):.3f}, over "
                          f"{np.mean([s['over_blue'] for s in last]):.3f}, won "
                          f"{100 * np.mean([s['success'] for s in last]):.0f} %", file=sys.stderr, flush=True)
            return time.time() - t0 < args.minutes * 60

    model.learn(total_timesteps=args.steps, callback=Collect(), progress_bar=False)
    wall = time.time() - t0
    done = model.num_timesteps
    print(f"serve={args.serve} opponent=random hp={args.hp} {HP[args.hp]} gamma={args.gamma} "
          f"lambda={args.lam} "
          f"dist_scale={args.dist_scale} direction={args.direction} normalize={args.normalize} "
          f"seed={args.seed}: {done:,} learner agent-steps "
          f"({done // (n_steps * venv.num_envs)} updates) in {wall:.0f} s")
    if not episodes:
        print("no finished episode")
        return 1
    edges = np.linspace(0, done, args.windows + 1)
    print("| learner agent-steps | episodes | mean length | blue touches / ep | blue over the net / ep "
          "| dense reward / blue agent / ep | blue won | normal serves: episodes, over / ep, won |")
    print("|---|---|---|---|---|---|---|---|")
    for lo, hi in zip(edges[:-1], edges[1:]):
        win = [s for step, s in episodes if lo < step <= hi]
        if not win:
            continue
        m = lambda k: np.mean([s[k] for s in win])  # noqa: E731
        normal = [s for s in win if not s["served_onto"]]
        tail = (f"{len(normal)}, {np.mean([s['over_blue'] for s in normal]):.3f}, "
                f"{100 * np.mean([s['success'] for s in normal]):.0f} %" if normal else "–")
        print(f"| {int(lo):,}–{int(hi):,} | {len(win)} | {m('length'):.1f} | {m('hits_blue'):.3f} | "
              f"{m('over_blue'):.3f} | {m('return_blue'):.3f} | {100 * m('success'):.0f} % | {tail} |")
    if args.save:
        model.save(args.save)
        if args.normalize:
            venv.save(args.save + ".vecnormalize.pkl")   # the running statistics, for `play`
        print(f"saved the policy to {args.save}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("obs", help="observation statistics over random play; action semantics")
    o.add_argument("--episodes", type=int, default=300)
    o.add_argument("--seed", type=int, default=0)
    g = sub.add_parser("gaps", help="random play: steps from a touch to its crossing of the net")
    g.add_argument("--episodes", type=int, default=1500)
    g.add_argument("--seed", type=int, default=0)
    b = sub.add_parser("baseline", help="random actions on both sides (a curve's starting point)")
    b.add_argument("--serve", choices=("normal", "onto"), default="normal")
    b.add_argument("--dist-scale", type=float, default=vb.DIST_SCALE)
    b.add_argument("--episodes", type=int, default=1000)
    b.add_argument("--seed", type=int, default=0)
    pl = sub.add_parser("play", help="a saved policy for blue against random purple")
    pl.add_argument("model", help="a .zip saved by train --save")
    pl.add_argument("--actions", choices=("greedy", "sampled"), default="greedy")
    pl.add_argument("--direction", choices=("scaled", "unit"), default="scaled",
                    help="as the model was trained with")
    pl.add_argument("--points", type=int, default=400)
    pl.add_argument("--seed", type=int, default=50_000)
    t = sub.add_parser("train", help="PPO (dense reward) for blue against random purple")
    t.add_argument("--opponent", choices=("random",), default="random")
    t.add_argument("--serve", choices=("normal", "onto", "mix"), default="normal")
    t.add_argument("--onto-share", type=float, default=0.5,
                   help="with --serve mix: the share of points served onto a blue agent")
    t.add_argument("--save", default="", help="save the trained SB3 model here (a .zip)")
    t.add_argument("--hp", choices=tuple(HP), default="table43")
    t.add_argument("--gamma", type=float, default=0.96)
    t.add_argument("--lam", type=float, default=0.95, help="GAE lambda")
    t.add_argument("--dist-scale", type=float, default=vb.DIST_SCALE)
    t.add_argument("--direction", choices=("scaled", "unit"), default="scaled",
                   help="observations 7-9: the vector to the ball / the distance scale, or its unit vector")
    t.add_argument("--normalize", action="store_true",
                   help="normalise observations by running mean and variance (ML-Agents' normalize: true)")
    t.add_argument("--steps", type=int, default=400_000, help="learner agent-steps")
    t.add_argument("--n-envs", type=int, default=8, help="env copies (2 learner agents each)")
    t.add_argument("--minutes", type=float, default=7.0, help="stop training after this wall time")
    t.add_argument("--windows", type=int, default=8)
    t.add_argument("--progress", type=int, default=0,
                   help="print the last N steps' episodes every N learner agent-steps (stderr)")
    t.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    return {"obs": cmd_obs, "gaps": cmd_gaps, "baseline": cmd_baseline, "train": cmd_train,
            "play": cmd_play}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
