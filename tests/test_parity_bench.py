"""benchmarks/parity.py: its intervals and verdicts, and one tiny real run (docs/RESULTS.md,
"Backend parity")."""

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import parity  # noqa: E402


def test_wilson_interval_for_success_and_normal_interval_otherwise():
    m, lo, hi = parity.interval([1.0] * 8 + [0.0] * 2, binary=True)
    assert m == 0.8 and lo == pytest.approx(0.490, abs=1e-3) and hi == pytest.approx(0.943, abs=1e-3)
    m, lo, hi = parity.interval([1.0, 2.0, 3.0, math.nan])        # NaN dropped
    assert m == 2.0 and hi - m == pytest.approx(1.96 * 1.0 / math.sqrt(3))
    assert all(math.isnan(x) for x in parity.interval([]))


def test_verdicts_say_whether_the_intervals_overlap():
    same = [{"length": 10.0 + i % 3, "success": 1.0} for i in range(30)]
    far = [{"length": 50.0 + i % 3, "success": 1.0} for i in range(30)]
    results = {("volleyball", "point"): {"a": same, "b": same}, ("key_to_door", "full"): {"a": same, "b": far}}
    rows = parity.table(results, ["a", "b"])
    vb = next(r for r in rows if r.startswith("| volleyball | point | length"))
    kd = next(r for r in rows if r.startswith("| key_to_door | full | length"))
    assert vb.endswith("| overlap |") and kd.endswith("| DIFFER |")
    assert next(r for r in rows if "| full | success" in r).endswith("| overlap |")


def test_a_tiny_run_prints_one_row_per_metric(capsys):
    assert parity.main(["--tasks", "key_to_door", "--variants", "door_opening", "--episodes", "1",
                        "--backends", "pymunk"]) == 0
    out = capsys.readouterr().out
    assert out.count("| key_to_door | door_opening |") == len(parity.METRICS["key_to_door"])
    with pytest.raises(SystemExit):
        parity.main(["--tasks", "nope"])
