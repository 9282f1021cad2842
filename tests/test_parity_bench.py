"""benchmarks/checks/parity.py: its intervals and verdicts, and one tiny real run
(docs/notes/2026-12-restructure-and-parity.md, "Backend parity")."""

import math

import pytest

from benchmarks.checks import parity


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
    assert vb.endswith("| overlap | 1 |") and kd.endswith("| DIFFER | 0 |")
    assert next(r for r in rows if "| full | success" in r).endswith("| overlap | 1 |")


def test_two_sample_p_flags_differences_that_overlapping_intervals_hide():
    # 51/100 against 34/100: the Wilson intervals overlap, the two-proportion test says p = 0.015
    a, b = [1.0] * 51 + [0.0] * 49, [1.0] * 34 + [0.0] * 66
    assert parity.interval(a, binary=True)[1] < parity.interval(b, binary=True)[2]
    assert parity.two_sample_p(a, b, binary=True) == pytest.approx(0.0151, abs=5e-4)
    assert parity.two_sample_p(a, a, binary=True) == 1.0
    # means: z = 1 / sqrt(1/30 + 1/30) for unit variances -> p = erfc(z / sqrt 2)
    x = [0.0, 1.0, 2.0] * 10
    y = [v + 1.0 for v in x]
    se = math.sqrt(2 * (sum((v - 1) ** 2 for v in x) / 29) / 30)
    assert parity.two_sample_p(x, y) == pytest.approx(math.erfc(1.0 / se / math.sqrt(2)))
    assert math.isnan(parity.two_sample_p([1.0], y))


def test_a_tiny_run_prints_one_row_per_metric(capsys):
    assert parity.main(["--tasks", "key_to_door", "--variants", "door_opening", "--episodes", "1",
                        "--backends", "pymunk"]) == 0
    out = capsys.readouterr().out
    assert out.count("| key_to_door | door_opening |") == len(parity.METRICS["key_to_door"])
    with pytest.raises(SystemExit):
        parity.main(["--tasks", "nope"])
