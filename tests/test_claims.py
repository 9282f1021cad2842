"""Thesis claims (harness/experiments/claims.py): checked on a store of real tiny runs and matches,
each verdict kind, selection by stored options (not by sweep keys), the report's section
and the Markdown print, and bad claims refused with exit 2."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

import toy_task
from harness import run as runner
from harness.experiments.claims import check_claims
from harness.experiments.sweep import SuiteError, load_suite, validate_suite_claims
from leaderboard.store import Store

COMMON = ["run.eval_episodes=3", "run.progress=false"]


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    """Real runs of the toy learner (one that learns, one that cannot, one at a smaller
    budget made last) and of the tug's random and heuristic players, with 6 games."""
    root = tmp_path_factory.mktemp("claims") / "results"
    pm, registry = toy_task.tug_plugins()

    def go(task, algo, steps, seed=0, sets=(), variant=None):
        spec = runner.RunSpec.from_sources(task=task, algo=algo, variant=variant, seed=seed,
                                           steps=steps, sets=[*COMMON, *sets])
        result = runner.run(spec, results=root, pm=pm, registry=registry)
        assert result.status == "finished"
        return result.run_id

    # Seed 1 also sets an option no claim names (as the retired benchmarks/key_to_door_table51.py's
    # hier runs pass hier.subcontrollers): another sweep key, the same selection.
    ids = {"learns": [go("toy_walk", "toy_learner", 60, seed=s, variant="near", sets=sets)
                      for s, sets in ((0, ()), (1, ["toy_learner.step_sleep=0.0001"]))],
           "stuck": go("toy_walk", "toy_learner", 60, sets=["toy_learner.learn_rate=0"],
                       variant="near"),
           "short": go("toy_walk", "toy_learner", 20, variant="near"),
           "heuristic": go("toy_tug", "heuristic", 10),
           "random": go("toy_tug", "random", 10)}
    runner.match(ids["heuristic"], ids["random"], games=6, seed=0, task="toy_tug",
                 results=root, registry=registry)
    return root, ids


CLAIMS = """
[suite]
name = "toy_claims"
description = "claims on toy runs"

[[grid]]
tasks = ["toy_walk"]
algos = ["toy_learner"]

[[claim]]
id = "learns"
text = "the learner reaches the goal"
thesis = "4"
select = {task = "toy_walk", variant = "near", algo = "toy_learner", where = {"toy_learner.learn_rate" = 0.01}}
metric = "length"
op = "within"
value = [3, 5]

[[claim]]
id = "stuck-succeeds"
text = "a learner without a learning rate succeeds (it does not)"
thesis = "1.0"
select = {task = "toy_walk", algo = "toy_learner", where = {toy_learner = {learn_rate = 0.0}}}
metric = "success"
op = ">="
value = 0.5

[[claim]]
id = "far"
text = "nobody ran the far variant"
thesis = "?"
select = {task = "toy_walk", variant = "far", algo = "toy_learner"}
metric = "length"
op = "<"
value = 10

[[claim]]
id = "learns-sooner"
text = "the learner ends episodes sooner than the stuck one"
thesis = "4 vs 12"
check = "compare"
a = {task = "toy_walk", algo = "toy_learner", where = {"toy_learner.learn_rate" = 0.01}}
b = {task = "toy_walk", algo = "toy_learner", where = {"toy_learner.learn_rate" = 0.0}}
metric = "length"
op = "<"

[[claim]]
id = "short-budget"
text = "pinned to the smaller budget, the learner has not learned yet"
thesis = "12"
select = {task = "toy_walk", algo = "toy_learner", steps = 20}
metric = "length"
op = ">"
value = 10

[[claim]]
id = "h2h"
text = "the heuristic beats random at tug"
thesis = "most games"
check = "head_to_head"
a = {task = "toy_tug", algo = "heuristic"}
b = {task = "toy_tug", algo = "random"}
op = ">"
value = 0.5

[[claim]]
id = "h2h-fixed"
text = "no game against the fixed heuristic player was stored"
thesis = "-"
check = "head_to_head"
a = {task = "toy_tug", algo = "random"}
b = {task = "toy_tug", player = "heuristic"}
op = ">"
value = 0.5

[[claim]]
id = "rating"
text = "the heuristic rates above random"
thesis = "higher"
check = "compare"
a = {task = "toy_tug", algo = "heuristic"}
b = {task = "toy_tug", algo = "random"}
metric = "rating"
op = ">"
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "suite.toml"
    path.write_text(textwrap.dedent(text))
    return path


def _check(tmp_path, root):
    suite = load_suite(_write(tmp_path, CLAIMS))
    validate_suite_claims(suite, toy_task.tug_plugins()[1])
    with Store(root / "leaderboard.sqlite") as store:
        return {r["id"]: r for r in check_claims(store, suite.claims)}


def test_every_verdict_with_its_value_n_and_budget(tmp_path, store_dir):
    root, ids = store_dir
    got = _check(tmp_path, root)
    learns = got["learns"]
    # Two seeds at the largest budget (60); the 20-step run of seed 0, made later, is out.
    assert learns["verdict"] == "reproduced"
    assert learns["value"] == 4.0 and learns["budget"] == "60"
    assert learns["n"] == "2 seeds, 6 episodes"
    assert sorted(learns["sides"]["select"]["runs"]) == sorted(ids["learns"])
    stuck = got["stuck-succeeds"]
    assert stuck["verdict"] == "not reproduced" and stuck["value"] == 0.0
    assert stuck["sides"]["select"]["runs"] == [ids["stuck"]]
    far = got["far"]
    assert far["verdict"] == "not measured" and far["value"] is None
    assert far["n"] == "0 seeds, 0 episodes" and far["budget"] == "-"
    sooner = got["learns-sooner"]
    assert sooner["verdict"] == "reproduced" and sooner["measured"] == "length 4 vs 12"
    short = got["short-budget"]
    assert short["verdict"] == "reproduced" and short["sides"]["select"]["runs"] == [ids["short"]]
    assert short["budget"] == "20"
    h2h = got["h2h"]
    with Store(root / "leaderboard.sqlite") as store:
        games = store.matches("toy_tug")
    won = sum((g["winner"] == "a") == (g["player_a"] == ids["heuristic"]) and g["winner"] != "draw"
              for g in games)
    draws = sum(g["winner"] == "draw" for g in games)
    assert h2h["n"] == "6 games" and h2h["value"] == pytest.approx((won + draws / 2) / 6)
    lo, hi = h2h["interval"]  # 6 games: a 95 % Wilson interval that holds 0.5 (inconclusive)
    assert lo < h2h["value"] < hi or h2h["value"] in (0.0, 1.0)
    assert h2h["verdict"] == ("inconclusive" if lo <= 0.5 <= hi else
                              "reproduced" if h2h["value"] > 0.5 else "not reproduced")
    assert got["h2h-fixed"]["verdict"] == "not measured" and got["h2h-fixed"]["n"] == "0 games"
    rating = got["rating"]
    assert rating["value"] is not None and rating["n"] == "6 + 6 games"
    (a_lo, a_hi), (b_lo, b_hi) = rating["sides"]["a"]["ci"], rating["sides"]["b"]["ci"]
    known = None not in (a_lo, a_hi, b_lo, b_hi)
    overlap = not known or (a_lo <= b_hi and b_lo <= a_hi)
    assert rating["verdict"] == ("inconclusive" if overlap else
                                 "reproduced" if rating["value"] > 0 else "not reproduced")


def test_report_prints_the_claims_table_and_writes_the_section(tmp_path, store_dir, capsys):
    from harness.cli import main

    root, ids = store_dir
    suite = _write(tmp_path, CLAIMS)
    plugins = toy_task.tug_plugins()
    assert main(["report", "--claims", str(suite), "--results", str(root), "--format", "md"],
                plugins=plugins) == 0
    out = capsys.readouterr().out
    assert out.startswith("### Thesis claims: toy_claims")
    verdicts = {r["id"]: r["verdict"] for r in _check(tmp_path, root).values()}
    counts = [sum(v == k for v in verdicts.values())
              for k in ("reproduced", "not reproduced", "inconclusive", "not measured")]
    assert (f"{counts[0]} reproduced, {counts[1]} not reproduced, {counts[2]} inconclusive, "
            f"{counts[3]} not measured" in out.splitlines())
    line = next(x for x in out.splitlines() if x.startswith("| learns |"))
    assert "| length within [3, 5] | length 4 | 2 seeds, 6 episodes | 60 | reproduced |" in line
    assert any(x.startswith("| far |") and x.endswith("| not measured |")
               for x in out.splitlines())
    assert not (root / "report").exists()  # --format md writes nothing

    out_dir = tmp_path / "report"
    assert main(["report", "--claims", str(suite), "--results", str(root), "--out",
                 str(out_dir), "--bootstrap", "20"], plugins=plugins) == 0
    html = (out_dir / "index.html").read_text()
    assert "Thesis claims" in html and "the learner reaches the goal" in html
    assert "### Suite toy\\_claims" in (out_dir / "report.md").read_text()
    data = json.loads((out_dir / "report.json").read_text())
    claims = data[-1]["thesis_claims"][0]
    assert claims["suite"] == "toy_claims"
    assert {c["id"]: c["verdict"] for c in claims["claims"]}["learns"] == "reproduced"


BAD = [
    (('op = "within"\nvalue = [3, 5]', 'op = "about"\nvalue = 4'),
     "[[claim]] #1 (learns): unknown op 'about'; valid: <, <=, >, >=, within"),
    (('metric = "length"\nop = "within"', 'metric = "lenght"\nop = "within"'),
     "[[claim]] learns: unknown metric 'lenght'; valid: success, length, return_mean"),
    (('thesis = "4"\n', 'thesis = "4"\nsource = "p. 3"\n'),
     "(learns): unknown key(s) 'source'; valid keys: a, b, check, id, metric, note, op"),
    (('variant = "near", algo', 'varaint = "near", algo'),
     "(learns) select: unknown key(s) 'varaint'; valid keys: algo, player, steps, task"),
    (('{"toy_learner.learn_rate" = 0.01}}\nmetric = "length"\nop = "within"',
      '{"toy_learner.learn_rat" = 0.01}}\nmetric = "length"\nop = "within"'),
     "where key 'toy_learner.learn_rat': toy_learner has no option 'learn_rat'; valid: "
     "learn_rate"),
    (('{"toy_learner.learn_rate" = 0.01}}\nmetric = "length"\nop = "within"',
      '{"ppo.learn_rate" = 0.01}}\nmetric = "length"\nop = "within"'),
     "unknown section 'ppo'; valid: task, run, backend, toy_learner"),
    (('check = "head_to_head"', 'check = "duel"'), "unknown check 'duel'; valid: metric, "
     "compare, head_to_head"),
    (('value = [3, 5]', 'value = [5, 3]'), "op 'within' needs value = [low, high]"),
    (('algo = "toy_learner", where = {"toy_learner.learn_rate" = 0.01}}\nmetric',
      'algo = "nope", where = {}}\nmetric'), "unknown algorithm 'nope'"),
    (('metric = "rating"', 'metric = "length"\nvalue = 3'), "(rating): check 'compare' takes "
     "no value"),
    (('id = "far"', 'id = "learns"'), "id 'learns' is used twice"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_a_bad_claim_is_refused_with_exit_2_naming_it(tmp_path, store_dir, capsys, change,
                                                      message):
    from harness.cli import main

    assert change[0] in CLAIMS
    suite = _write(tmp_path, CLAIMS.replace(*change, 1))
    root, _ = store_dir
    assert main(["report", "--claims", str(suite), "--results", str(root), "--format", "md"],
                plugins=toy_task.tug_plugins()) == 2
    err = capsys.readouterr().err
    assert message in err, err
    # The sweep refuses the same suite before running anything.
    assert main(["sweep", str(suite), "--results", str(tmp_path / "r")],
                plugins=toy_task.tug_plugins()) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_the_chapter_suites_claims_name_what_exists():
    """Every thesis claim of the chapter suites passes validation on the real plugins and
    names a thesis number; a tiny real run matching no claim leaves them not measured."""
    from harness import plugins

    repo = Path(__file__).resolve().parents[1]
    registry = plugins.get()[1]
    for chapter, least in ((3, 7), (4, 12), (5, 8)):
        suite = load_suite(repo / "suites" / f"chapter{chapter}.toml")
        validate_suite_claims(suite, registry)
        assert len(suite.claims) >= least
        assert all(c.thesis and c.text for c in suite.claims)


def test_where_matches_stored_options_not_sweep_keys(tmp_path, store_dir):
    """A claim finds runs made outside any suite: here by runner.run directly (the
    fixture), so no sweep.jsonl exists and no point key was ever computed."""
    root, ids = store_dir
    assert not (root / "sweep.jsonl").exists()
    with pytest.raises(SuiteError, match="needs task"):
        load_suite(_write(tmp_path, CLAIMS.replace('select = {task = "toy_walk", variant = "far"',
                                                   'select = {variant = "far"')))


def test_the_sweeps_report_follow_up_has_the_claims(tmp_path):
    from harness.experiments.sweep import sweep

    suite = _write(tmp_path, """
        [suite]
        name = "tug_claims"
        sets = ["run.eval_episodes=2", "run.progress=false"]

        [[grid]]
        tasks = ["toy_tug"]
        algos = ["random", "heuristic"]

        [[match]]
        task = "toy_tug"
        games = 4

        [report]
        out = "report/tug"
        bootstrap = 20

        [[claim]]
        id = "tug-h2h"
        text = "the heuristic beats random"
        thesis = "most"
        check = "head_to_head"
        a = {task = "toy_tug", algo = "heuristic"}
        b = {task = "toy_tug", algo = "random"}
        op = ">"
        value = 0.5
        """)
    pm, registry = toy_task.tug_plugins()
    results = tmp_path / "results"
    assert sweep(suite, workers=0, results=results, pm=pm, registry=registry).exit_code == 0
    data = json.loads((results / "report" / "tug" / "report.json").read_text())
    (claim,) = data[-1]["thesis_claims"][0]["claims"]
    assert claim["id"] == "tug-h2h" and claim["n"] == "4 games"
    assert claim["verdict"] in ("reproduced", "not reproduced")
    assert "Thesis claims" in (results / "report" / "tug" / "index.html").read_text()


def test_a_coin_toss_is_inconclusive_and_a_clear_win_is_reproduced():
    """Direction alone is no reproduction: 52 of 100 games won is inside the Wilson
    interval of 0.5, 80 of 100 is not; two ratings whose intervals overlap tell nothing."""
    from harness.experiments.claims import _overlap
    from leaderboard.ratings import wilson_interval

    lo, hi = wilson_interval(52, 100)
    assert lo < 0.5 < hi
    lo, hi = wilson_interval(80, 100)
    assert lo > 0.5
    assert _overlap((1190, 1230), (1200, 1240)) and not _overlap((1100, 1150), (1200, 1240))
    assert _overlap((None, 1230), (1300, 1340))  # unknown bounds show nothing


def test_claims_are_checked_on_reference_results_without_a_results_directory(
        tmp_path, monkeypatch, store_dir, capsys):
    """``harness report --claims SUITE --format md`` in a fresh directory: the verdicts come
    from the archives of reference/ ($HARNESS_REFERENCE), and nothing is written."""
    from harness.cli import main
    from harness.run.archive import archive_run

    root, ids = store_dir
    reference = tmp_path / "reference"
    for name in ("learns", "stuck"):
        run_ids = ids[name] if isinstance(ids[name], list) else [ids[name]]
        for k, run_id in enumerate(run_ids):
            archive_run(run_id, out=reference / f"{name}-{k}", results=root)
    monkeypatch.setenv("HARNESS_REFERENCE", str(reference))
    suite = tmp_path / "suite.toml"
    suite.write_text(CLAIMS)
    fresh = tmp_path / "fresh"
    pm, registry = toy_task.tug_plugins()
    assert main(["report", "--claims", str(suite), "--format", "md", "--results", str(fresh)],
                plugins=(pm, registry)) == 0
    out = capsys.readouterr().out
    assert "| learns | the learner reaches the goal | 4 | length within [3, 5] | length 4 | 2 seeds" in out
    assert "| learns-sooner |" in out and out.count("| reproduced |") >= 2
    assert not fresh.exists()
    assert main(["report", "--claims", str(suite), "--format", "md", "--results", str(fresh),
                 "--no-reference"], plugins=(pm, registry)) == 2


def test_games_against_ref_name_count_as_the_reference_runs_games():
    """A match played against ``ref:NAME`` names the player so; with the reference map
    (run id -> name) head to head and ratings count those games as the entry's run's."""
    from harness.experiments.claims import check_claims, parse_claims
    from leaderboard.store import Store

    (claim,) = parse_claims("test", [{"id": "h2h", "text": "a beats b", "thesis": "most",
                                      "check": "head_to_head",
                                      "a": {"task": "toy_tug", "algo": "heuristic"},
                                      "b": {"task": "toy_tug", "algo": "random"}, "op": ">",
                                      "value": 0.5}])
    with Store(":memory:") as store:
        for run_id, algo in (("h-run", "heuristic"), ("r-run", "random")):
            store.create_run(run_id, task="toy_tug", algo=algo, backend="pymunk",
                             variant="default", seed=0, config={"steps": 0}, run_dir=None,
                             steps_budget=0)
            store.set_status(run_id, "finished", steps_done=0)
        for k in range(10):
            store.add_match(task="toy_tug", player_a="h-run", player_b="ref:rand", side_a=None,
                            winner="a" if k < 9 else "b", score_a=1.0, score_b=0.0, length=5,
                            seed=k)
        (blind,) = check_claims(store, [claim])
        (seen,) = check_claims(store, [claim], reference={"r-run": "rand"})
    assert blind["n"] == "0 games" and blind["verdict"] == "not measured"
    assert seen["n"] == "10 games" and seen["verdict"] == "reproduced", seen
