"""benchmarks/ as packages: every script imports by name, the perf runner lists every perf
module, and the suites that replaced the thesis-experiment scripts resolve."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from benchmarks.checks import check_identical
from benchmarks.perf import BENCHMARKS
from benchmarks.perf.__main__ import main as perf_main

REPO = Path(__file__).resolve().parents[1]
ROOMS = ("perf", "checks", "investigations")


def _modules(room):
    return sorted(p.stem for p in (REPO / "benchmarks" / room).glob("*.py") if not p.stem.startswith("__"))


def test_no_script_is_left_outside_the_three_rooms():
    assert sorted(p.name for p in (REPO / "benchmarks").glob("*.py")) == ["__init__.py"]


@pytest.mark.parametrize("room", ROOMS)
def test_every_script_imports_as_a_package_module(room):
    for name in _modules(room):
        if name == "marl_eval_loader":  # runs inside marl-eval's Python 3.10 venv
            continue
        importlib.import_module(f"benchmarks.{room}.{name}")


def test_the_runner_lists_every_perf_module_once(capsys):
    assert sorted(b.name for b in BENCHMARKS) == _modules("perf")
    assert perf_main(["--list"]) == 0
    out = capsys.readouterr().out
    for bench in BENCHMARKS:
        assert f"{bench.name} (" in out and bench.against in out
    readme = (REPO / "benchmarks" / "perf" / "README.md").read_text()
    assert all(f"`{b.name}`" in readme for b in BENCHMARKS)


def test_the_runner_prints_the_quick_commands_and_refuses_an_unknown_name(capsys):
    assert perf_main(["--dry-run", "--quick"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "+ python -m pytest -q benchmarks/perf/bench_env.py " + " ".join(BENCHMARKS[0].quick)
    assert "+ python -m benchmarks.perf.bench_throughput --quick" in lines
    assert len(lines) == sum(b.default for b in BENCHMARKS) and not any("bench_competing" in x for x in lines)
    assert perf_main(["nope"]) == 2
    assert "valid: bench_env" in capsys.readouterr().err


def test_check_identical_has_help_and_keeps_its_algorithm_filter(capsys):
    with pytest.raises(SystemExit) as exc:
        check_identical.main(["--help"])
    assert exc.value.code == 0 and "ALGO" in capsys.readouterr().out


@pytest.mark.parametrize("name, preset, points", [("door_opening", None, 1), ("door_opening", "short", 2),
                                                  ("volleyball_small", None, 10)])
def test_the_suites_that_replaced_thesis_scripts_resolve(name, preset, points):
    from harness import plugins

    from harness.experiments.sweep import load_suite, validate

    suite = load_suite(REPO / "suites" / f"{name}.toml", preset=preset)
    validate(suite, plugins.get()[1])
    assert len(suite.points) == points and suite.report is not None
