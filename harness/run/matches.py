"""Head-to-head matches: games of two policies on a competitive task, each recorded."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces

from harness import config as hconfig
from harness.api import Algorithm
from harness.errors import UsageError
from harness.run.progress import Progress
from harness.registry import config_class
from harness.run.results import (check_writable, checkpoint_dir, final_dir, load_run,
                                 open_store, results_dir, store_of_run)
from harness.run.spec import Resolved, RunSpec, resolve
from harness.selfplay import learner_score

FIXED_PLAYERS = ("random", "heuristic")
"""Players named by algorithm instead of by run id; they anchor competitive ratings."""


@dataclass
class MatchResult:
    """The games of one :func:`match`; ``complete`` is False if it was interrupted."""

    task: str
    player_a: str
    player_b: str
    games: list[dict]
    """Per game: ``side_a``, ``winner`` ('a', 'b' or 'draw'), ``score_a``, ``score_b``,
    ``length``, ``seed``, as recorded in the store's matches table."""
    complete: bool = True

    def count(self, winner: str) -> int:
        return sum(1 for g in self.games if g["winner"] == winner)


def run_policy(name: str, store, registry, root: Path) -> tuple[Algorithm, Resolved]:
    """The trained policy of a recorded run (its final policy, else its latest checkpoint),
    or of a reference entry (``ref:NAME``, read in place)."""
    from harness.run import reference

    stored = reference.load_run(store, name, root, note=f": a player is a run id, ref:NAME "
                                                        f"or one of {', '.join(FIXED_PLAYERS)}")
    return policy_of_run_dir(stored.run_dir, registry, config=stored.config, name=name)


def policy_of_run_dir(run_dir: str | os.PathLike, registry, *, config: dict | None = None,
                      name: str | None = None) -> tuple[Algorithm, Resolved]:
    """The trained policy saved in run directory ``run_dir`` (``final/``, else
    ``checkpoints/latest/``), built from its ``config.json`` (or ``config``)."""
    import json

    run_dir = Path(run_dir)
    if config is None:
        config = json.loads((run_dir / "config.json").read_text())
    resolved = resolve(RunSpec.from_config(config), registry)
    algorithm = resolved.algo_cls(resolved.algo_config, resolved.make_env, resolved.seed)
    if resolved.algo_cls.trains:
        saved = [d for d in (final_dir(run_dir), checkpoint_dir(run_dir)) if d.is_dir()]
        if not saved:
            raise UsageError(f"run {name or run_dir.name!r} saved no policy (neither final/ nor "
                             f"checkpoints/latest/ in {run_dir})")
        algorithm.load(str(saved[0]))
    return algorithm, resolved


def load_policy(store, run_id: str, registry, root: Path):
    """(algorithm with the run's policy loaded, the run's Resolved): its final policy, else
    its latest checkpoint; a fixed policy (random, heuristic) needs neither."""
    stored = load_run(store, run_id, root, note=" (pass --results DIR where it was recorded)")
    algorithm, resolved = policy_of_run_dir(stored.run_dir, registry, config=stored.config,
                                            name=run_id)
    return algorithm, resolved, stored


def match(player_a: str, player_b: str, *, games: int, seed: int = 0, task: str | None = None,
          results: str | os.PathLike | None = None, registry=None) -> MatchResult:
    """Play ``games`` games of ``player_a`` against ``player_b`` and record each one.

    A player is a run id (its trained policy, on its run's task options), a reference
    entry ``ref:NAME`` (:mod:`harness.run.reference`: recorded under that name) or
    ``random`` / ``heuristic``. The environment is that of the first run
    among the players (``task`` names it when both are fixed players). Player
    A takes the first team of ``teams()`` in even games and the second in odd
    ones; game ``g`` is reset with seed ``seed + g``. Each game goes into the
    store's matches table as it ends, so an interrupted match (Ctrl-C) keeps
    its games and comes back with ``complete=False``.
    """
    if games < 1:
        raise UsageError(f"--games must be at least 1, got {games}")
    if player_a == player_b:
        raise UsageError(f"a player cannot play itself ({player_a!r}); pick two players")
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    from harness.run.reference import is_reference

    root = results_dir(results)
    named = [n for n in (player_a, player_b) if n not in FIXED_PLAYERS and not is_reference(n)]
    if named:
        store_of_run(results, named[0], note=f"; a player is a run id, ref:NAME or one of "
                                             f"{', '.join(FIXED_PLAYERS)}")
    check_writable(root)

    with open_store(root) as store:
        loaded = {}
        for name in (player_a, player_b):
            if name not in FIXED_PLAYERS:
                loaded[name] = run_policy(name, store, registry, root)
        tasks = {r.task for _, r in loaded.values()}
        if len(tasks) > 1:
            raise UsageError(f"the runs are of different tasks ({', '.join(sorted(tasks))}); "
                             "a match needs one task")
        if task is not None and tasks and task not in tasks:
            raise UsageError(f"--task {task} differs from the runs' task {tasks.pop()}")
        views = {}
        if loaded:
            resolved = next(iter(loaded.values()))[1]
            if len(loaded) == 2:
                resolved, views = _common_task(loaded, player_a, player_b)
        elif task is None:
            raise UsageError("neither player is a run: name the task with --task")
        else:
            resolved = resolve(RunSpec(task=task, algo=FIXED_PLAYERS[0]), registry)
        if not resolved.task_cls.competitive:
            raise UsageError(f"task {resolved.task!r} is not competitive: a match puts two "
                             "teams against each other")
        env = resolved.make_env(seed)
        try:
            players = {}
            for k, name in enumerate((player_a, player_b)):
                if name in loaded:
                    players[name] = views.get(name) or loaded[name][0]
                    continue
                cls = registry.algorithm(name)
                config = hconfig.build(config_class(cls), {}, name)
                why = cls.supports(resolved.task_cls, resolved.task_config, config)
                if why:
                    raise UsageError(why)
                players[name] = cls(config, resolved.make_env, seed + k)
            out = MatchResult(resolved.task, player_a, player_b, [])
            teams = env.teams()
            sides = list(teams)
            bar = Progress(games, f"match {player_a} vs {player_b}", unit="game")
            try:
                for g in range(games):
                    side_a, side_b = (sides[0], sides[1]) if g % 2 == 0 else (sides[1], sides[0])
                    observations, _ = env.reset(seed=seed + g)
                    while env.agents:
                        actions = {}
                        for name, side in ((player_a, side_a), (player_b, side_b)):
                            own = {a: observations[a] for a in teams[side] if a in env.agents}
                            if own:
                                actions.update(players[name].act(env, own))
                        observations, *_ = env.step(actions)
                    summary = env.episode_summary()
                    score = learner_score(summary, sides, side_a)
                    game = {"side_a": side_a,
                            "winner": {1.0: "a", 0.0: "b"}.get(score, "draw"),
                            "score_a": float(summary.get(f"score_{side_a}", score)),
                            "score_b": float(summary.get(f"score_{side_b}", 1.0 - score)),
                            "length": int(summary.get("length", 0)), "seed": seed + g}
                    store.add_match(task=resolved.task, player_a=player_a, player_b=player_b,
                                    **game)
                    out.games.append(game)
                    bar.update(g + 1)
            except KeyboardInterrupt:
                out.complete = False
            finally:
                bar.close()
            return out
        finally:
            env.close()


def _spaces(resolved):
    """(observation space, action space) of the first agent of ``resolved``'s task."""
    env = resolved.make_env(0)
    try:
        agent = env.possible_agents[0]
        return env.observation_space(agent), env.action_space(agent)
    finally:
        env.close()


class _Viewed:
    """A player acting through :func:`prefix_view` (what a match loop calls)."""

    def __init__(self, act):
        self.act = act


def _common_task(loaded: dict, player_a: str, player_b: str):
    """(the Resolved whose task two runs play on, {player: _Viewed}): the first run's task
    where both see the same observation; where they differ only in what the task appends to
    the observation (volleyball's IR sensors), the task of the one that sees more, the other
    acting on the part it knows. Any other difference of spaces is a usage error."""
    (pol_a, res_a), (pol_b, res_b) = loaded[player_a], loaded[player_b]
    (obs_a, act_a), (obs_b, act_b) = _spaces(res_a), _spaces(res_b)
    if obs_a == obs_b and act_a == act_b:
        return res_a, {}
    why = UsageError(f"runs {player_a!r} and {player_b!r} were trained with task options that "
                     "give different observation or action spaces")
    if act_a != act_b:
        raise why
    for (pol, res, name), host in (((pol_b, res_b, player_b), res_a),
                                   ((pol_a, res_a, player_a), res_b)):
        try:
            return host, {name: _Viewed(prefix_view(pol, res, host, name))}
        except UsageError:
            continue
    raise why


SAME_VALUES_SEED = 424242
"""Reset seed (and action seed) of :func:`_same_first_values`' check episode."""


def _same_first_values(trained, resolved, n: int, steps: int = 8) -> bool:
    """Whether every agent's first ``n`` observation values on the task of ``resolved`` are
    those it would see on the task of ``trained`` (``n`` values), over the first ``steps``
    steps of one episode played alike on both (the same reset seed and random actions). A
    policy trained without the appended part sees exactly it; one trained with some of it
    (6 IR rays read against 20, say) does not: the values after the common part differ."""
    envs = [trained.make_env(0), resolved.make_env(0)]
    try:
        obs = [env.reset(seed=SAME_VALUES_SEED)[0] for env in envs]
        space = envs[1].action_space(envs[1].possible_agents[0])
        space.seed(SAME_VALUES_SEED)
        for _ in range(steps + 1):
            if set(obs[0]) != set(obs[1]) or not all(
                    np.allclose(np.asarray(obs[0][a], float),
                                np.asarray(obs[1][a], float)[:n]) for a in obs[0]):
                return False
            if not obs[1]:
                break
            actions = {a: space.sample() for a in obs[1]}
            obs = [env.step(actions)[0] for env in envs]
        return True
    finally:
        for env in envs:
            env.close()


def prefix_view(policy, trained, resolved, source: str):
    """How ``policy`` (trained on ``trained``, a Resolved) acts on the task of ``resolved``:
    ``policy.act`` where the observation spaces are the same; where ``resolved``'s options
    differ only in what the task appends to each observation
    (``Task.appended_observation_options``: volleyball's IR sensors), the policy acting on
    the first part of each observation, the part it was trained on (``act.prefix`` values):
    a Sim. 1 expert recording demonstrations for a Sim. 2 learner, or playing one. Any other
    change of the observation space is refused: the policy could not read it; so is a policy
    that has some of the appended part itself (6 IR rays against 20: the first values it would
    read hold other rays), checked on a short episode played on both tasks."""
    theirs, mine = _spaces(trained)[0], _spaces(resolved)[0]
    if theirs == mine:
        return policy.act
    appended = tuple(getattr(resolved.task_cls, "appended_observation_options", ()))
    a, b = dataclasses.asdict(trained.task_config), dataclasses.asdict(resolved.task_config)
    changed = sorted(k for k in b if a.get(k) != b[k] and k in appended)
    flat = all(isinstance(s, spaces.Box) and len(s.shape) == 1 for s in (theirs, mine))
    if not (changed and flat and theirs.shape[0] < mine.shape[0]):
        raise UsageError(f"{source} was trained on observations {theirs}; these options make "
                         f"them {mine}, which it cannot read (only options that append to the "
                         f"observation may change: {', '.join(appended) or 'none on this task'})")
    n = theirs.shape[0]
    if not _same_first_values(trained, resolved, n):
        raise UsageError(f"{source} reads {n} values of each observation, but the first {n} "
                         f"with these options are not the ones it was trained on (it has some "
                         f"of what {', '.join(changed)} append{'s' if len(changed) == 1 else ''}, "
                         "laid out otherwise): it cannot read them")

    def act(env, observations):
        return policy.act(env, {k: np.asarray(o)[:n] for k, o in observations.items()})
    act.prefix = n
    return act
