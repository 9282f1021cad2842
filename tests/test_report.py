"""The report (leaderboard/page.py) and its statistics (leaderboard/stats.py): intervals,
escaping of every string that comes from a run, and the page as a browser shows it."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from harness.api import Metric
from leaderboard import stats
from leaderboard.page import TaskInfo, build_report, ranked_settings, smooth, win_rate_matrix
from leaderboard.store import Store

KEY_TO_DOOR = TaskInfo("key_to_door", (Metric("success", True, "success rate"),
                                      Metric("length", False, "episode length")))
TUG = TaskInfo("toy_tug", (), competitive=True, default_setting=("default", "-"))


# --- statistics -------------------------------------------------------------------

def test_iqm_cuts_a_quarter_from_each_end():
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx(np.mean([3, 4, 5, 6]))
    assert stats.iqm([5.0]) == 5.0 and math.isnan(stats.iqm([]))
    scipy = pytest.importorskip("scipy.stats")
    x = np.random.default_rng(1).normal(size=37)
    assert stats.iqm(x) == pytest.approx(scipy.trim_mean(x, 0.25))


def _rliable_reference(scores, statistic, reps, level, seed):
    """rliable's stratified bootstrap written the plain way (one task: draw the runs with
    replacement), statistic by statistic, to check the vectorised one against."""
    scipy = pytest.importorskip("scipy.stats")
    fns = {"mean": lambda x: np.mean(np.mean(x, axis=0)),
           "median": lambda x: np.median(np.mean(x, axis=0)),
           "iqm": lambda x: scipy.trim_mean(x, proportiontocut=0.25, axis=None)}
    scores = np.asarray(scores, float)
    rng = np.random.default_rng(seed)
    values = [fns[statistic](scores[rng.integers(0, len(scores), len(scores))])
              for _ in range(reps)]
    return fns[statistic](scores), np.percentile(values, [(1 - level) * 50, 100 - (1 - level) * 50])


def test_point_estimates_are_rliables_of_the_per_run_means():
    scipy = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(3)
    runs = [rng.normal(50 + 3 * k, 4.0, 8) for k in range(5)]   # five seeds x 8 episodes
    per_run = np.array([r.mean() for r in runs])
    agg = stats.aggregate(runs, reps=4000)
    # the IQM is the 25 %-trimmed mean of the five per-run means, not of the 40 episodes
    assert agg.iqm.value == pytest.approx(scipy.trim_mean(per_run, 0.25))
    assert agg.iqm.value == pytest.approx(np.mean(np.sort(per_run)[1:4]))
    assert agg.iqm.value != pytest.approx(stats.iqm(np.concatenate(runs)))
    assert agg.mean.value == pytest.approx(per_run.mean())
    assert agg.run_scores == pytest.approx(tuple(per_run)) and agg.n_seeds == 5 and agg.n_scores == 40
    matrix = per_run[:, None]
    assert stats.aggregate_median(matrix) == pytest.approx(per_run.mean())  # one task: the mean
    assert stats.aggregate_optimality_gap(np.array([[0.5], [1.5], [0.8]])) == pytest.approx(
        1 - np.mean([0.5, 1.0, 0.8]))
    for name in ("mean", "iqm", "median"):
        value, (low, high) = _rliable_reference(matrix, name, 4000, 0.95, seed=11)
        assert stats.STATISTICS[name](matrix) == pytest.approx(value)
        got = stats.stratified_bootstrap(matrix, name, reps=4000, seed=11)
        spread = high - low
        # another random stream of the same bootstrap: the ends agree within its noise
        assert abs(got[0] - low) < 0.1 * spread and abs(got[1] - high) < 0.1 * spread


def test_bootstrap_intervals_hold_the_estimate_shrink_with_runs_and_repeat():
    rng = np.random.default_rng(0)
    few = [rng.normal(1.0, 1.0, 5) for _ in range(4)]
    many = [rng.normal(1.0, 1.0, 5) for _ in range(60)]
    a, b = stats.aggregate(few, reps=3000), stats.aggregate(many, reps=3000)
    for agg in (a, b):
        assert agg.mean.low < agg.mean.value < agg.mean.high
        assert agg.iqm.low < agg.iqm.value < agg.iqm.high
    assert (b.mean.high - b.mean.low) < (a.mean.high - a.mean.low) / 2
    assert 0.7 < b.mean.value < 1.3 and b.n_seeds == 60 and b.n_scores == 300
    assert stats.aggregate(few, reps=3000) == a  # seeded
    assert stats.aggregate(few, reps=3000, seed=5) != a


def test_runs_that_scored_alike_get_no_spread_and_one_run_no_interval():
    # a deterministic policy on the same layouts on every seed: no fake spread across seeds
    same = stats.aggregate([[3.0, 5.0, 7.0]] * 3, reps=500)
    assert same.mean.as_dict() == {"value": 5.0, "low": 5.0, "high": 5.0}
    one = stats.aggregate([[1.0, 2.0, 9.0]], reps=500)
    assert one.iqm.low == one.iqm.high == one.iqm.value == 4.0
    # the spread of one policy's own episodes has its own name and function
    own = stats.episode_interval([1.0, 2.0, 9.0, 4.0, 3.0], reps=500)
    assert own.low < own.value < own.high and own.value == pytest.approx(3.8)


def test_a_seed_far_from_the_others_widens_the_interval_of_the_mean_more_than_the_iqm():
    seeds = [np.full(10, 1.0 + 0.01 * k) for k in range(11)] + [np.full(10, 50.0)]
    agg = stats.aggregate(seeds, reps=5000)
    assert agg.iqm.value == pytest.approx(1.055, abs=0.01)
    assert agg.mean.value == pytest.approx(5.13, abs=0.1)
    assert agg.mean.high - agg.mean.low > 3 * (agg.iqm.high - agg.iqm.low)


def test_aggregate_drops_non_finite_scores_and_ragged_runs_work():
    agg = stats.aggregate([[1.0, math.nan, 3.0], [2.0], [math.inf]], reps=500)
    assert agg.n_seeds == 2 and agg.n_scores == 3 and agg.mean.value == pytest.approx(2.0)
    assert agg.mean.low >= 2.0 and agg.mean.high <= 2.0   # both runs' means are 2
    assert stats.aggregate([[math.nan]]) is None
    one = stats.aggregate([[4.0]])
    assert one.mean.as_dict() == {"value": 4.0, "low": 4.0, "high": 4.0}
    with pytest.raises(ValueError, match="level"):
        stats.aggregate([[1.0]], level=1.5)


def test_smoothing_and_win_rates():
    assert smooth(np.array([0.0, 2.0, 4.0, 6.0]), 2).tolist() == [0.0, 1.0, 3.0, 5.0]
    players, rate, count = win_rate_matrix([("a", "b", 1.0), ("a", "b", 0.5), ("b", "c", 0.0)])
    assert players == ["a", "b", "c"]
    assert rate[0, 1] == 0.75 and rate[1, 0] == 0.25 and rate[2, 1] == 1.0
    assert count[0, 1] == 2 and math.isnan(rate[0, 2])


# --- the report, built from a real store -----------------------------------------------

def _run(store, run_id, algo, seed, *, variant="full", reward="sparse", task="key_to_door",
         run_dir=None, config_extra=None):
    sections = {"task": {"reward": reward, **(config_extra or {})}}
    store.create_run(run_id, task=task, algo=algo, backend="pymunk", variant=variant, seed=seed,
                     config={"sections": sections}, run_dir=run_dir, steps_budget=1000)
    store.set_status(run_id, "finished", steps_done=1000 if algo not in ("random", "heuristic")
                     else 0)


def _episodes(success_rate: float, length: float, n: int = 6) -> list[dict]:
    return [{"success": float(i < success_rate * n), "length": length + 7 * i} for i in range(n)]


@pytest.fixture
def store(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        for seed in range(3):
            run_id = f"ppo{seed}"
            _run(store, run_id, "ppo", seed)
            store.add_metrics_many(run_id, [(s, key, value)
                                            for s in range(0, 1000, 20)
                                            for key, value in (("success", s / 1000 + 0.05 * seed),
                                                               ("length", 300 - s / 5))])
            store.add_evaluation(run_id, _episodes(0.5 + 0.1 * seed, 100))
        _run(store, "rnd", "random", 0)
        store.add_evaluation("rnd", _episodes(0.0, 300))
        _run(store, "heur", "heuristic", 0)
        store.add_evaluation("heur", _episodes(1.0, 60))
        _run(store, "lossy", "ppo", 0, variant="door_opening", reward="opendoor")
        store.add_metrics_many("lossy", [(s, "loss", 1.0 / (s + 1)) for s in range(0, 500, 50)])
        store.add_evaluation("lossy", _episodes(0.0, 300))
        for n in (4, 9, 18):
            store.add_evaluation("ppo0", _episodes(1.0 - n / 30, 100 + n), protocol="scalability",
                                 setting={"n_robots": n})
        for shape in ("disc", "box"):
            store.add_evaluation("ppo0", _episodes(0.5, 120), protocol="flexibility",
                                 setting={"food_shape": shape})
        _run(store, "tugger", "toy_learner", 0, task="toy_tug", reward=None)
        store.add_metrics_many("tugger", [(s, "elo", 1200 + s / 10) for s in range(0, 1000, 100)])
        for g in range(12):
            store.add_match(task="toy_tug", player_a="tugger", player_b="random", side_a=None,
                            winner="a" if g % 3 else "b", score_a=1, score_b=0, length=10, seed=g)
            store.add_match(task="toy_tug", player_a="heuristic", player_b="random", side_a=None,
                            winner="a" if g % 4 else "draw", score_a=1, score_b=0, length=10,
                            seed=g)
        yield store


def test_ranked_settings_keep_variants_apart_with_intervals(store):
    settings = ranked_settings(store, KEY_TO_DOOR, reps=300)
    assert [(s["variant"], s["reward"]) for s in settings] == [("full", "sparse"),
                                                               ("door_opening", "opendoor")]
    full = settings[0]["rows"]
    assert [r["algo"] for r in full] == ["heuristic", "ppo", "random"]
    assert [r["anchor"] for r in full] == [True, False, True]
    ppo = full[1]["intervals"]["success"]
    assert ppo["n_seeds"] == 3 and ppo["n_scores"] == 18
    assert ppo["mean"]["value"] == pytest.approx(np.mean([3 / 6, 4 / 6, 5 / 6]))
    assert ppo["mean"]["low"] < ppo["mean"]["value"] < ppo["mean"]["high"]


def test_report_holds_tables_curves_ratings_protocols_and_names_a_run_without_curves(store,
                                                                                    tmp_path):
    paths = build_report(store, [KEY_TO_DOOR, TUG], tmp_path / "report", reps=200)
    page = paths["html"].read_text()
    markdown = paths["markdown"].read_text()
    assert "mean [95% CI]" in page and "IQM [95% CI]" in page and "heuristic (anchor)" in page
    assert "Variant door_opening, reward opendoor" in page
    assert re.search(r"Run lossy \(ppo, seed 0\) has no plottable training metric: it recorded "
                     r"loss", page)
    assert "batch rating (BT, Elo scale)" in page and "Win-rate matrix" in page
    assert "sequential Elo (training, last)" in page and ">1,290<" in page  # tugger's last elo
    images = sorted(p.name for p in (tmp_path / "report" / "img").iterdir())
    assert "curve_key_to_door_full_sparse_success.png" in images
    assert "curve_key_to_door_full_sparse_length.png" in images
    assert "curve_toy_tug_full_-_elo.png" in images
    assert "protocol_key_to_door_scalability_n_robots_success.png" in images
    assert "protocol_key_to_door_flexibility_food_shape_length.png" in images
    assert page.count("<img ") == len(images)
    assert page.count("data:image/png;base64,") == len(images)
    assert markdown.count("](img/") == len(images)
    assert "| rank | algo |" in markdown
    data = json.loads(paths["json"].read_text())
    assert [t["task"] for t in data] == ["key_to_door", "toy_tug"]


SCRIPT = "<script>alert('x')</script>"


def test_script_text_in_a_run_cannot_inject_markup(tmp_path):
    with Store(tmp_path / "results.sqlite") as store:
        evil = f"ppo{SCRIPT}"
        _run(store, evil, f"algo{SCRIPT}", 0, variant=f"v{SCRIPT}", reward=f"r{SCRIPT}",
             config_extra={"note": SCRIPT})
        store.add_metrics_many(evil, [(s, "success", s / 10) for s in range(10)]
                               + [(s, f"k{SCRIPT}", 1.0) for s in range(3)])
        store.add_evaluation(evil, _episodes(0.5, 100))
        store.add_evaluation(evil, _episodes(0.5, 100), protocol="flexibility",
                             setting={f"f{SCRIPT}": SCRIPT})
        _run(store, f"b{SCRIPT}", "random", 0, task="toy_tug", reward=None)
        store.add_match(task="toy_tug", player_a=f"b{SCRIPT}", player_b=SCRIPT, side_a=None,
                        winner="a", score_a=1, score_b=0, length=3, seed=0)
        info = TaskInfo("key_to_door", KEY_TO_DOOR.ranking, description=f"d{SCRIPT}")
        paths = build_report(store, [info, TUG], tmp_path / "report", reps=50)
    page = paths["html"].read_text()
    assert "<script" not in page.lower()
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in page
    assert page.count("&lt;script&gt;") >= 6  # run id, algo, variant, reward, player, ...
    markdown = paths["markdown"].read_text()
    assert "<script" not in markdown.lower() and "&lt;script&gt;" in markdown
    assert re.fullmatch(r"[A-Za-z0-9_.\-]+", "".join(
        p.name for p in (tmp_path / "report" / "img").iterdir()))  # file names are cleaned


# --- the page in a real browser ---------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
_PROBE = ("<script>window.addEventListener('load', () => { const i = [...document.images]; "
          "document.title = 'PROBE' + JSON.stringify({n: i.length, broken: i.filter(x => "
          "!(x.complete && x.naturalWidth > 0)).length}); });</script>")


def _chromium(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                           "--hide-scrollbars", "--virtual-time-budget=5000", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (scripts/setup.sh "
                                              "installs Debian's chromium where apt works)")
def test_the_report_renders_in_headless_chromium_with_every_image(store, tmp_path):
    import matplotlib.image

    paths = build_report(store, [KEY_TO_DOOR, TUG], tmp_path / "report", reps=100)
    expected = paths["html"].read_text().count("<img ")
    assert expected >= 5
    # A copy with a probe script that counts the images and those that failed to load.
    probe = tmp_path / "report" / "probe.html"
    probe.write_text(paths["html"].read_text().replace("</body>", _PROBE + "</body>"))
    dom = _chromium("--dump-dom", probe.as_uri())
    found = re.search(r"PROBE(\{.*?\})", dom.stdout)
    assert found, f"chromium printed no probe result: {dom.stderr[-2000:]}"
    result = json.loads(found.group(1))
    assert result == {"n": expected, "broken": 0}

    shot = tmp_path / "shot.png"
    _chromium("--window-size=1280,1600", f"--screenshot={shot}", paths["html"].as_uri())
    assert shot.is_file(), "chromium wrote no screenshot"
    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[:2] == (1600, 1280)
    assert pixels.std() > 0.05  # not one flat colour
    assert (pixels.reshape(-1, 3).max(axis=1) - pixels.reshape(-1, 3).min(axis=1)).max() > 0.3


# --- marl-eval export ---------------------------------------------------------------------

def test_marl_eval_export_has_marl_evals_layout_per_setting(store):
    from leaderboard.export import marl_eval

    data, notes = marl_eval(store, ["key_to_door"], {"key_to_door": ["success", "length"]})
    # one env per setting: marl-eval needs the same algorithms and runs in all of an env's tasks
    assert sorted(data) == ["key_to_door_door_opening_opendoor", "key_to_door_full_sparse"]
    assert list(data["key_to_door_full_sparse"]) == ["full_sparse"]
    full = data["key_to_door_full_sparse"]["full_sparse"]
    # the same runs for every algorithm: random and heuristic have seed 0 only
    assert {a: sorted(runs) for a, runs in full.items()} == {
        "ppo": ["run_0"], "random": ["run_0"], "heuristic": ["run_0"]}
    assert any("full_sparse: only seeds 0" in n and "ppo seed 1, 2" in n for n in notes)
    run = full["ppo"]["run_0"]
    assert run["absolute_metrics"] == {"success_rate": [1.0] * 3 + [0.0] * 3,
                                       "episode_length": [100.0 + 7 * i for i in range(6)]}
    # no evaluations during training: one step, the final evaluation at the run's budget
    assert sorted(run) == ["absolute_metrics", "step_0"]
    assert run["step_0"]["step_count"] == 1000
    assert full["random"]["run_0"]["step_0"]["step_count"] == 1000   # at the trained runs' step
    assert any("share no evaluation during training" in n for n in notes)


def test_marl_eval_export_steps_are_the_evaluations_during_training(tmp_path):
    from leaderboard.export import marl_eval
    from leaderboard.store import TRAINING_PROTOCOL

    with Store(tmp_path / "s.sqlite") as store:
        for algo, seeds in (("random", range(3)), ("heuristic", range(3)), ("ppo", range(2))):
            for seed in seeds:
                run_id = f"{algo}{seed}"
                _run(store, run_id, algo, seed)
                store.add_evaluation(run_id, _episodes(0.5, 100 + seed))
                grid = (200, 400, 600) if (algo, seed) == ("ppo", 1) else (200, 400)
                for step in grid * (algo == "ppo"):
                    store.add_evaluation(run_id, _episodes(step / 1000, 300 - step / 10),
                                         protocol=TRAINING_PROTOCOL,
                                         setting={"step": step, "agent_steps": step + 8})
        data, notes = marl_eval(store, ["key_to_door"],
                                {"key_to_door": ["success", "length", "return_mean"]})
        full = data["key_to_door_full_sparse"]["full_sparse"]
        assert {a: sorted(r) for a, r in full.items()} == {a: ["run_0", "run_1"] for a in full}
        assert any("left out: random seed 2; heuristic seed 2" in n for n in notes)
        for algo, runs in full.items():
            for run in runs.values():
                assert sorted(run) == ["absolute_metrics", "step_0", "step_1"]
        ppo = full["ppo"]["run_1"]
        assert [ppo[f"step_{k}"]["step_count"] for k in range(2)] == [208, 408]
        assert ppo["step_1"]["success_rate"] == [1.0] * 3 + [0.0] * 3   # its 400 evaluation
        fixed = full["heuristic"]["run_0"]
        assert [fixed[f"step_{k}"]["step_count"] for k in range(2)] == [200, 400]
        assert fixed["step_1"]["episode_length"] == fixed["absolute_metrics"]["episode_length"]
        assert set(fixed["absolute_metrics"]) == {"success_rate", "episode_length"}
        assert any("only the grid steps every trained run evaluated at" in n for n in notes)
        # --seeds: a seed not every algorithm has leaves the setting out, saying why
        data, notes = marl_eval(store, ["key_to_door"], {"key_to_door": ["success"]}, seeds=[0, 2])
        assert data == {} and any("ppo (no seed 2)" in n for n in notes)
        data, _ = marl_eval(store, ["key_to_door"], {"key_to_door": ["success"]}, seeds=[1],
                            names={"success": "win_rate"})
        assert list(data["key_to_door_full_sparse"]["full_sparse"]["ppo"]["run_1"]["step_0"]) == \
            ["step_count", "win_rate"]


def test_leaderboard_format_marl_eval_on_the_command_line(toy_cli, capsys):
    assert toy_cli("run", "--task", "toy_walk", "--algo", "toy_random",
                   "--set", "run.eval_episodes=2") == 0
    capsys.readouterr()
    assert toy_cli("leaderboard", "--format", "marl-eval") == 0
    data = json.loads(capsys.readouterr().out)
    run = data["toy_walk_near"]["near"]["toy_random"]["run_0"]
    assert len(run["absolute_metrics"]["success_rate"]) == 2


# --- pictures a reader can read -----------------------------------------------------------

LONG = {"max_steps": 100, "n_robots": 6, "button": "random", "food_shape": "pentagram",
        "door_latch": False, "button_robots_needed": 4, "sensor_range": 2.5}


@pytest.fixture
def saved(monkeypatch):
    """The names of the pictures the report saves, each checked first: everything drawn
    (titles, labels, tick labels, legends) lies inside the picture, none cut at its edge."""
    from leaderboard import page

    names = []
    original = page._Builder.save

    def save(self, fig, name):
        savefig = fig.savefig

        def checked(*args, **kwargs):
            savefig(*args, **kwargs)   # which leaves the figure laid out as it was saved
            box = fig.get_tightbbox(fig.canvas.get_renderer())   # inches
            width, height = fig.get_size_inches()
            assert kwargs["dpi"] == page.DPI and (box.x0 >= 0 and box.y0 >= 0 and box.x1 <= width
                                                  and box.y1 <= height), \
                f"{name}: {box} outside {width} x {height} in"
            names.append(name)

        fig.savefig = checked
        return original(self, fig, name)

    monkeypatch.setattr(page._Builder, "save", save)
    return names


def test_long_settings_wrap_inside_the_pictures_and_flat_curves_are_said_not_drawn(
        tmp_path, saved):
    with Store(tmp_path / "results.sqlite") as store:
        defaults = {"max_steps": 4000, "n_robots": 9, "button": "fixed", "food_shape": "disc",
                    "door_latch": True, "button_robots_needed": 5, "sensor_range": 2.5}
        for options, tag in ((LONG, "long"), (defaults, "defaults")):
            for seed, rate in enumerate(("0.001", "0.0003")):
                run_id = f"ppo-{tag}-{seed}"
                store.create_run(run_id, task="key_to_door", algo="ppo", backend="pymunk",
                                 variant="door_opening", seed=seed, steps_budget=1000, run_dir=None,
                                 config={"sections": {"task": {"reward": "opendoor", **options},
                                                      "ppo": {"learning_rate": rate,
                                                              "buffer_size": 512 * (seed + 1)}}})
                store.set_status(run_id, "finished", steps_done=1000)
                store.add_metrics_many(run_id, [
                    (s, key, value) for s in range(0, 1000, 50)
                    for key, value in (("success", s / 2000 + 0.1 * seed), ("length", 100.0),
                                       ("return_mean", 0.0), ("food_delivered", 0.0))])
                store.add_evaluation(run_id, _episodes(0.3, 100))
                for value in ("disc, 0.6 m across", "pentagram, 0.6 m across, five points"):
                    store.add_evaluation(run_id, _episodes(0.3, 100), protocol="flexibility",
                                         setting={"food_shape_and_size_of_every_item": value})
        # a competitive task: the return of self-play, 0 at every report, is zero-sum
        store.create_run("tug-ppo", task="toy_tug", algo="toy_learner", backend="pymunk",
                         variant="default", seed=0, steps_budget=1000, run_dir=None,
                         config={"sections": {}})
        store.set_status("tug-ppo", "finished", steps_done=1000)
        store.add_metrics_many("tug-ppo", [(s, key, value) for s in range(0, 1000, 100)
                                           for key, value in (("return_mean", 0.0),
                                                              ("elo", 1200 + s / 10))])
        paths = build_report(store, [KEY_TO_DOOR, TUG], tmp_path / "report", reps=50)
    page = paths["html"].read_text()
    images = {p.name for p in (tmp_path / "report" / "img").iterdir()}
    assert images == {name.removeprefix("img/") for name in map(str, saved)}
    curves = sorted(n for n in images if n.startswith("curve_key_to_door"))
    # success rises: drawn, once per setting; length, return and food stay put: said
    assert len(curves) == 2 and all(n.endswith("_success.png") for n in curves)
    assert page.count("Not drawn, the same value at every report of every run (a flat line): "
                      "length 100; return_mean 0; food_delivered 0.") == 2
    assert "curve_toy_tug_default_-_elo.png" in images
    assert not any(n.endswith("return_mean.png") for n in images)
    assert ("return_mean 0 (zero-sum: the teams&#x27; rewards cancel; the ratings rank the "
            "players)") in page
    assert sum(n.startswith("protocol_key_to_door_flexibility") for n in images) == 2
    # the settings' names, alike for 80 characters, are cut for their files with a hash of
    # the whole: each setting keeps its own picture
    assert all(re.search(r"_food_shape_[a-z_]+_[0-9a-f]{8}_success\.png$", n) for n in curves)


def test_a_constant_series_is_one_value_and_a_varying_one_none():
    from leaderboard.page import constant_value

    assert constant_value([[0.0, 0.0], [0.0, math.nan]]) == 0.0
    assert constant_value([[1.0, 1.0], [1.0, 2.0]]) is None
    assert constant_value([[], [math.nan]]) is None


def test_options_that_do_not_change_results_share_a_setting():
    from leaderboard.report import varying_options

    def run(ray_casts, n_robots=36, declared=True):
        config = {"sections": {"task": {"ray_casts": ray_casts, "n_robots": n_robots}}}
        if declared:
            config["same_results_options"] = ["ray_casts"]
        return {"config": config, "variant": "standard", "algo": "random"}

    # how the rays are cast: the same images and rewards, so one setting
    assert varying_options([run("numpy"), run("compiled")]) == ()
    assert varying_options([run("numpy"), run("compiled", 12)]) == ("n_robots",)
    # a run whose task did not declare it (or another task): its options all count
    assert varying_options([run("numpy", declared=False), run("compiled", declared=False)]) \
        == ("ray_casts",)
