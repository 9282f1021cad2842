"""Parameter sharing: a PettingZoo ``ParallelEnv`` seen by SB3 as one ``VecEnv``.

:class:`SharedPolicyVecEnv` steps ``n_envs`` independent copies of a task and
exposes every controlled agent of every copy as one sub-env, so
``num_envs = n_envs * n_agents`` and a single SB3 policy drives all robots
(what SuperSuit's ``pettingzoo_env_to_vec_env_v1`` does; we do it ourselves
because ``PPO(seed=N)`` raises on SuperSuit's vec env, and to drop the
dependency). Sub-env ``i`` is agent ``agents[i % n_agents]`` of copy
``i // n_agents``.

Episode bookkeeping follows SB3's ``DummyVecEnv``: when a copy's episode ends
(PettingZoo: ``env.agents`` is empty) its sub-envs report ``done``, the last
observation goes into ``infos[i]["terminal_observation"]`` and the copy is
reset. An agent that finishes while its copy goes on is done at that step and
then fed zero observations and zero rewards until the copy resets
(SuperSuit's ``black_death``), because SB3 needs a fixed number of sub-envs.

Observations are a Box, handed to SB3 as ``float32``, or a ``spaces.Dict`` of
Boxes (e.g. a camera ``"image"`` and ``"sensors"``), handed over as a dict of
arrays stacked per key: ``uint8`` entries (images) stay ``uint8`` so a replay
buffer stores them at one byte a value, the others become ``float32``.

Nothing here knows about a particular task or algorithm; the algorithms that
train over it share :class:`plugins.sb3.base.SB3Algorithm`.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

EPISODE_SEED_STRIDE = 1000
"""Reset seed of copy ``c`` in its ``k``-th episode: ``seed + c + 1000 * k``."""


def _as_handed_over(space: spaces.Box) -> spaces.Box:
    """A Dict entry as SB3 gets it: uint8 stays uint8, everything else becomes float32."""
    if space.dtype == np.uint8:
        return space
    return spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32)


class SharedPolicyVecEnv(VecEnv):
    """``n_envs`` copies of a ParallelEnv; each controlled agent of each copy is one sub-env.

    :param make_env: ``make_env(seed)`` builds a fresh task; copy ``c`` gets ``seed + c``.
    :param n_envs: number of copies stepped together.
    :param seed: base seed of the copies and of their episode resets.
    :param agents: the agents this policy controls (default: all ``possible_agents``),
        e.g. one team. They must share one observation and one action space.
    :param other_actions: ``other_actions(envs, observations) -> [{agent: action}, ...]``
        supplies the actions of the agents not controlled here (e.g. a self-play
        opponent) for every copy at once, so a policy acting for them predicts in one
        batched call per step; ``observations[c]`` is copy ``c``'s latest observation
        dict. Required when ``agents`` leaves some agents out.
    """

    def __init__(
        self,
        make_env: Callable[[int], Any],
        n_envs: int = 4,
        seed: int = 0,
        agents: Sequence[str] | None = None,
        other_actions: Callable[[list, list], list] | None = None,
    ):
        if n_envs < 1:
            raise ValueError(f"n_envs must be at least 1, got {n_envs}")
        self.envs = [make_env(seed + c) for c in range(n_envs)]
        first = self.envs[0]
        self.agent_names = list(agents) if agents is not None else list(first.possible_agents)
        unknown = [a for a in self.agent_names if a not in first.possible_agents]
        if unknown or not self.agent_names:
            raise ValueError(f"agents {unknown or self.agent_names!r} are not agents of the task; "
                             f"its agents: {', '.join(first.possible_agents)}")
        others = [a for a in first.possible_agents if a not in self.agent_names]
        if others and other_actions is None:
            raise ValueError(f"agents {', '.join(others)} are not controlled here: "
                             "pass other_actions to supply their actions")
        self.other_actions = other_actions
        self.n_copies = n_envs
        self.n_agents = len(self.agent_names)

        obs_space = first.observation_space(self.agent_names[0])
        act_space = first.action_space(self.agent_names[0])
        for a in self.agent_names[1:]:
            if first.observation_space(a) != obs_space or first.action_space(a) != act_space:
                raise ValueError(
                    f"parameter sharing needs identical spaces, but agent {a!r} has "
                    f"observation space {first.observation_space(a)} and action space "
                    f"{first.action_space(a)} while {self.agent_names[0]!r} has {obs_space} and {act_space}")
        if isinstance(obs_space, spaces.Dict):
            if not all(isinstance(s, spaces.Box) for s in obs_space.spaces.values()):
                raise ValueError(f"SharedPolicyVecEnv needs a Dict of Box observations, got {obs_space}")
            obs_space = spaces.Dict({k: _as_handed_over(s) for k, s in obs_space.spaces.items()})
            self._dict_keys: tuple[str, ...] | None = tuple(obs_space.spaces)
        elif isinstance(obs_space, spaces.Box):
            # Observations are handed to SB3 as float32, so the space says so too.
            obs_space = spaces.Box(obs_space.low.astype(np.float32), obs_space.high.astype(np.float32),
                                   dtype=np.float32)
            self._dict_keys = None
        else:
            raise ValueError(f"SharedPolicyVecEnv needs Box or Dict-of-Box observations, got {obs_space}")
        self._discrete = isinstance(act_space, spaces.Discrete)
        self._obs_shape = obs_space.shape
        # The array path: a task that steps its copies as arrays (Task.step_arrays), every
        # agent controlled here in possible_agents order, Box observations.
        step_arrays = getattr(type(first), "step_arrays", None)
        self._step_arrays = (step_arrays if step_arrays is not None and other_actions is None
                             and self.agent_names == list(first.possible_agents)
                             and self._dict_keys is None else None)

        super().__init__(n_envs * self.n_agents, obs_space, act_space)
        self.seed(seed)
        self._actions: np.ndarray | None = None
        self._last_obs: list[dict] = [{} for _ in range(n_envs)]
        self._alive = np.ones(self.num_envs, dtype=bool)
        self._ep_returns = np.zeros(self.num_envs, dtype=np.float64)
        self._ep_lengths = np.zeros(n_envs, dtype=np.int64)

    # -- seeding -----------------------------------------------------------------

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Set the base seed; episode counters start again at zero. Used at the next reset."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self.base_seed = int(seed)
        self.episode_counts = [0] * self.n_copies
        """Episodes started per copy; part of each reset seed (saved with checkpoints)."""
        return [self.base_seed + i // self.n_agents for i in range(self.num_envs)]

    # -- stepping ----------------------------------------------------------------

    def _reset_copy(self, c: int, obs_out: np.ndarray) -> None:
        env = self.envs[c]
        seed = self.base_seed + c + EPISODE_SEED_STRIDE * self.episode_counts[c]
        self.episode_counts[c] += 1
        options = self._options[c * self.n_agents]
        obs, infos = env.reset(seed=seed, options=options) if options else env.reset(seed=seed)
        self._last_obs[c] = obs
        base = c * self.n_agents
        keys = self._dict_keys
        for j, agent in enumerate(self.agent_names):
            if keys is None:
                obs_out[base + j] = obs[agent]
            else:
                for k in keys:
                    obs_out[k][base + j] = obs[agent][k]
            self.reset_infos[base + j] = infos.get(agent, {}) if infos else {}
        self._alive[base:base + self.n_agents] = True
        self._ep_returns[base:base + self.n_agents] = 0.0
        self._ep_lengths[c] = 0

    def _zero_obs(self) -> VecEnvObs:
        if self._dict_keys is None:
            return np.zeros((self.num_envs, *self._obs_shape), dtype=np.float32)
        return {k: np.zeros((self.num_envs, *s.shape), dtype=s.dtype)
                for k, s in self.observation_space.spaces.items()}

    def reset(self) -> VecEnvObs:
        obs_out = self._zero_obs()
        for c in range(self.n_copies):
            self._reset_copy(c, obs_out)
        self._reset_seeds()
        self._reset_options()
        return obs_out

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._step_arrays is not None:
            return self._step_wait_arrays()
        n = self.n_agents
        # A fresh array every step: SB3 keeps the previous one as ``_last_obs``.
        obs_out = self._zero_obs()
        keys = self._dict_keys
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        actions = self._actions.tolist() if self._discrete else self._actions
        alive = self._alive
        others = (self.other_actions(self.envs, self._last_obs) if self.other_actions is not None
                  else None)
        for c, env in enumerate(self.envs):
            base = c * n
            action_dict = {agent: actions[base + j]
                           for j, agent in enumerate(self.agent_names) if alive[base + j]}
            if others is not None:
                action_dict.update(others[c])
            obs, rew, term, trunc, env_infos = env.step(action_dict)
            self._last_obs[c] = obs
            self._ep_lengths[c] += 1
            episode_over = not env.agents
            for j, agent in enumerate(self.agent_names):
                i = base + j
                if not alive[i]:  # finished earlier, waiting for its copy (black death)
                    if episode_over:
                        dones[i] = True
                        infos[i]["terminal_observation"] = (
                            obs_out[i].copy() if keys is None else {k: obs_out[k][i].copy() for k in keys})
                        infos[i]["TimeLimit.truncated"] = False
                    continue
                rewards[i] = rew.get(agent, 0.0)
                info = env_infos.get(agent) if env_infos else None
                if info:
                    infos[i].update(info)
                terminated, truncated = term.get(agent, False), trunc.get(agent, False)
                if terminated or truncated or episode_over:
                    dones[i] = True
                    infos[i]["terminal_observation"] = (
                        np.array(obs[agent], dtype=np.float32) if keys is None else
                        {k: np.array(obs[agent][k], dtype=obs_out[k].dtype) for k in keys})
                    infos[i]["TimeLimit.truncated"] = bool(truncated and not terminated)
                    alive[i] = False
                    # SB3's Monitor convention, so rollout/ep_rew_mean is logged.
                    infos[i]["episode"] = {"r": float(self._ep_returns[i] + rewards[i]),
                                           "l": int(self._ep_lengths[c])}
                elif keys is None:
                    obs_out[i] = obs[agent]
                else:
                    for k in keys:
                        obs_out[k][i] = obs[agent][k]
            if episode_over:
                infos[base]["episode_summary"] = env.episode_summary()
                self._reset_copy(c, obs_out)
        self._ep_returns += rewards
        self._ep_returns[dones] = 0.0
        return obs_out, rewards, dones, infos

    def _step_wait_arrays(self) -> VecEnvStepReturn:
        """:meth:`step_wait` through ``Task.step_arrays``: every copy stepped in one call,
        observations and rewards as arrays; the same results, without per-agent dicts."""
        n = self.n_agents
        actions = np.asarray(self._actions).reshape(self.n_copies, n, *np.shape(self._actions)[1:])
        obs, rew, terminated, truncated = self._step_arrays(self.envs, actions)
        obs_out = np.asarray(obs, dtype=np.float32).reshape(self.num_envs, *self._obs_shape)
        rewards = np.asarray(rew, dtype=np.float32).reshape(self.num_envs)
        self._ep_lengths += 1
        over = terminated | truncated
        dones = np.repeat(over, n)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for c in np.flatnonzero(over).tolist():
            base = c * n
            time_limit = bool(truncated[c] and not terminated[c])
            for i in range(base, base + n):
                infos[i]["terminal_observation"] = obs_out[i].copy()
                infos[i]["TimeLimit.truncated"] = time_limit
                infos[i]["episode"] = {"r": float(self._ep_returns[i] + rewards[i]),
                                       "l": int(self._ep_lengths[c])}
            infos[base]["episode_summary"] = self.envs[c].episode_summary()
            self._reset_copy(c, obs_out)
        self._ep_returns += rewards
        self._ep_returns[dones] = 0.0
        return obs_out, rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # -- a continuation: the copies mid-episode ------------------------------------

    def copies_pickle(self) -> bool:
        """Whether every copy says that a pickled copy of it steps on exactly as it would
        (``pickles_exactly``: pure-Python state, no engine handle), so a checkpoint can hold
        the episodes in flight."""
        return all(getattr(env, "pickles_exactly", False) for env in self.envs)

    def copies_state(self) -> dict[str, Any]:
        """The copies and this env's bookkeeping of their episodes, to pickle at once (the
        arrays are this env's own: pickle them before the next step)."""
        return {"envs": self.envs, "last_obs": self._last_obs, "alive": self._alive,
                "ep_returns": self._ep_returns, "ep_lengths": self._ep_lengths,
                "episode_counts": self.episode_counts}

    def restore_copies(self, state: dict[str, Any]) -> None:
        """Take over the copies of an unpickled :meth:`copies_state` (closing this env's own)."""
        if len(state["envs"]) != self.n_copies:
            raise ValueError(f"the saved state has {len(state['envs'])} copies, this env {self.n_copies}")
        for env in self.envs:
            env.close()
        self.envs = list(state["envs"])
        self._last_obs = state["last_obs"]
        self._alive, self._ep_returns = state["alive"], state["ep_returns"]
        self._ep_lengths = state["ep_lengths"]
        self.episode_counts = list(state["episode_counts"])

    # -- attribute access: sub-env i lives in copy i // n_agents ----------------------

    def _copies(self, indices: VecEnvIndices) -> tuple[list[int], list[int]]:
        """The copy of each requested sub-env, and the distinct copies in order."""
        of_index = [i // self.n_agents for i in self._get_indices(indices)]
        return of_index, list(dict.fromkeys(of_index))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        of_index, _ = self._copies(indices)
        return [getattr(self.envs[c], attr_name) for c in of_index]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        _, copies = self._copies(indices)
        for c in copies:
            setattr(self.envs[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call the method once per copy concerned; each requested sub-env gets its copy's result."""
        of_index, copies = self._copies(indices)
        results = {c: getattr(self.envs[c], method_name)(*method_args, **method_kwargs) for c in copies}
        return [results[c] for c in of_index]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # Gymnasium wrappers cannot wrap a ParallelEnv, so no copy is ever wrapped.
        return [False for _ in self._get_indices(indices)]

