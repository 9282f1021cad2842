"""``harness render``: episodes of a recorded run's policy as an animated GIF of the top view.

The frames are the task's own ``render()`` in ``rgb_array`` mode, which draws the
world's top view (:mod:`harness.sim.render`: pure numpy, every backend the same
picture). Drawing is not cheap (a raster of the whole arena), so only every ``every``-th
step becomes a frame: by default enough for about :data:`FRAMES_PER_EPISODE` frames
over the task's episode limit. The GIF plays at the task's ``render_fps`` times the
stride, so it runs at the simulation's own speed. Without ``--out`` it is written to
``<run_dir>/episode.gif``, where ``harness report`` finds and embeds it (for a reference
entry, ``ref:NAME``, to ``<results>/reference/NAME/episode.gif``: ``reference/`` stays as
it is). Beside it,
``episode.json`` holds every robot's position at every step, the world's bounds and,
where the task records them (volleyball's touches and points), its episode events:
the report draws the trajectories over the top view and volleyball's passer and
catcher heat maps from them.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.errors import UsageError
from harness.run.progress import Progress
from harness.run.results import open_store, results_dir, store_of_run, write_json

FRAMES_PER_EPISODE = 150
GIF_NAME = "episode.gif"


@dataclass
class Rendered:
    path: Path
    frames: int
    episodes: int
    every: int
    summaries: list[dict]


def render_run(run_id: str, *, out: str | os.PathLike | None = None, episodes: int = 1,
               every: int | None = None, seed: int | None = None,
               results: str | os.PathLike | None = None, registry=None,
               progress: bool = True) -> Rendered:
    """Play ``episodes`` episodes of ``run_id``'s policy (seeds from the run's
    ``run.eval_seed``, or ``seed``) and write them as one GIF; returns what was written."""
    from harness.run.protocols import load_policy

    if episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {episodes}")
    if every is not None and every < 1:
        raise UsageError(f"--every must be at least 1, got {every}")
    if out is not None and not str(out).lower().endswith(".gif"):
        raise UsageError(f"--out must name a .gif file, not {str(out)!r}")
    if registry is None:
        from harness import plugins

        registry = plugins.get()[1]
    from harness.run import reference

    if reference.is_reference(run_id):  # read in place; the GIF goes to the results directory
        from harness.run.matches import policy_of_run_dir

        entry = reference.resolve(run_id)
        stored = entry.stored()
        algorithm, resolved = policy_of_run_dir(stored.run_dir, registry, config=stored.config,
                                                name=run_id)
        default = results_dir(results) / reference.RESULTS_FOLDER / entry.name / GIF_NAME
    else:
        root = store_of_run(results, run_id)
        with open_store(root) as store:
            algorithm, resolved, stored = load_policy(store, run_id, registry, root)
        default = stored.run_dir / GIF_NAME
    target = Path(out) if out is not None else default
    return render_episodes(algorithm, resolved, target, run_id=run_id, episodes=episodes,
                           every=every, seed=seed, progress=progress)


def render_episodes(algorithm, resolved, target: Path, *, run_id: str, episodes: int = 1,
                    every: int | None = None, seed: int | None = None,
                    progress: bool = True) -> Rendered:
    """Play ``episodes`` episodes of ``algorithm`` on ``resolved``'s task options and write
    the GIF ``target`` and its ``.json`` (see the module docstring)."""
    import imageio.v3 as iio

    from harness.run.evaluation import evaluate

    if "rgb_array" not in resolved.task_cls.metadata.get("render_modes", []):
        raise UsageError(f"task {resolved.task!r} cannot draw itself (no rgb_array render mode)")
    limit = int(getattr(resolved.task_config, "max_steps", 1000))
    stride = every or max(1, math.ceil(limit / FRAMES_PER_EPISODE))
    frames: list[np.ndarray] = []
    tracks: list[list] = []      # per episode: robot positions at every step
    events: list[list] = []      # per episode: the task's episode_events(), where it has them
    bounds: list = []

    def make_env(env_seed):
        env = resolved.make_env(env_seed, render_mode="rgb_array")
        step, reset = env.step, env.reset  # after make_env's own seeding reset: no frame

        # Frames are taken as the episode runs: at reset and every `stride` steps after.
        def stepped(actions):
            result = step(actions)
            env._render_steps += 1
            tracks[-1].append(np.round(env.world.robot_positions(), 3).tolist())
            if env._render_steps % stride == 0 or not env.agents:
                frames.append(np.asarray(env.render()))
            if not env.agents and hasattr(env, "episode_events"):
                events.append(env.episode_events())
            return result

        def restarted(*args, **kwargs):
            result = reset(*args, **kwargs)
            env._render_steps = 0
            frames.append(np.asarray(env.render()))
            tracks.append([np.round(env.world.robot_positions(), 3).tolist()])
            bounds[:] = list(map(float, env.world.bounds))
            return result

        env._render_steps = 0
        env.step, env.reset = stepped, restarted
        return env

    first = resolved.run_config.eval_seed if seed is None else int(seed)
    with Progress(episodes, "render", enabled=progress) as bar:
        # one episode at a time: frames in order, through each copy's own (wrapped) step
        played = evaluate(algorithm, make_env, episodes=episodes, seed=first,
                          on_episode=bar.update, in_flight=1)
    target.parent.mkdir(parents=True, exist_ok=True)
    fps = float(resolved.task_cls.metadata.get("render_fps", 10)) / stride
    iio.imwrite(target, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    # Beside the GIF: what the report draws over the top view (trajectories, heat maps).
    write_json(target.with_suffix(".json"), {
        "run_id": run_id, "task": resolved.task, "bounds": bounds, "first_seed": first,
        "tracks": tracks, "events": events, "summaries": played.episodes})
    return Rendered(target, len(frames), len(played.episodes), stride, played.episodes)
