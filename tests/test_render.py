"""`harness render`: a recorded run's episode as an animated GIF of the top view, and the
report embedding it."""

from __future__ import annotations

import re

from harness.cli import main
from toy_task import cli_run


def test_render_writes_a_gif_of_the_top_view_that_the_report_embeds(tmp_path, capsys):
    import imageio.v3 as iio

    results = str(tmp_path / "results")
    run_id = cli_run(capsys, "--task", "key_to_door", "--algo", "heuristic", "--variant", "door_opening",
                     "--set", "task.max_steps=120", "--set", "run.eval_episodes=1", "--results", results)

    gif = tmp_path / "out" / "ep.gif"
    assert main(["render", run_id, "--out", str(gif), "--every", "10", "--episodes", "2",
                 "--results", results]) == 0
    printed = capsys.readouterr().out
    frames = iio.imread(gif, index=None)
    assert re.search(rf"{len(frames)} frames \(one every 10 steps\) of 2 episode", printed)
    assert frames.ndim == 4 and frames.shape[0] >= 4 and frames.shape[-1] in (3, 4)
    assert frames.shape[1:3] == (200, 400)  # key_to_door's 10 m x 5 m room at 40 px/m
    assert len({f.tobytes() for f in frames}) > 2  # the robots move
    assert iio.immeta(gif)["duration"] == 1000  # 10 steps a frame at the task's 10 fps

    assert main(["render", run_id, "--every", "40", "--results", results]) == 0
    default = tmp_path / "results" / "runs" / run_id / "episode.gif"
    assert default.is_file()
    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--bootstrap", "200"]) == 0
    page = (tmp_path / "report" / "index.html").read_text()
    assert page.count("data:image/gif;base64,") == 1 and "An episode of the top policy" in page

    assert main(["render", run_id, "--out", str(tmp_path / "x.png"), "--results", results]) == 2
    assert "--out must name a .gif file" in capsys.readouterr().err
    assert main(["render", run_id, "--episodes", "0", "--results", results]) == 2


def test_a_rendered_volleyball_episode_gives_trajectories_heat_maps_and_distance_boxes(
        tmp_path, capsys):
    import json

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

    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--bootstrap", "200"]) == 0
    images = {p.name for p in (tmp_path / "report" / "img").iterdir()}
    assert f"episode_{run_id}_tracks.png" in images
    assert f"episode_{run_id}_heat.png" in images
    assert "box_volleyball_lost_point_distance.png" in images
