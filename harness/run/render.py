"""``harness render``: episodes of a recorded run's policy as an animated GIF of the top view.

Each frame is the task's own ``render()`` in ``rgb_array`` mode, the world's top view
(:mod:`harness.sim.render`: pure numpy, every backend the same picture), with two bands
drawn around it so that the GIF reads without the source: above, the step counter (step
of the episode's limit, seconds of simulated time, how many times real time the GIF
plays) and the task's own progress lines (``render_status()``: volleyball's score and
touches, key_to_door's door and food, collective_transport's food in the nest); below,
a legend of what the colours are (``render_legend()``). A task without those two methods
gets the step counter alone.

The pace is even whatever the episode's length: every frame shows for :data:`FRAME_MS`
(an episode's last frame for :data:`END_MS`, so its outcome can be read), and one frame
is taken every ``stride`` env steps, ``stride`` the smallest power of two that keeps an
episode at :data:`MAX_FRAMES` frames or fewer (its last step always among them): an
episode of up to 159 steps plays every step, at real time for a task of 0.1 s steps;
key_to_door's 4000-step limit every 32nd step, 126 frames, 13 s of GIF at 32 times
real time. The stride is found as the episode runs: frames are taken at the multiples of
the current stride, and when an episode's frames would pass :data:`MAX_FRAMES`, every
other one is dropped and the stride doubles, so a long episode is drawn about
``MAX_FRAMES * (1 + log2(length / MAX_FRAMES) / 2)`` times and never holds more than
:data:`MAX_FRAMES` frames. One stride serves the whole GIF (the largest an episode
needed), so every episode plays at one speed. ``--every K`` fixes the stride at K
instead, frames then unbounded. Drawing reads the episode's state and nothing else: the
episodes, their random draws and their results are those of an evaluation.

Without ``--out`` the GIF is written to ``<run_dir>/episode.gif``, where ``harness
report`` finds and embeds it (for a reference entry, ``ref:NAME``, to
``<results>/reference/NAME/episode.gif``: ``reference/`` stays as it is). Beside it,
``episode.json`` holds every robot's position at every step, the world's bounds, where
the top view lies in a frame (``view``: top, left, height, width in pixels) and, where
the task records them (volleyball's touches and points), its episode events: the report
draws the trajectories over the top view and volleyball's passer and catcher heat maps
from them.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.errors import UsageError
from harness.run.evaluation import eval_seed_of
from harness.run.progress import Progress
from harness.run.results import open_store, results_dir, store_of_run, write_json

FRAME_MS = 100
"""How long every frame shows: 10 frames a second."""
END_MS = 1000
"""How long an episode's last frame shows."""
MAX_FRAMES = 160
"""Frames of one episode at most (16 s of GIF) unless ``--every`` fixes the stride."""
GIF_NAME = "episode.gif"
SEPARATOR = "  ·  "
"""Between the parts of a header line; a line too wide for the frame breaks there first."""

PANEL = (255, 255, 255)
INK = (30, 30, 30)
RULE = (150, 150, 150)


@dataclass
class Rendered:
    path: Path
    frames: int
    episodes: int
    every: int
    summaries: list[dict]


@dataclass
class _Shot:
    step: int
    last: bool
    image: np.ndarray
    status: list[str]


@dataclass
class Sampler:
    """The frames kept of one episode: at the multiples of ``stride`` and its last step;
    past ``limit`` frames, every other one goes and the stride doubles (module docstring).
    ``limit`` None: the stride stays (``--every``)."""

    stride: int = 1
    limit: int | None = MAX_FRAMES
    shots: list[_Shot] = field(default_factory=list)

    def wants(self, step: int, last: bool) -> bool:
        return last or step % self.stride == 0

    def add(self, step: int, last: bool, image: np.ndarray, status: list[str]) -> None:
        self.shots.append(_Shot(step, last, image, status))
        while self.limit is not None and len(self.shots) > self.limit:
            self.stride *= 2
            self.thin(self.stride)

    def thin(self, stride: int) -> None:
        self.shots = [s for s in self.shots if s.last or s.step % stride == 0]


def render_run(run_id: str, *, out: str | os.PathLike | None = None, episodes: int = 1,
               every: int | None = None, seed: int | None = None,
               results: str | os.PathLike | None = None, registry=None,
               progress: bool = True) -> Rendered:
    """Play ``episodes`` episodes of ``run_id``'s policy (seeds from the run's
    ``run.eval_seed``, or ``seed``) and write them as one GIF; returns what was written."""
    from harness.run.matches import load_policy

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
    config = resolved.task_config
    limit = getattr(config, "max_steps", None)
    dt = getattr(config, "dt", None)
    played_episodes: list[Sampler] = []
    tracks: list[list] = []      # per episode: robot positions at every step
    events: list[list] = []      # per episode: the task's episode_events(), where it has them
    bounds: list = []
    legend: list = []

    def make_env(env_seed):
        env = resolved.make_env(env_seed, render_mode="rgb_array")
        step, reset = env.step, env.reset  # after make_env's own seeding reset: no frame

        def shoot(last: bool) -> None:
            sampler = played_episodes[-1]
            if sampler.wants(env._render_steps, last):
                sampler.add(env._render_steps, last, np.asarray(env.render()), _status(env))

        def stepped(actions):
            result = step(actions)
            env._render_steps += 1
            tracks[-1].append(np.round(env.world.robot_positions(), 3).tolist())
            shoot(not env.agents)
            if not env.agents and hasattr(env, "episode_events"):
                events.append(env.episode_events())
            return result

        def restarted(*args, **kwargs):
            result = reset(*args, **kwargs)
            env._render_steps = 0
            played_episodes.append(Sampler(every or 1, None if every else MAX_FRAMES))
            shoot(False)
            tracks.append([np.round(env.world.robot_positions(), 3).tolist()])
            bounds[:] = list(map(float, env.world.bounds))
            if not legend and hasattr(env, "render_legend"):
                legend.extend(env.render_legend())
            return result

        env._render_steps = 0
        env.step, env.reset = stepped, restarted
        return env

    first = eval_seed_of(resolved) if seed is None else int(seed)
    with Progress(episodes, "render", enabled=progress) as bar:
        # one episode at a time: frames in order, through each copy's own (wrapped) step
        played = evaluate(algorithm, make_env, episodes=episodes, seed=first,
                          on_episode=bar.update, in_flight=1)
    # One stride for the whole GIF: every episode at the speed of the longest.
    stride = max(s.stride for s in played_episodes)
    for sampler in played_episodes:
        sampler.thin(stride)
    headers = [[_counter(shot.step, limit, dt, stride, k, len(played_episodes)), *shot.status]
               for k, sampler in enumerate(played_episodes) for shot in sampler.shots]
    shots = [shot for sampler in played_episodes for shot in sampler.shots]
    layout = Layout.fit(shots[0].image.shape, headers, legend)
    durations = [END_MS if shot.last else FRAME_MS for shot in shots]
    frames = []
    for shot, header in zip(shots, headers):
        frames.append(layout.draw(shot.image, header))
        shot.image = None   # a long collective_transport episode holds 160 of 1 MB each
    target.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(target, frames, extension=".gif", duration=durations, loop=0)
    # Beside the GIF: what the report draws over the top view (trajectories, heat maps).
    write_json(target.with_suffix(".json"), {
        "run_id": run_id, "task": resolved.task, "bounds": bounds, "first_seed": first,
        "view": list(layout.view), "stride": stride, "frame_ms": FRAME_MS,
        "tracks": tracks, "events": events, "summaries": played.episodes})
    return Rendered(target, len(frames), len(played.episodes), stride, played.episodes)


def _status(env) -> list[str]:
    """The task's progress lines (``render_status()``) now, or none."""
    status = getattr(env, "render_status", None)
    return [str(line) for line in status()] if status is not None else []


def _counter(step: int, limit, dt, stride: int, episode: int, episodes: int) -> str:
    """The header's first line: where in the episode the frame is and how fast it plays."""
    parts = [f"episode {episode + 1}/{episodes}"] if episodes > 1 else []
    parts.append(f"step {step}" + (f"/{limit}" if limit else ""))
    if dt:
        parts.append(f"t = {step * dt:.1f} s")
        speed = stride * dt * 1000.0 / FRAME_MS
        parts.append("real time" if abs(speed - 1) < 1e-9 else f"{speed:g}x real time")
    else:
        parts.append(f"{stride} step{'s' if stride > 1 else ''} a frame")
    return SEPARATOR.join(parts)


# --- the bands around the top view ----------------------------------------------------

@functools.lru_cache(maxsize=8)
def _font(px: int):
    """DejaVu Sans (matplotlib ships it: the same letters on every machine) at ``px``."""
    from PIL import ImageFont

    try:
        import matplotlib

        return ImageFont.truetype(
            str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), px)
    except (ImportError, OSError):
        return ImageFont.load_default(size=px)


def _wrap(text: str, font, width: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` pixels: between its
    :data:`SEPARATOR`-joined parts where it can, else between words."""
    def pack(pieces: list[str], glue: str) -> list[str]:
        lines: list[str] = []
        for piece in pieces:
            if lines and font.getlength(lines[-1] + glue + piece) <= width:
                lines[-1] += glue + piece
            else:
                lines.append(piece)
        return lines

    parts = pack(text.split(SEPARATOR), SEPARATOR)
    return [row for part in parts for row in
            (pack(part.split(" "), " ") if font.getlength(part) > width else [part])] or [""]


def draw_text(draw, xy, text: str, font) -> None:
    """Every word in the bands goes through here (a test reads what a frame says)."""
    draw.text(xy, text, fill=INK, font=font)


@dataclass
class Layout:
    """Where the header, the top view and the legend lie in a frame; the same for every
    frame of a GIF (its bands as tall as the frame that needs the most lines)."""

    width: int
    height: int
    view: tuple[int, int, int, int]        # top, left, height, width of the top view
    font_px: int
    header_lines: int
    legend: list                           # (label, colour, dot colour or None, x, y)

    @classmethod
    def fit(cls, shape, headers: list[list[str]], legend) -> Layout:
        h, w = shape[:2]
        px = int(min(15, max(11, round(w / 36))))
        font, pad = _font(px), max(3, px // 3)
        line = px + pad
        width = max(w, 320)   # a narrow view still gets legible bands
        lines = max((len([row for text in header for row in _wrap(text, font, width - 2 * pad)])
                     for header in headers), default=1)
        top = pad + lines * line + pad
        placed, x, y = [], pad, top + h + pad
        for entry in legend:
            label, colour, dot = (*entry, None)[:3]
            span = px + pad + font.getlength(label) + 2 * pad
            if x > pad and x + span > width:
                x, y = pad, y + line
            placed.append((label, tuple(colour), None if dot is None else tuple(dot), x, y))
            x += span
        height = (y + line + pad) if legend else top + h
        return cls(width, height, (top, (width - w) // 2, h, w), px, lines, placed)

    def draw(self, image: np.ndarray, header: list[str]) -> np.ndarray:
        from PIL import Image, ImageDraw

        top, left, h, w = self.view
        canvas = Image.new("RGB", (self.width, self.height), PANEL)
        canvas.paste(Image.fromarray(np.ascontiguousarray(image[..., :3])), (left, top))
        draw = ImageDraw.Draw(canvas)
        font, px = _font(self.font_px), self.font_px
        pad = max(3, px // 3)
        y = pad
        for text in header:
            for row in _wrap(text, font, self.width - 2 * pad):
                draw_text(draw, (pad, y), row, font)
                y += px + pad
        draw.line([(0, top - 1), (self.width, top - 1)], fill=RULE)
        if self.legend:
            draw.line([(0, top + h), (self.width, top + h)], fill=RULE)
        for label, colour, dot, x, y in self.legend:
            draw.rectangle([x, y, x + px, y + px], fill=colour, outline=RULE)
            if dot is not None:
                r = px / 4
                draw.ellipse([x + px / 2 - r, y + px / 2 - r, x + px / 2 + r, y + px / 2 + r],
                             fill=dot)
            draw_text(draw, (x + px + pad, y), label, font)
        return np.asarray(canvas)
