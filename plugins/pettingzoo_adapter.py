"""Any PettingZoo ``ParallelEnv`` as a task: ``--task pettingzoo:MODULE:CALLABLE``.

A plugin like any other: it declares its name scheme in ``harness_register``
(``registry.add_task_scheme``) and answers ``harness_resolve_task`` for the names of
that scheme, as a third party's plugin would for its own.

``harness run --task pettingzoo:mpe2.simple_spread_v3:parallel_env --algo ppo``
imports ``mpe2.simple_spread_v3``, calls its ``parallel_env`` with the run's
``--set task.KEY=VALUE`` options as keyword arguments, and runs the env like a
built-in task: no plugin, no registry to edit. The task name recorded (run
config, store, leaderboard) is the whole ``pettingzoo:...`` string; run ids
spell it with ``_`` for ``:``.

**The name is code**, as a Hydra ``_target_`` is: the module is imported (``harness
options`` too) and the callable called with the options while the run is checked,
whatever it is (``pettingzoo:os:system`` with ``--set task.command=...`` runs a shell
command). What it returns is checked afterwards (:func:`as_parallel`): a ParallelEnv is
used, an AEC env converted with PettingZoo's ``aec_to_parallel``, anything else refused
(exit 2) with a sentence naming what came back; the call has happened by then. So a
``--config`` file or a suite naming such a task runs code of its author's choosing;
``harness sweep`` refuses such a suite unless ``--trust-suite`` (:mod:`harness.experiments.sweep`).

What the adapter makes of an env:

===============  ===========================================================
options          the callable's named keyword parameters, typed by their
                 annotations (else by their defaults' types), so a bad value
                 or an unknown key is refused at resolve with the valid keys
                 (exit 2). A callable that takes only ``**kwargs``
                 (PettingZoo's ``parallel_wrapper_fn``, mpe2's ``make_env``)
                 is looked through: the function or class its closure calls
                 gives the parameters. Parameters without a default must be
                 set; untyped ones take Python literals (``3``, ``0.5``,
                 ``None``, ``(1, 2)``) or else the string. ``render_mode`` is
                 the run's, not an option. The env's own checks run at
                 resolve too: it is built once with the options to read its
                 spaces, and an exception there is a configuration error.
spaces           the env's, per agent. ``action_kind`` is ``discrete``
                 (Discrete), ``continuous`` (Box), ``multi_discrete``, or
                 ``mixed`` when agents differ; ``shared_spaces`` says whether
                 every agent has the same spaces (what one network shared by
                 all agents needs: ppo, dqn, dne). An algorithm that cannot
                 serve them is refused with a sentence before the run.
teams            ``--set task.teams=...``, see :func:`parse_teams`: none (one
                 cooperative team), one named team, or two teams, which make
                 the env competitive (``harness match``, self-play). The team
                 whose agents have the higher mean return wins an episode.
metrics          ``length`` (env steps), ``return_mean`` (mean over agents of
                 each agent's summed reward), ``return_<agent>`` per agent,
                 ``team_return_<team>`` per declared team, ``success`` where
                 the env's ``infos`` carry ``success`` or ``is_success`` (the
                 last value each agent reported, averaged over the agents
                 that reported; NaN when none did), ``winner`` when
                 competitive.
ranking          success (higher first; absent for envs that report none),
                 then ``return_mean``.
backend          ``native``: the env brings its own simulation; ``--backend``
                 other than ``native`` is refused.
===============  ===========================================================

The classes are made on demand (:func:`adapter_class`, cached per name; a
subclass per set of options from :meth:`PettingZooTask.configured`) and pickle
by how they were made, so an algorithm that sends ``make_env`` to worker
processes (dne) works with them. What must not live here: anything about a
particular env package.
"""

from __future__ import annotations

import ast
import copyreg
import dataclasses
import fnmatch
import functools
import importlib
import inspect
import json
import math
import re
import types
import typing
from typing import Any, ClassVar

import numpy as np

from harness.api import Metric, Task, action_kind_of, observation_kind_of
from harness.config import ConfigError, option
from harness.errors import UsageError
from harness.hookspecs import hookimpl

PREFIX = "pettingzoo:"
EXAMPLE = "pettingzoo:mpe2.simple_spread_v3:parallel_env"
TEAMS_HELP = (
    "Teams of agents: empty for one cooperative team of all agents; 'prefix' for one team "
    "per agent-name prefix (adversary_0, adversary_1 -> adversary); or "
    "'NAME=GLOB[,GLOB...];NAME=GLOB...' (fnmatch patterns of agent names, each agent in "
    "exactly one team). Two teams make the env competitive: the team with the higher mean "
    "return wins an episode.")
SUCCESS_KEYS = ("success", "is_success")
"""Keys of an agent's ``infos`` read as the episode's success (the first found)."""


# -- classes that pickle by how they were made ------------------------------------------

class _Made(type):
    """Metaclass of the classes made here: they pickle as the call that makes them."""


def _reduce_made(cls):
    return cls.__dict__.get("_made_by") or cls.__qualname__


copyreg.pickle(_Made, _reduce_made)


class _ConfigBase(metaclass=_Made):
    """Base of the options dataclasses made from a callable's signature."""


class NativeBackend:
    """Stands in for a physics backend: a PettingZoo env brings its own simulation."""

    name = "native"
    description = "the environment's own simulation (a PettingZoo env run through the adapter)"
    features: frozenset[str] = frozenset()


# -- names and signatures -----------------------------------------------------------------

def is_adapter_name(name: object) -> bool:
    return isinstance(name, str) and name.startswith(PREFIX)


def parse_name(name: str) -> tuple[str, str]:
    """``pettingzoo:MODULE:CALLABLE`` -> (module, callable); UsageError when malformed."""
    parts = name[len(PREFIX):].split(":") if is_adapter_name(name) else []
    if len(parts) != 2 or not all(re.fullmatch(r"[A-Za-z_][\w.]*", p) for p in parts):
        raise UsageError(f"bad task name {name!r}: a PettingZoo env is named "
                         f"pettingzoo:MODULE:CALLABLE, e.g. {EXAMPLE}")
    return parts[0], parts[1]


def _named(sig: inspect.Signature) -> list[inspect.Parameter]:
    return [p for p in sig.parameters.values()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"]


def find_signature(fn) -> tuple[Any, list[inspect.Parameter]]:
    """(the callable whose parameters are the options, its named parameters).

    ``fn``'s own when it names any; else, when it takes ``**kwargs``, those of the
    callables its closure holds (how ``parallel_wrapper_fn(env_fn)`` and mpe2's
    ``make_env(raw_env)`` wrap the real constructor), breadth first, a few levels deep.
    ``(fn, [])`` when nothing names parameters.
    """
    queue, seen = [fn], set()
    while queue and len(seen) < 16:
        f = queue.pop(0)
        if id(f) in seen:
            continue
        seen.add(id(f))
        try:
            sig = inspect.signature(f)
        except (TypeError, ValueError):
            continue
        named = _named(sig)
        if named:
            return f, named
        if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            target = getattr(f, "__func__", f)
            for cell in getattr(target, "__closure__", None) or ():
                try:
                    inner = cell.cell_contents
                except ValueError:  # an empty cell
                    continue
                if callable(inner):
                    queue.append(inner)
    return fn, []


_SIMPLE = (bool, int, float, str)


def _option_type(tp, default):
    """A type the config layer checks (bool, int, float, str, their Optional, tuples or lists
    of them), or Any (a Python literal) when the annotation is something else or missing."""
    if tp in _SIMPLE:
        return tp | None if default is None else tp  # `x: int = None`
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1 and inner[0] in _SIMPLE and type(None) in args:
            return inner[0] | None
    if origin in (tuple, list) and args and all(a in _SIMPLE or a is Ellipsis for a in args):
        return tp
    # no annotation, or one that did not evaluate (a string): the default's type says
    if (tp is inspect.Parameter.empty or tp is Any or tp is None or isinstance(tp, str)) \
            and isinstance(default, _SIMPLE):
        return type(default)
    return Any


def _type_hints(target) -> dict:
    """The annotations of ``target``'s parameters (a class's are its ``__init__``'s)."""
    try:
        return typing.get_type_hints(target.__init__ if isinstance(target, type) else target)
    except Exception:  # an annotation that does not evaluate: the defaults' types then
        return {}


def literal(value):
    """A ``--set`` string for an untyped option as a Python literal, else the string itself."""
    if not isinstance(value, str):
        return value
    try:
        return ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return value


# -- teams ---------------------------------------------------------------------------------

def parse_teams(text: str, agents: list[str], task: str) -> dict[str, list[str]]:
    """Team name -> its agents, from ``task.teams``; ConfigError when the text is malformed,
    an agent is in no team or in two, a team is empty, or there are more than two teams.

    - ``""`` (default): ``{"team": all agents}``, cooperative;
    - ``"prefix"``: one team per agent-name prefix, the name without a trailing ``_N``
      (mpe2's simple_tag: ``adversary`` = adversary_0..2, ``agent`` = agent_0);
    - ``"NAME=GLOB[,GLOB...];NAME=..."``: fnmatch patterns of agent names
      (``predators=adversary_*;prey=agent_*``).
    """
    text = text.strip()
    if not text:
        return {"team": list(agents)}
    if text == "prefix":
        teams: dict[str, list[str]] = {}
        for a in agents:
            teams.setdefault(re.sub(r"_\d+$", "", a), []).append(a)
    else:
        teams, patterns = {}, {}
        for part in filter(None, (p.strip() for p in text.split(";"))):
            name, sep, globs = part.partition("=")
            name = name.strip()
            if not sep or not re.fullmatch(r"[A-Za-z0-9_]+", name) or not globs.strip():
                raise ConfigError(f"bad value for 'task.teams': {part!r} is not NAME=GLOB[,GLOB...] "
                                  f"(e.g. predators=adversary_*;prey=agent_*), or 'prefix'")
            if name in patterns:
                raise ConfigError(f"bad value for 'task.teams': team {name!r} is named twice")
            patterns[name] = [g.strip() for g in globs.split(",") if g.strip()]
        for name, globs in patterns.items():
            teams[name] = [a for a in agents if any(fnmatch.fnmatchcase(a, g) for g in globs)]
            if not teams[name]:
                raise ConfigError(f"bad value for 'task.teams': team {name!r} ({', '.join(globs)}) "
                                  f"matches no agent of {task}; its agents: {', '.join(agents)}")
        for a in agents:
            owners = [n for n, members in teams.items() if a in members]
            if len(owners) > 1:
                raise ConfigError(f"bad value for 'task.teams': agent {a!r} is in teams "
                                  f"{' and '.join(map(repr, owners))}; an agent has one team")
        missing = [a for a in agents if not any(a in m for m in teams.values())]
        if missing:
            raise ConfigError(f"bad value for 'task.teams': agents {', '.join(missing)} of {task} "
                              "are in no team")
    if len(teams) > 2:
        raise ConfigError(f"bad value for 'task.teams': {len(teams)} teams ({', '.join(teams)}); "
                          "a task has one cooperative team or two competing ones")
    return teams


# -- what the callable returned -----------------------------------------------------------

_PARALLEL_API = ("possible_agents", "reset", "step", "observation_space", "action_space")
_AEC_API = ("agent_iter", "last")


def as_parallel(made, name: str, made_by: str):
    """The ParallelEnv that ``made_by`` (the task's callable) returned: a ParallelEnv as it is,
    an AEC env through PettingZoo's ``aec_to_parallel``. UsageError otherwise, naming what
    came back (after closing it where it can be closed).

    A ParallelEnv is what has its API: a subclass of ``pettingzoo.ParallelEnv`` or, as the
    adapter uses nothing else, any object with those methods and ``possible_agents``; an
    AEC env likewise (``agent_iter`` and ``last`` tell it apart). An AEC env converts only
    where it says it may (``metadata["is_parallelizable"]``): one whose agents take turns
    (chess, tic-tac-toe) does not step as a ParallelEnv.
    """
    from pettingzoo import AECEnv, ParallelEnv

    aec = isinstance(made, AECEnv) or all(hasattr(made, a) for a in _AEC_API)
    if isinstance(made, ParallelEnv) or (not aec and all(hasattr(made, a) for a in _PARALLEL_API)):
        return made
    if aec:
        metadata = getattr(made, "metadata", None)
        metadata = metadata if isinstance(metadata, dict) else {}
        if metadata.get("is_parallelizable"):
            from pettingzoo.utils.conversions import aec_to_parallel

            return aec_to_parallel(made)
        label = metadata.get("name") or type(made).__name__
        _close(made)
        raise UsageError(f"task {name!r}: {made_by} returned the AEC env {label!r}, which does "
                         "not say it can run as a ParallelEnv (its metadata['is_parallelizable'] "
                         "is not true: its agents take turns); the adapter steps every agent "
                         "at once")
    _close(made)
    raise UsageError(f"task {name!r}: {made_by} returned {_describe(made)}, not a PettingZoo "
                     "ParallelEnv (nor an AEC env to convert); a pettingzoo: task names the "
                     f"function or class that makes the env, e.g. {EXAMPLE}")


def _describe(value) -> str:
    """``0 (an int)``, ``None``, ``a mod.Thing object``: short, for a sentence."""
    if value is None:
        return "None"
    tp = type(value)
    kind = tp.__qualname__ if tp.__module__ == "builtins" else f"{tp.__module__}.{tp.__qualname__}"
    article = "an" if kind[:1].lower() in "aeiou" else "a"
    if tp.__repr__ is object.__repr__:  # <mod.Thing object at 0x...> says no more
        return f"{article} {kind} object"
    text = repr(value)
    return f"{text if len(text) <= 60 else text[:57] + '...'} ({article} {kind})"


def _close(made) -> None:
    close = getattr(made, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # noqa: BLE001 - refusing it is what matters
            pass


# -- the task --------------------------------------------------------------------------------

_MIXABLE = {"discrete", "continuous", "multi_discrete"}
"""Action kinds that agents of one env may mix ('mixed'): ``random`` draws each."""


class PettingZooTask(Task, metaclass=_Made):
    """A PettingZoo ``ParallelEnv`` behind the :class:`~harness.api.Task` interface.

    Made by :func:`adapter_class`, never subclassed by hand. The instance holds the
    user's env as ``env`` and passes ``reset``/``step``/``render`` through, keeping
    the episode's returns and success for :meth:`episode_summary`.
    """

    own_backend = NativeBackend
    ranking = (Metric("success", True, "success"),
               Metric("return_mean", True, "return per agent"))
    factory: ClassVar[Any] = None
    """The user's callable."""
    option_params: ClassVar[tuple[str, ...]] = ()
    """Names of the options passed to the callable (the rest, ``teams``, are the adapter's)."""
    literal_params: ClassVar[frozenset[str]] = frozenset()
    """Untyped options: their ``--set`` strings are read as Python literals."""
    required_params: ClassVar[tuple[str, ...]] = ()
    """Options without a default: the env is not built until they are set."""
    takes_render_mode: ClassVar[bool] = True
    team_map: ClassVar[dict[str, list[str]]] = {}
    agent_names: ClassVar[tuple[str, ...]] = ()
    spaces_text: ClassVar[str] = ""
    metadata: ClassVar[dict] = {"render_modes": []}

    # -- building ----------------------------------------------------------------------------
    @classmethod
    def env_kwargs(cls, config) -> dict[str, Any]:
        """The keyword arguments of the user's callable from the task options."""
        out = {}
        for name in cls.option_params:
            value = getattr(config, name)
            out[name] = literal(value) if name in cls.literal_params else value
        return out

    @classmethod
    def build_env(cls, config, render_mode: str | None = None):
        kwargs = cls.env_kwargs(config)
        missing = [k for k in cls.required_params if kwargs.get(k) is None]
        if missing:
            raise ConfigError(f"task {cls.name!r} needs {', '.join(f'task.{k}' for k in missing)} "
                              f"(no default): set it with --set task.{missing[0]}=VALUE")
        if render_mode is not None and cls.takes_render_mode:
            kwargs["render_mode"] = render_mode
        return cls.factory(**kwargs)

    @classmethod
    def made_by(cls) -> str:
        """The callable, as its task name spells it (``mpe2.simple_spread_v3.parallel_env``)."""
        return ".".join(parse_name(cls.name))

    @classmethod
    def configured(cls, config) -> type[Task]:
        values = json.dumps(dataclasses.asdict(config), sort_keys=True, default=repr)
        return _configured(cls.name, values)

    def __init__(self, backend=None, variant: str = "default", config=None, backend_config=None,
                 render_mode: str | None = None):
        cfg = config if isinstance(config, self.Config) else self.Config(**(config or {}))
        self.variant, self.render_mode, self.cfg = variant, render_mode, cfg
        self.backend_cls = NativeBackend
        self.env = as_parallel(self.build_env(cfg, render_mode), self.name, self.made_by())
        self.metadata = {**getattr(self.env, "metadata", {}), "name": self.name}
        self.possible_agents = list(self.env.possible_agents)
        self.agents = []
        self.steps = 0
        self._returns: dict[str, float] = {}
        self._success: dict[str, float] = {}

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def teams(self) -> dict[str, list[str]]:
        return {k: list(v) for k, v in (self.team_map or {"team": self.possible_agents}).items()}

    # -- the episode ---------------------------------------------------------------------------
    def reset(self, seed=None, options=None):
        observations, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.env.agents)
        self.steps = 0
        self._returns = dict.fromkeys(self.possible_agents, 0.0)
        self._success = {}
        self._read_success(infos)
        return observations, infos

    def step(self, actions):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        self.steps += 1
        for agent, reward in rewards.items():
            self._returns[agent] = self._returns.get(agent, 0.0) + float(reward)
        self._read_success(infos)
        self.agents = list(self.env.agents)
        return observations, rewards, terminations, truncations, infos

    def _read_success(self, infos) -> None:
        for agent, info in (infos or {}).items():
            if not isinstance(info, dict):
                continue
            for key in SUCCESS_KEYS:
                if key in info:
                    try:
                        self._success[agent] = float(info[key])
                    except (TypeError, ValueError):
                        pass
                    break

    def render(self):
        return self.env.render()

    def state(self):
        return self.env.state()

    def close(self):
        env = getattr(self, "env", None)
        if env is not None:
            env.close()

    def episode_summary(self) -> dict[str, float]:
        returns = {a: self._returns.get(a, 0.0) for a in self.possible_agents}
        summary = {
            "length": float(self.steps),
            "success": (float(np.mean(list(self._success.values()))) if self._success
                        else math.nan),
            "return_mean": float(np.mean(list(returns.values()))) if returns else 0.0,
        }
        summary.update({f"return_{a}": r for a, r in returns.items()})
        if self.team_map:
            team_returns = {t: float(np.mean([returns[a] for a in members]))
                            for t, members in self.team_map.items()}
            summary.update({f"team_return_{t}": r for t, r in team_returns.items()})
            if self.competitive:
                first, second = team_returns.values()  # +1: the first team won (selfplay)
                gap = first - second
                summary["winner"] = float(np.sign(gap)) if abs(gap) > 1e-9 else 0.0
        return summary


@functools.lru_cache(maxsize=None)
def adapter_class(name: str) -> type[PettingZooTask]:
    """The task class of ``pettingzoo:MODULE:CALLABLE`` with its options (not yet configured:
    spaces, action kind and teams come from :meth:`PettingZooTask.configured`). UsageError
    when the module does not import or has no such callable."""
    module_name, attr = parse_name(name)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise UsageError(f"task {name!r}: cannot import module {module_name!r} "
                         f"({type(exc).__name__}: {exc}); is its package installed?") from None
    except Exception as exc:  # a module that fails while importing
        raise UsageError(f"task {name!r}: importing module {module_name!r} failed: "
                         f"{type(exc).__name__}: {exc}") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        found = [n for n in ("parallel_env", "env", "raw_env") if callable(getattr(module, n, None))]
        hint = (f"; callables of that kind in it: {', '.join(found)}" if found
                else "; name a function or class that returns a PettingZoo ParallelEnv")
        raise UsageError(f"task {name!r}: module {module_name!r} has no callable {attr!r}{hint}")
    target, params = find_signature(factory)
    hints = _type_hints(target)
    fields, option_params, literal_params, required = [], [], set(), []
    takes_render_mode = not params or any(
        p.name == "render_mode" or p.kind is p.VAR_KEYWORD
        for p in inspect.signature(target).parameters.values())
    for p in params:
        if p.name in ("render_mode", "teams"):
            continue
        needed = p.default is inspect.Parameter.empty
        tp = _option_type(hints.get(p.name, p.annotation), None if needed else p.default)
        text = f"Keyword argument {p.name!r} of {module_name}.{attr}"
        if tp is Any:
            literal_params.add(p.name)
            text += "; a Python literal (3, 0.5, None, (1, 2)) or else a string"
        if needed:  # unset (None) until given: refused when the env is built
            required.append(p.name)
            text += " (required)"
            default = None
            if tp is not Any:
                tp = tp | None
        else:
            default = p.default
        fields.append((p.name, tp, option(default, text + ".")))
        option_params.append(p.name)
    fields.append(("teams", str, option("", TEAMS_HELP)))
    safe = re.sub(r"\W", "_", f"{module_name}_{attr}")
    config_cls = dataclasses.make_dataclass(f"Config_{safe}", fields, bases=(_ConfigBase,))
    config_cls._made_by = (_config_class, (name,))
    config_cls.__doc__ = f"Options of {name}: the keyword arguments of {module_name}.{attr}."
    description = (f"PettingZoo env {module_name}.{attr} through the adapter "
                   "(plugins.pettingzoo_adapter)")
    cls = _Made(f"PettingZooTask_{safe}", (PettingZooTask,), {
        "name": name, "description": description, "Config": config_cls,
        "factory": staticmethod(factory), "option_params": tuple(option_params),
        "literal_params": frozenset(literal_params), "takes_render_mode": takes_render_mode,
        "required_params": tuple(required),
        "_made_by": (adapter_class, (name,)), "__module__": __name__,
    })
    return cls


def _config_class(name: str) -> type:
    return adapter_class(name).Config


@functools.lru_cache(maxsize=256)
def _configured(name: str, values: str) -> type[PettingZooTask]:
    """The class of ``name`` as the options ``values`` (JSON) make it: the env is built once
    to read its agents and spaces. ConfigError when the env refuses the options."""
    base = adapter_class(name)
    fields = {f.name for f in dataclasses.fields(base.Config)}
    config = base.Config(**{k: v for k, v in json.loads(values).items() if k in fields})
    try:
        made = base.build_env(config)
    except ConfigError:
        raise
    except Exception as exc:
        defaults = base.env_kwargs(base.Config())
        given = {k: v for k, v in base.env_kwargs(config).items() if defaults.get(k) != v}
        shown = ", ".join(f"task.{k}={v!r}" for k, v in given.items()) or "its defaults"
        raise ConfigError(f"task {name!r} refused its options ({shown}): "
                          f"{type(exc).__name__}: {exc}") from None
    env = as_parallel(made, name, base.made_by())
    try:
        agents = list(env.possible_agents)
        if not agents:
            raise ConfigError(f"task {name!r} has no agents (possible_agents is empty)")
        obs = {a: env.observation_space(a) for a in agents}
        act = {a: env.action_space(a) for a in agents}
        metadata = dict(getattr(env, "metadata", {}) or {})
    finally:
        env.close()
    teams = parse_teams(config.teams, agents, name)
    kinds = {action_kind_of(s) for s in act.values()}
    obs_kinds = {observation_kind_of(s) for s in obs.values()}
    shared = all(obs[a] == obs[agents[0]] and act[a] == act[agents[0]] for a in agents)
    distinct: dict[str, list[str]] = {}
    for a in agents:
        distinct.setdefault(f"observations {obs[a]}, actions {act[a]}", []).append(a)
    spaces_text = "; ".join(f"{', '.join(members)}: {text}" for text, members in distinct.items())
    return _Made(base.__name__, (base,), {
        "action_kind": (kinds.pop() if len(kinds) == 1 else "mixed" if kinds <= _MIXABLE
                        else sorted(kinds - _MIXABLE)[0]),
        "observation_kind": obs_kinds.pop() if len(obs_kinds) == 1 else "mixed",
        "shared_spaces": shared, "spaces_text": spaces_text,
        "competitive": len(teams) == 2,
        "team_map": teams if config.teams.strip() else {},
        "agent_names": tuple(agents),
        "metadata": {**metadata, "name": name},
        "_made_by": (_configured, (name, values)), "__module__": __name__,
    })


# -- the plugin ----------------------------------------------------------------------------

@hookimpl
def harness_register(registry) -> None:
    registry.add_task_scheme(f"{PREFIX}MODULE:CALLABLE", "any PettingZoo ParallelEnv",
                             example=EXAMPLE,
                             note="no plugin needed (docs/guide/pettingzoo.md)")


@hookimpl
def harness_resolve_task(name: str, registry):
    """The task class of a ``pettingzoo:MODULE:CALLABLE`` name; None for any other name."""
    return adapter_class(name) if is_adapter_name(name) else None
