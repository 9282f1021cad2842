"""Issue #33's must-hold: five heuristic runs (seeds 0-4, 8 evaluation episodes each) on
key_to_door's door opening: the report's IQM of episode length is the 25 %-trimmed mean of
the five per-run means, and those means differ (each seed plays its own evaluation
episodes), so the interval is about seeds, not a fixed layout set."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.cli import main


def test_five_heuristic_seeds_give_rliables_iqm_of_their_per_run_means(tmp_path, capsys):
    scipy = pytest.importorskip("scipy.stats")
    results = str(tmp_path / "results")
    for seed in range(5):
        assert main(["run", "--task", "key_to_door", "--variant", "door_opening", "--algo",
                     "heuristic", "--seed", str(seed), "--set", "run.eval_episodes=8",
                     "--set", "run.progress=false", "--results", results]) == 0
    capsys.readouterr()
    assert main(["leaderboard", "--task", "key_to_door", "--format", "json", "--no-reference",
                 "--results", results]) == 0
    [row] = [r for r in json.loads(capsys.readouterr().out) if r.get("algo") == "heuristic"]
    length = row["intervals"]["length"]
    per_run = np.array(length["run_scores"])
    assert len(per_run) == 5 and length["n_scores"] == 40 and length["distinct_episodes"] == 40
    assert len(set(per_run.tolist())) > 1   # seeds are independent samples: their means differ
    assert length["iqm"]["value"] == pytest.approx(scipy.trim_mean(per_run, 0.25))
    assert length["iqm"]["value"] == pytest.approx(np.mean(np.sort(per_run)[1:4]))
    assert length["iqm"]["low"] < length["iqm"]["value"] < length["iqm"]["high"]
    # the report's table shows the same figure
    assert main(["report", "--results", results, "--out", str(tmp_path / "report"),
                 "--no-reference"]) == 0
    markdown = (tmp_path / "report" / "report.md").read_text()
    from leaderboard.report import number as _fmt

    assert _fmt(length["iqm"]["value"]) in markdown
