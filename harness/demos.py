"""Demonstrations: recorded episodes of a policy, for imitation (GAIL, the HIL method).

A demonstration file holds, for every agent-step of the episodes it records,
the agent's observation, its action, its reward, its episode and agent index
and whether it was the agent's last step of that episode, plus metadata: the
format version, the task, variant and backend, the observation and action
spaces, the task options, the source (a run id, ``heuristic`` or ``random``)
and the harness version, and the SHA-256 of the data. It is one ``.npz`` file
(numpy's zip of arrays; no pickles): ``meta`` is a JSON string, the rest are
arrays (``obs`` or, for a dictionary observation space, ``obs.KEY`` per key).

:func:`load` checks the format version, the file's integrity (a truncated or
altered file fails) and, given a task, that the task and the spaces match; any
mismatch is a :class:`DemoError` (a :class:`~harness.errors.UsageError`: exit
code 2) saying what differs. :func:`record` rolls a policy out; the command is
``harness demo record (RUN_ID | heuristic | random) --task T --episodes N``.

On a competitive task every agent of both teams plays the recorded policy
(self-play), and each agent's observations are in its own frame, so every
agent-step is a demonstration of the same policy.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from gymnasium import spaces

import harness
from harness.errors import UsageError

FORMAT = "harness-demos"
FORMAT_VERSION = 1
SUFFIX = ".npz"


class DemoError(UsageError):
    """A demonstration file that cannot be used: unreadable, corrupted, of another format
    version, or recorded on another task or with other spaces than the one being trained."""


def space_signature(space: spaces.Space) -> dict[str, Any]:
    """A JSON description of a space, equal for two spaces exactly when they are equal
    in what a policy sees (type, shape, dtype, bounds or categories)."""
    if isinstance(space, spaces.Box):
        low, high = np.asarray(space.low), np.asarray(space.high)
        # The bounds by digest: a 128x128x3 image space would make the metadata large.
        digest = hashlib.sha256(low.tobytes() + high.tobytes()).hexdigest()[:16]
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "bounds": digest}
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": np.asarray(space.nvec).tolist()}
    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": np.asarray(space.n).tolist()}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: space_signature(s) for k, s in space.spaces.items()}}
    raise TypeError(f"demonstrations cannot record a {type(space).__name__} space")


def _describe(signature: dict) -> str:
    kind = signature["type"]
    if kind == "Box":
        return f"Box{tuple(signature['shape'])} {signature['dtype']}"
    if kind == "Discrete":
        return f"Discrete({signature['n']})"
    if kind == "MultiDiscrete":
        return f"MultiDiscrete({signature['nvec']})"
    if kind == "Dict":
        return "Dict(" + ", ".join(f"{k}: {_describe(s)}" for k, s in signature["spaces"].items()) + ")"
    return kind


@dataclass
class Demos:
    """A loaded demonstration file: ``meta`` and the arrays (one row per agent-step)."""

    meta: dict[str, Any]
    obs: np.ndarray | dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    episode: np.ndarray
    agent: np.ndarray
    last: np.ndarray
    path: str | None = None

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def episodes(self) -> int:
        return int(self.meta["episodes"])

    def check_fits(self, task_name: str, observation_space: spaces.Space,
                   action_space: spaces.Space, task_config: Any = None,
                   stored_defaults: dict[str, Any] | None = None) -> None:
        """DemoError unless these demonstrations are of task ``task_name`` with these spaces
        and, given the task's options and its ``stored_defaults``, were recorded with the
        same value of each option named there (a file without the option recorded its
        stored default): same spaces can still mean different observations."""
        where = f"demonstrations {self.path or ''}".rstrip()
        if self.meta["task"] != task_name:
            raise DemoError(f"{where} were recorded on task {self.meta['task']!r}, not "
                            f"{task_name!r}; record demonstrations on {task_name!r} "
                            f"(harness demo record ... --task {task_name})")
        for what, space in (("observation", observation_space), ("action", action_space)):
            mine, theirs = self.meta[f"{what}_space"], space_signature(space)
            if mine != theirs:
                raise DemoError(f"{where} have {what} space {_describe(mine)}, but the task being "
                                f"trained has {_describe(theirs)} (other task options, such as "
                                "the number of sensors or robots?); record them with the same "
                                "options")
        if task_config is not None and stored_defaults:
            recorded = self.meta.get("task_config") or {}
            current = task_config if isinstance(task_config, dict) else dataclasses.asdict(task_config)
            for key, old in stored_defaults.items():
                theirs = recorded.get(key, old)
                if key in current and theirs != current[key]:
                    raise DemoError(f"{where} were recorded with task.{key}={theirs}, but the task "
                                    f"being trained has task.{key}={current[key]}: its observations "
                                    f"mean something else; record them again with "
                                    f"--set task.{key}={current[key]} (or train with "
                                    f"task.{key}={theirs})")

    def summary(self) -> dict[str, Any]:
        """What ``harness demo show`` prints: the metadata and per-episode statistics."""
        per_episode = np.zeros(self.episodes)
        np.add.at(per_episode, self.episode, self.rewards)
        lengths = np.bincount(self.episode, minlength=self.episodes)
        agents = len(self.meta["agents"])
        keep = ("format_version", "task", "variant", "backend", "source", "source_run",
                "harness_version", "created", "sha256")
        return {**{k: self.meta.get(k) for k in keep},
                "observation_space": _describe(self.meta["observation_space"]),
                "action_space": _describe(self.meta["action_space"]),
                "agents": agents, "episodes": self.episodes, "agent_steps": len(self),
                "mean_episode_length": float(lengths.mean() / max(1, agents)) if self.episodes else 0.0,
                "mean_return_per_agent": float(per_episode.mean() / max(1, agents)) if self.episodes else 0.0}


def concatenate(parts: list[Demos], *, source: str, meta: dict[str, Any] | None = None) -> Demos:
    """One demonstration set of several recorded on the same task and spaces (the HIL
    method gathers every sub-controller's into one); episodes are numbered on."""
    if not parts:
        raise ValueError("nothing to concatenate")
    first = parts[0].meta
    for p in parts[1:]:
        for key in ("task", "observation_space", "action_space"):
            if p.meta[key] != first[key]:
                raise DemoError(f"demonstrations {p.path} differ from {parts[0].path} in {key}")
    offsets = np.cumsum([0] + [p.episodes for p in parts[:-1]])
    if isinstance(parts[0].obs, dict):
        obs: np.ndarray | dict = {k: np.concatenate([p.obs[k] for p in parts]) for k in parts[0].obs}
    else:
        obs = np.concatenate([p.obs for p in parts])
    full = {**{k: v for k, v in first.items() if k not in ("sha256", "variant", "source_run",
                                                            "task_config", "seed")},
            "episodes": int(sum(p.episodes for p in parts)), "source": source,
            "source_run": None, "variant": "+".join(dict.fromkeys(p.meta["variant"] for p in parts)),
            "parts": [{k: p.meta.get(k) for k in ("variant", "source", "source_run", "episodes",
                                                  "sha256")} for p in parts],
            "created": time.strftime("%Y-%m-%dT%H:%M:%S"), **(meta or {})}
    return Demos(meta=full, obs=obs,
                 actions=np.concatenate([p.actions for p in parts]),
                 rewards=np.concatenate([p.rewards for p in parts]),
                 episode=np.concatenate([p.episode + o for p, o in zip(parts, offsets)]).astype(np.int32),
                 agent=np.concatenate([p.agent for p in parts]),
                 last=np.concatenate([p.last for p in parts]))


def _arrays(demos: Demos) -> dict[str, np.ndarray]:
    out = {"actions": demos.actions, "rewards": demos.rewards, "episode": demos.episode,
           "agent": demos.agent, "last": demos.last}
    if isinstance(demos.obs, dict):
        out.update({f"obs.{k}": v for k, v in demos.obs.items()})
    else:
        out["obs"] = demos.obs
    return out


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save(demos: Demos, path: str | os.PathLike) -> str:
    """Write ``demos`` to ``path`` (atomically: a temporary file, then a rename); returns it."""
    path = Path(path)
    if path.suffix != SUFFIX:
        path = path.with_name(path.name + SUFFIX)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = _arrays(demos)
    demos.meta["sha256"] = _digest(arrays)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, meta=np.array(json.dumps(demos.meta)), **arrays)
    os.replace(tmp, path)
    demos.path = str(path)
    return str(path)


def load(path: str | os.PathLike, *, task_name: str | None = None,
         observation_space: spaces.Space | None = None,
         action_space: spaces.Space | None = None, task_config: Any = None,
         stored_defaults: dict[str, Any] | None = None) -> Demos:
    """Read and check a demonstration file; with ``task_name`` and the spaces (and the
    task's options and ``stored_defaults``), also that it fits that task
    (:meth:`Demos.check_fits`). Every failure is a :class:`DemoError`."""
    path = str(path)
    if not os.path.exists(path):
        raise DemoError(f"demonstration file {path!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, EOFError, ValueError, OSError, KeyError, zlib.error) as exc:
        raise DemoError(f"demonstration file {path!r} is truncated or corrupted (it cannot be "
                        f"read as a {FORMAT} file: {type(exc).__name__}: {exc}); record it again") from None
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (KeyError, ValueError):
        raise DemoError(f"{path!r} is not a {FORMAT} file (no metadata)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DemoError(f"{path!r} is not a {FORMAT} file (its metadata names format "
                        f"{meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise DemoError(f"demonstration file {path!r} has format version "
                        f"{meta.get('format_version')!r}; this harness reads version "
                        f"{FORMAT_VERSION} only; record it again with this version")
    if _digest(arrays) != meta.get("sha256"):
        raise DemoError(f"demonstration file {path!r} is corrupted: its data do not match the "
                        "SHA-256 in its metadata; record it again")
    obs: np.ndarray | dict[str, np.ndarray]
    if "obs" in arrays:
        obs = arrays.pop("obs")
    else:
        obs = {k[len("obs."):]: arrays.pop(k) for k in sorted(arrays) if k.startswith("obs.")}
    demos = Demos(meta=meta, obs=obs, path=path, **arrays)
    if task_name is not None:
        demos.check_fits(task_name, observation_space, action_space, task_config, stored_defaults)
    return demos


def record(act: Callable[[Any, dict], dict], make_env: Callable[[int], Any], *, episodes: int,
           seed: int, meta: dict[str, Any], progress: Callable[[int], None] | None = None) -> Demos:
    """Play ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) with ``act`` on every
    agent and keep every agent-step. ``meta`` adds the source's description (task,
    variant, backend, source, ...) to what is measured here."""
    if episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {episodes}")
    env = make_env(seed)
    try:
        agents = list(env.possible_agents)
        index = {a: i for i, a in enumerate(agents)}
        obs_space, act_space = env.observation_space(agents[0]), env.action_space(agents[0])
        rows: dict[str, list] = {k: [] for k in ("obs", "actions", "rewards", "episode", "agent", "last")}
        for e in range(episodes):
            observations, _ = env.reset(seed=seed + e)
            while env.agents:
                live = [a for a in env.agents if a in observations]
                actions = act(env, {a: observations[a] for a in live})
                next_obs, rewards, terms, truncs, _ = env.step(actions)
                for a in live:
                    rows["obs"].append(observations[a])
                    rows["actions"].append(np.asarray(actions[a]))
                    rows["rewards"].append(float(rewards.get(a, 0.0)))
                    rows["episode"].append(e)
                    rows["agent"].append(index[a])
                    rows["last"].append(bool(terms.get(a, False) or truncs.get(a, False)))
                observations = next_obs
            if progress is not None:
                progress(e + 1)
    finally:
        env.close()
    if isinstance(obs_space, spaces.Dict):
        obs = {k: np.stack([np.asarray(o[k], dtype=s.dtype) for o in rows["obs"]])
               for k, s in obs_space.spaces.items()}
    else:
        obs = np.stack([np.asarray(o, dtype=obs_space.dtype) for o in rows["obs"]])
    action_dtype = np.int64 if isinstance(act_space, (spaces.Discrete, spaces.MultiDiscrete)) else np.float32
    full = {"format": FORMAT, "format_version": FORMAT_VERSION,
            "harness_version": harness.__version__, "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "agents": agents, "episodes": episodes, "seed": seed,
            "observation_space": space_signature(obs_space),
            "action_space": space_signature(act_space), **meta}
    return Demos(meta=full, obs=obs, actions=np.stack(rows["actions"]).astype(action_dtype),
                 rewards=np.asarray(rows["rewards"], dtype=np.float32),
                 episode=np.asarray(rows["episode"], dtype=np.int32),
                 agent=np.asarray(rows["agent"], dtype=np.int16),
                 last=np.asarray(rows["last"], dtype=bool))
