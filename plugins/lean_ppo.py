"""A lean PPO in one file (CleanRL's style, plain torch): ``ppo``'s ``--set ppo.impl=lean``.

Stable-Baselines3 stays the reference (``ppo.impl=sb3``, the default). At the thesis's
Table 5.2 settings (a 2,048-step buffer cut into mini-batches of 128, three epochs) SB3
spends most of an update in per-mini-batch bookkeeping rather than in the networks;
this file does the same algorithm with that bookkeeping cut to tensors:

- the same model: separate actor and critic MLPs (``ppo.num_layers`` × ``ppo.hidden_units``,
  ``ppo.activation``), orthogonal initialisation with SB3's gains (√2 hidden, 0.01 for
  the action logits, 1 for the value), one Adam (eps 1e-5) over both (torch's fused
  kernel where it has one);
- the same data: ``buffer_size // num_envs`` steps of every sub-env of a
  :class:`plugins.sb3.vec.SharedPolicyVecEnv` per update, truncated episodes
  bootstrapped with γ·V(last observation) as SB3 does, GAE(λ);
- the same update: ``n_epochs`` passes over a fresh permutation in mini-batches of
  ``batch_size``, advantages normalised per mini-batch, clipped surrogate, unclipped
  value loss (coefficient 0.5), entropy bonus ``ent_coef``, gradients clipped to norm
  0.5, constant learning rate.

What it does not do (it refuses the run, saying so, before training): competitive tasks
(self-play lives in the SB3 path), camera (Dict) observations, attention, and action
spaces other than Discrete. Its random numbers come from its own generators seeded by
the run's seed, so a run is reproducible, but it is not SB3's run bit for bit (different
draws); ``benchmarks/checks/lean_ppo_curve.py`` compares the two learning curves over seeds.

Checkpoints and stops fall on update boundaries, as SB3's (``plugins/sb3/base.py``): at the
start of each rollout the loop takes its continuation (the generators, the episode counters
and, where the copies pickle exactly, the copies mid-episode with the last observations); a
stop mid-rollout saves that, the weights being unchanged since. ``lean_ppo.pt`` carries the
sha256 of its contents, checked when it is loaded.
"""

from __future__ import annotations

import hashlib
import io
import os
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from harness.api import RunContext, Task
from plugins.nets import ACTIVATIONS
from plugins.sb3 import continuation as cont
from plugins.sb3.vec import SharedPolicyVecEnv

LEAN_FILE = "lean_ppo.pt"
VF_COEF = 0.5
MAX_GRAD_NORM = 0.5
ACT_SEED_OFFSET = 0xAC7
"""The acting generator is seeded with the run's seed plus this (training's with the seed)."""
ADAM_EPS = 1e-5


def refusal(task_cls: type[Task], task_config=None, config=None) -> str | None:
    """None when ``ppo.impl=lean`` can train on the task, else a sentence saying why not."""
    if task_cls.competitive:
        return (f"ppo.impl=lean has no self-play, and task {task_cls.name!r} is competitive; "
                "use ppo.impl=sb3 (the default)")
    if task_cls.action_kind != "discrete":
        return (f"ppo.impl=lean handles Discrete actions, and task {task_cls.name!r} has "
                f"{task_cls.action_kind} actions; use ppo.impl=sb3 (the default)")
    if config is not None and config.attention:
        return "ppo.impl=lean has no attention layer; drop ppo.attention or use ppo.impl=sb3"
    return None


def _mlp(n_in: int, n_out: int, hidden: int, layers: int, activation, out_gain: float) -> nn.Sequential:
    mods, width = [], n_in
    for _ in range(layers):
        linear = nn.Linear(width, hidden)
        nn.init.orthogonal_(linear.weight, gain=np.sqrt(2))
        nn.init.zeros_(linear.bias)
        mods += [linear, activation()]
        width = hidden
    head = nn.Linear(width, n_out)
    nn.init.orthogonal_(head.weight, gain=out_gain)
    nn.init.zeros_(head.bias)
    return nn.Sequential(*mods, head)


class LeanPPO:
    """Actor, critic, optimiser and the training loop; ``PPOAlgorithm`` delegates to it."""

    def __init__(self, config, make_env, seed: int):
        self.config, self.make_env, self.seed = config, make_env, seed
        self.steps_done = 0
        self.episode_counts: list[int] | None = None
        self.device = torch.device("cuda" if config.device == "auto" and torch.cuda.is_available()
                                   else ("cpu" if config.device == "auto" else config.device))
        task = make_env(seed)
        obs_space = task.observation_space(task.possible_agents[0])
        act_space = task.action_space(task.possible_agents[0])
        task.close()
        if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Discrete):
            raise ValueError(f"ppo.impl=lean needs Box observations and Discrete actions, not "
                             f"{obs_space} and {act_space}; use ppo.impl=sb3")
        torch.manual_seed(seed)  # the initial weights
        n_obs, act = int(np.prod(obs_space.shape)), ACTIVATIONS[config.activation]
        self.actor = _mlp(n_obs, int(act_space.n), config.hidden_units, config.num_layers, act, 0.01).to(self.device)
        self.critic = _mlp(n_obs, 1, config.hidden_units, config.num_layers, act, 1.0).to(self.device)
        params = [*self.actor.parameters(), *self.critic.parameters()]
        try:  # torch's fused Adam: one kernel for all parameters, ~3x faster a step on CPU
            self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, eps=ADAM_EPS, fused=True)
        except (RuntimeError, TypeError):  # pragma: no cover - a torch or device without it
            self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, eps=ADAM_EPS)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.act_generator = torch.Generator(device=self.device).manual_seed(seed + ACT_SEED_OFFSET)
        """Draws sampled actions (``deterministic=false``), apart from training's generator."""
        self.venv: SharedPolicyVecEnv | None = None
        self._boundary: dict | None = None
        """The last update boundary's continuation: what :meth:`save` writes with the weights."""
        self._pending: dict | None = None
        """The continuation the next learn() goes on from (loaded, or where the last ended)."""

    # -- training --------------------------------------------------------------------

    def learn(self, ctx: RunContext) -> None:
        c, dev = self.config, self.device
        venv = SharedPolicyVecEnv(self.make_env, n_envs=ctx.n_envs, seed=self.seed)
        if self.venv is not None:
            self.venv.close()
        self.venv = venv
        n_envs = venv.num_envs
        n_steps = max(1, c.buffer_size // n_envs)
        shape = (n_steps, n_envs)
        obs_buf = torch.zeros((*shape, *venv.observation_space.shape), device=dev)
        act_buf = torch.zeros(shape, dtype=torch.long, device=dev)
        logp_buf, rew_buf, val_buf = (torch.zeros(shape, device=dev) for _ in range(3))
        start_buf = torch.zeros(shape, device=dev)   # 1 where a step starts an episode
        obs, starts = self._go_on(venv, ctx)
        stop_after_update = False
        while True:
            # -- an update boundary: the continuation, a checkpoint when one is due ------
            self._at_boundary(obs, starts)
            if ctx.checkpoint_due(self.steps_done):
                self.save(ctx.checkpoint_dir)
            if self.steps_done >= ctx.total_steps or stop_after_update or ctx.should_stop():
                break
            # -- rollout: n_steps of every sub-env ------------------------------------
            dropped = False
            for t in range(n_steps):
                with torch.inference_mode():
                    logits = self.actor(obs)
                    value = self.critic(obs)[:, 0]
                    log_p = torch.log_softmax(logits, -1)
                    action = torch.multinomial(log_p.exp(), 1, generator=self.generator)[:, 0]
                obs_buf[t], act_buf[t], val_buf[t], start_buf[t] = obs, action, value, starts
                logp_buf[t] = log_p.gather(1, action[:, None])[:, 0]
                next_obs, rewards, dones, infos = venv.step(action.cpu().numpy())
                rewards = torch.as_tensor(rewards, device=dev)
                truncated = [i for i in np.flatnonzero(dones) if infos[i].get("TimeLimit.truncated")]
                if truncated:  # bootstrap a time limit with the value of the last observation
                    last = torch.as_tensor(np.stack([infos[i]["terminal_observation"] for i in truncated]),
                                           device=dev)
                    with torch.no_grad():
                        rewards[truncated] += c.gamma * self.critic(last)[:, 0]
                rew_buf[t] = rewards
                obs = torch.as_tensor(next_obs, device=dev)
                starts = torch.as_tensor(dones, dtype=torch.float32, device=dev)
                self.steps_done += n_envs
                for info in infos:
                    summary = info.get("episode_summary")
                    if summary is not None:
                        ctx.report(self.steps_done, summary)
                ctx.progress(self.steps_done)
                if ctx.should_stop():
                    if t == n_steps - 1:  # the rollout is whole: its update first
                        stop_after_update = True
                    else:  # dropped: the run is where its last update left it
                        dropped = True
                        break
            if dropped:
                break
            ctx.report(self.steps_done, {"reward_per_agent_step": float(rew_buf.mean())})
            # -- GAE(λ), as SB3's RolloutBuffer.compute_returns_and_advantage ----------
            with torch.inference_mode():
                next_value = self.critic(obs)[:, 0]
            advantages = torch.zeros(shape, device=dev)
            last_gae = torch.zeros(n_envs, device=dev)
            for t in reversed(range(n_steps)):
                if t == n_steps - 1:
                    not_done, next_v = 1.0 - starts, next_value
                else:
                    not_done, next_v = 1.0 - start_buf[t + 1], val_buf[t + 1]
                delta = rew_buf[t] + c.gamma * next_v * not_done - val_buf[t]
                last_gae = delta + c.gamma * c.gae_lambda * not_done * last_gae
                advantages[t] = last_gae
            returns = advantages + val_buf
            self._update(obs_buf.reshape(-1, obs_buf.shape[-1]).clone(), act_buf.reshape(-1).clone(),
                         logp_buf.reshape(-1).clone(), advantages.reshape(-1), returns.reshape(-1))
        self.steps_done = self._boundary["steps_done"]
        self.episode_counts = list(self._boundary["episode_counts"])
        self._pending = self._boundary
        if self.steps_done < ctx.total_steps:
            ctx.log(f"ppo (lean): stopped at {self.steps_done} agent-steps (its last update); "
                    "saving a checkpoint")
            self.save(ctx.checkpoint_dir)

    def _go_on(self, venv: SharedPolicyVecEnv, ctx: RunContext) -> tuple[torch.Tensor, torch.Tensor]:
        """The first observations and episode starts: where the pending continuation left
        the copies (mid-episode where they were pickled), else new episodes."""
        going_on, dev = self._pending, self.device
        if going_on is not None:
            self.steps_done = int(going_on["steps_done"])
            self.generator.set_state(torch.frombuffer(bytearray(cont.decode(going_on["generator"])),
                                                      dtype=torch.uint8))
            cont.set_generator_state(self.rng, going_on["rng"])
            counts = going_on.get("episode_counts")
            if counts is not None and len(counts) == venv.n_copies:  # no episode seed twice
                venv.episode_counts = list(counts)
            blob = going_on.get("copies")
            if blob is not None and venv.copies_pickle():
                saved = cont.loads(blob)
                if len(saved["venv"]["envs"]) == venv.n_copies:
                    venv.restore_copies(saved["venv"])
                    return (torch.as_tensor(saved["obs"], device=dev),
                            torch.as_tensor(saved["starts"], device=dev))
                ctx.log("ppo (lean): run.n_envs is not the checkpoint's; the episodes in flight "
                        "there start again")
        return torch.as_tensor(venv.reset(), device=dev), torch.ones(venv.num_envs, device=dev)

    def _at_boundary(self, obs: torch.Tensor, starts: torch.Tensor) -> None:
        venv = self.venv
        self._boundary = {
            "steps_done": int(self.steps_done), "episode_counts": list(venv.episode_counts),
            "generator": cont.encode(self.generator.get_state().numpy().tobytes()),
            "rng": cont.generator_state(self.rng),
            "act_generator": cont.encode(self.act_generator.get_state().numpy().tobytes())}
        if venv.copies_pickle():
            self._boundary["copies"] = cont.dumps({"venv": venv.copies_state(), "obs": obs.cpu().numpy(),
                                                   "starts": starts.cpu().numpy()})

    def _update(self, obs, actions, old_log_p, advantages, returns) -> None:
        c = self.config
        n = len(obs)
        params = [*self.actor.parameters(), *self.critic.parameters()]
        for _ in range(c.n_epochs):
            order = torch.as_tensor(self.rng.permutation(n), device=self.device)
            for start in range(0, n, c.batch_size):
                mb = order[start:start + c.batch_size]
                log_p_all = torch.log_softmax(self.actor(obs[mb]), -1)
                log_p = log_p_all.gather(1, actions[mb, None])[:, 0]
                entropy = -(log_p_all.exp() * log_p_all).sum(-1)
                values = self.critic(obs[mb])[:, 0]
                adv = advantages[mb]
                if len(mb) > 1:  # SB3 normalises per mini-batch, except a batch of one
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                ratio = torch.exp(log_p - old_log_p[mb])
                policy_loss = -torch.min(adv * ratio,
                                         adv * torch.clamp(ratio, 1 - c.clip_range, 1 + c.clip_range)).mean()
                value_loss = torch.nn.functional.mse_loss(returns[mb], values)
                loss = policy_loss - c.ent_coef * entropy.mean() + VF_COEF * value_loss
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(params, MAX_GRAD_NORM)
                self.optimizer.step()

    # -- acting ------------------------------------------------------------------------

    @torch.inference_mode()
    def act_batch(self, envs, observations) -> list[dict[str, Any]]:
        """Actions of the live agents of every copy, in one forward pass: the most probable,
        or, with ``deterministic=false``, drawn from the policy (from its own acting
        generator, apart from training's)."""
        members = [(k, a) for k, (env, obs) in enumerate(zip(envs, observations))
                   for a in env.agents if a in obs]
        out: list[dict[str, Any]] = [{} for _ in envs]
        if members:
            batch = torch.as_tensor(np.stack([np.asarray(observations[k][a], dtype=np.float32)
                                              for k, a in members]), device=self.device)
            logits = self.actor(batch)
            if getattr(self.config, "deterministic", True):
                chosen = logits.argmax(-1)
            else:
                chosen = torch.multinomial(torch.softmax(logits, -1), 1, generator=self.act_generator)[:, 0]
            for (k, a), u in zip(members, chosen.tolist()):
                out[k][a] = u
        return out

    # -- checkpoints -------------------------------------------------------------------

    def save(self, path: str) -> None:
        """The weights and the last boundary's continuation, in one file replaced at once,
        with the sha256 of what it holds."""
        os.makedirs(path, exist_ok=True)
        cont.drop_manifest(path)
        going_on = self._boundary or {
            "steps_done": int(self.steps_done),
            "episode_counts": self.venv.episode_counts if self.venv is not None else self.episode_counts,
            "generator": cont.encode(self.generator.get_state().numpy().tobytes()),
            "rng": cont.generator_state(self.rng),
            "act_generator": cont.encode(self.act_generator.get_state().numpy().tobytes())}
        state = {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "continuation": going_on}
        raw = io.BytesIO()
        torch.save(state, raw)
        payload = raw.getvalue()
        tmp = os.path.join(path, LEAN_FILE + ".tmp")
        torch.save({"format": 2, "sha256": hashlib.sha256(payload).hexdigest(), "payload": payload}, tmp)
        os.replace(tmp, os.path.join(path, LEAN_FILE))  # one file, replaced at once

    @staticmethod
    def saved_in(path: str) -> bool:
        return os.path.exists(os.path.join(path, LEAN_FILE))

    def load(self, path: str) -> None:
        """Read, check and restore what :meth:`save` wrote (a damaged file raises here)."""
        outer = torch.load(os.path.join(path, LEAN_FILE), map_location=self.device, weights_only=False)
        if "payload" in outer:
            payload = outer["payload"]
            if hashlib.sha256(payload).hexdigest() != outer.get("sha256"):
                raise ValueError(f"{LEAN_FILE} does not match the sha256 it carries (damaged)")
            state = torch.load(io.BytesIO(payload), map_location=self.device, weights_only=False)
            going_on = dict(state["continuation"])
        else:  # written before continuations
            state = outer
            going_on = {"steps_done": state["steps_done"], "episode_counts": state["episode_counts"],
                        "generator": cont.encode(state["generator"].numpy().tobytes()),
                        "rng": state["rng"]}
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.steps_done = int(going_on["steps_done"])
        self.episode_counts = going_on["episode_counts"]
        self.generator.set_state(torch.frombuffer(bytearray(cont.decode(going_on["generator"])),
                                                  dtype=torch.uint8))
        cont.set_generator_state(self.rng, going_on["rng"])
        if "act_generator" in going_on:
            self.act_generator.set_state(torch.frombuffer(bytearray(cont.decode(going_on["act_generator"])),
                                                          dtype=torch.uint8))
        self._boundary = self._pending = going_on
