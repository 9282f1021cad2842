"""`harness render`: a recorded run's episode as an animated GIF of the top view, with a
step counter, the task's progress and a legend drawn around it, at an even pace; and the
report embedding it."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

import tasks.collective_transport as collective_transport
import tasks.key_to_door as key_to_door
import tasks.volleyball as volleyball
from harness.cli import main
from harness.run import render
from toy_task import cli_run


@pytest.fixture
def said(monkeypatch):
    """Every piece of text drawn into the GIF's bands, in order."""
    texts: list[str] = []
    original = render.draw_text

    def draw_text(draw, xy, text, font):
        texts.append(text)
        original(draw, xy, text, font)

    monkeypatch.setattr(render, "draw_text", draw_text)
    return texts


def _durations(gif) -> list[int]:
    from PIL import Image, ImageSequence

    with Image.open(gif) as image:
        return [frame.info["duration"] for frame in ImageSequence.Iterator(image)]


def test_render_writes_a_gif_of_the_top_view_that_the_report_embeds(tmp_path, capsys, said):
    import imageio.v3 as iio

    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "heuristic", "--variant", "door_opening",
                     "--set", "task.max_steps=120", "--set", "run.eval_episodes=1",
                     "--set", "run.eval_seed=10000",   # layouts the heuristic opens in 120 steps
                     "--results", results)

    gif = tmp_path / "out" / "ep.gif"
    assert main(["render", run_id, "--out", str(gif), "--every", "10", "--episodes", "2",
                 "--results", results]) == 0
    printed = capsys.readouterr().out
    frames = iio.imread(gif, index=None)
    assert re.search(rf"{len(frames)} frames \(one every 10 steps\) of 2 episode", printed)
    assert frames.ndim == 4 and frames.shape[0] >= 4 and frames.shape[-1] in (3, 4)
    recorded = json.loads(gif.with_suffix(".json").read_text())
    top, left, height, width = recorded["view"]
    assert (height, width) == (200, 400)  # key_to_door's 10 m x 5 m room at 40 px/m
    assert frames.shape[1] > top + height and top > 0   # a header above, a legend below
    assert len({f.tobytes() for f in frames}) > 2  # the robots move
    # 10 steps a frame, every frame 100 ms (10x real time); each episode's last held 1 s
    durations = _durations(gif)
    assert durations.count(render.END_MS) == 2 and set(durations) == {render.FRAME_MS,
                                                                      render.END_MS}
    assert durations[-1] == render.END_MS
    assert "episode 1/2  ·  step 0/120  ·  t = 0.0 s  ·  10x real time" in said
    assert "door closed: 0 of 5 robots on the button" in said
    assert said.count("ended: the door is open (success)") == 2
    for label in ("robot (dot: heading)", "food", "nest", "button (5 robots open the door)",
                  "door (closed)", "goal", "wall"):
        assert label in said

    # Without --every: an episode this short plays every step, at real time.
    said.clear()
    assert main(["render", run_id, "--results", results]) == 0
    length = int(re.search(r"lengths (\d+)", capsys.readouterr().out).group(1))
    default = tmp_path / "results" / "runs" / run_id / "episode.gif"
    assert len(_durations(default)) == length + 1 < render.MAX_FRAMES
    assert f"step {length}/120  ·  t = {length / 10:.1f} s  ·  real time" in said
    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--bootstrap", "200"]) == 0
    page = (tmp_path / "report" / "index.html").read_text()
    assert page.count("data:image/gif;base64,") == 1 and "An episode of the top policy" in page

    assert main(["render", run_id, "--out", str(tmp_path / "x.png"), "--results", results]) == 2
    assert "--out must name a .gif file" in capsys.readouterr().err
    assert main(["render", run_id, "--episodes", "0", "--results", results]) == 2


def test_a_long_episode_keeps_an_even_pace_in_a_bounded_number_of_frames(tmp_path, capsys):
    """1000 steps of random play (the door never opens): a power-of-two stride that keeps the
    episode within MAX_FRAMES frames but above half of it, the last step among them."""
    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "random", "--variant",
                     "door_opening", "--set", "task.max_steps=1000", "--set",
                     "run.eval_episodes=1", "--results", results)
    gif = tmp_path / "long.gif"
    assert main(["render", run_id, "--out", str(gif), "--results", results]) == 0
    assert "lengths 1000" in capsys.readouterr().out
    stride = json.loads(gif.with_suffix(".json").read_text())["stride"]
    durations = _durations(gif)
    assert stride == 8 and len(durations) == 1000 // 8 + 1   # steps 0, 8, ..., 1000
    assert render.MAX_FRAMES / 2 < len(durations) <= render.MAX_FRAMES
    assert durations == [render.FRAME_MS] * (len(durations) - 1) + [render.END_MS]


@pytest.mark.parametrize("length", [0, 1, 47, 158, 159, 160, 161, 319, 320, 4000, 100_000])
def test_the_sampler_keeps_evenly_spaced_frames_within_bounds(length):
    sampler, drawn = render.Sampler(), 0
    for step in range(length + 1):
        if sampler.wants(step, step == length):
            drawn += 1
            sampler.add(step, step == length, np.zeros((1, 1, 3), np.uint8), [])
    steps = [shot.step for shot in sampler.shots]
    stride = sampler.stride
    assert steps[0] == 0 and steps[-1] == length and sampler.shots[-1].last
    assert len(steps) <= render.MAX_FRAMES and stride & (stride - 1) == 0   # a power of two
    assert steps[:-1] == list(range(0, length, stride))                     # evenly spaced
    if length + 1 <= render.MAX_FRAMES:
        assert stride == 1 and len(steps) == length + 1                     # every step
    else:
        assert len(steps) > render.MAX_FRAMES / 2                           # not a slide show
        # drawn about MAX_FRAMES * (1 + log2(length / MAX_FRAMES) / 2) times
        assert drawn <= render.MAX_FRAMES * (2 + math.log2(length / render.MAX_FRAMES) / 2)


SMALL = {collective_transport: {"n_robots": 6, "camera_width": 16, "camera_height": 16,
                                "failed_robots": 1, "fail_at": 5}}


@pytest.mark.parametrize("module, variant", [(key_to_door, "full"), (key_to_door, "transport"),
                                             (volleyball, "point"),
                                             (collective_transport, "obstacles")])
def test_the_legend_names_the_colours_the_top_view_draws(module, variant):
    env = module.parallel_env(render_mode="rgb_array", variant=variant,
                              config=SMALL.get(module, {}))
    env.reset(seed=3)
    image = env.render().reshape(-1, 3)
    drawn = {tuple(int(v) for v in c) for c in np.unique(image, axis=0)}
    legend = env.render_legend()
    assert len({entry[0] for entry in legend}) == len(legend) >= 3
    for label, colour, *dot in legend:
        if label.startswith("ball"):
            continue   # its colour follows its height (below)
        assert tuple(colour) in drawn, label
        assert not dot or tuple(dot[0]) in drawn, label
    if module is volleyball:
        (low,), (high,) = ([c for label, c, *_ in legend if label == name]
                           for name in ("ball, low", "ball, high"))
        ball = env.ball_colour(env.world.ball_state()[0][2])
        assert ball in drawn and all(a <= b <= c for a, b, c in zip(low, ball, high))
    env.close()


@pytest.mark.parametrize("module", [key_to_door, volleyball, collective_transport])
def test_drawing_and_the_status_lines_change_nothing_in_the_episode(module):
    """The same seeded episode, once drawn with its status read every step and once not:
    the same observations, rewards and summary."""
    def play(draw: bool):
        env = module.parallel_env(render_mode="rgb_array" if draw else None,
                                  config={**SMALL.get(module, {}), "max_steps": 25})
        obs, _ = env.reset(seed=5)
        rng, seen, lines = np.random.default_rng(0), [], []
        while env.agents:
            if draw:
                env.render()
                lines.append(env.render_status())
            actions = {a: _action(env.action_space(a), rng) for a in env.agents}
            obs, rewards, *_ = env.step(actions)
            seen.append((json.dumps({a: np.asarray(o if not isinstance(o, dict) else o["sensors"])
                                     .tolist() for a, o in obs.items()}), rewards))
        if draw:
            lines.append(env.render_status())
        summary = env.episode_summary()
        env.close()
        return seen, summary, lines

    plain, plain_summary, _ = play(False)
    drawn, drawn_summary, lines = play(True)
    assert drawn == plain and json.dumps(drawn_summary) == json.dumps(plain_summary)
    assert lines[-1][-1].startswith(("ended:", "point to")) and all(
        isinstance(t, str) and t for status in lines for t in status)


def _action(space, rng):
    if hasattr(space, "nvec"):
        return rng.integers(space.nvec)
    return int(rng.integers(space.n))


def test_a_rendered_volleyball_episode_gives_trajectories_heat_maps_and_distance_boxes(
        tmp_path, capsys, said):
    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "volleyball", "--algo", "heuristic", "--set", "run.eval_episodes=3",
                     "--results", results)
    assert main(["render", run_id, "--episodes", "2", "--every", "50", "--results",
                 results]) == 0
    recorded = json.loads((tmp_path / "results" / "runs" / run_id / "episode.json").read_text())
    assert recorded["bounds"] == [0.0, 0.0, 20.0, 10.0] and len(recorded["tracks"]) == 2
    lengths = [s["length"] for s in recorded["summaries"]]
    assert [len(t) - 1 for t in recorded["tracks"]] == lengths  # a position every step
    assert all(len(step) == 4 for t in recorded["tracks"] for step in t)  # 2 v 2
    roles = {e.get("role") for episode in recorded["events"] for e in episode}
    assert {"passer", "catcher"} <= roles  # the scripted team passes
    # the header tells the point: where the ball dropped, the touches, how it ended
    text = " ".join(said)
    assert re.search(r"dropped over (blue|purple)'s half  ·  touches blue \d+, purple \d+", text)
    ends = re.findall(r"point to (?:blue|purple): (?:the ball landed on (?:blue|purple)'s side|"
                      r"double hit by (?:blue|purple))|ended: time out", text)
    assert len(ends) == 2 and "score blue 0 - 0 purple  ·  one point an episode" in text
    assert {"blue team (dot: heading)", "purple team", "ball, low", "ball, high"} <= set(said)

    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--bootstrap", "200"]) == 0
    images = {p.name for p in (tmp_path / "report" / "img").iterdir()}
    assert f"episode_{run_id}_tracks.png" in images
    assert f"episode_{run_id}_heat.png" in images
    assert "box_volleyball_lost_point_distance.png" in images
