"""Does the harness's marl-eval export load, unedited, into InstaDeep's marl-eval, and do
the harness's IQMs equal rliable's?

    python -m benchmarks.checks.marl_eval_check --example            # hand-made export, no runs
    python -m benchmarks.checks.marl_eval_check --json EXPORT.json [--results DIR]
    python -m benchmarks.checks.marl_eval_check --results DIR        # export DIR's key_to_door runs
    python -m benchmarks.checks.marl_eval_check --make [--results DIR]   # make small runs first

What it checks
    1. marl-eval (PyPI ``id-marl-eval==0.0.4``) is run on the export exactly as its README
       and ``examples/simple_example.py`` do, by ``benchmarks/checks/marl_eval_loader.py`` inside a
       Python 3.10 venv: ``DiagnoseData(raw_data).check_data()``,
       ``data_process_pipeline(raw_data=, metrics_to_normalize=["return"])``,
       ``create_matrices_for_rliable(data_dictionary=, environment_name=,
       metrics_to_normalize=)`` and ``sample_efficiency_curves(dictionary=, metric_name=,
       metrics_to_normalize=)`` (one PNG per plotted metric, matplotlib's Agg backend). Each
       step is reported pass/fail with marl-eval's exception or printed message.
    2. rliable (installed with marl-eval) computes, per task and algorithm, the IQM of the
       runs' ``absolute_metrics`` means (``rliable.metrics.aggregate_iqm`` of a (runs x 1)
       matrix) and ``rliable.library.get_interval_estimates``' 95 % percentile interval
       (``--reps`` resamples, default 50,000 like rliable and the harness); these are
       compared with the harness's own: the ``intervals.<metric>.iqm`` of
       ``harness leaderboard --results DIR --task TASK --format json --no-reference``
       where there is a results directory, else (``--example``, ``--json`` alone)
       ``leaderboard.stats.aggregate`` applied to the export's ``absolute_metrics``
       episodes (needs the harness's venv: run the script with ``.venv/bin/python``).
       Point estimates "agree" when equal to 1e-9; intervals are "within bootstrap noise"
       when both ends agree within ``--interval-tol`` (default 5 %) of the larger range.

Exit status: 1 when any marl-eval step failed (or, with ``--strict``, when an estimate
differs or an interval is outside bootstrap noise); 0 otherwise; 0 with ONE sentence when
no Python 3.10 is found (a skip, not a failure: marl-eval 0.0.4 pins pandas 1.4.4, which
has no wheel for newer Pythons). Failing to create the venv (no registry) exits 1.

What it installs where
    A venv at ``--venv`` (default ``results/.marl-eval-venv``, git-ignored with
    ``results/``), made once with the Python 3.10 found (``--python``, else pyenv's
    ``~/.pyenv/versions/3.10.*``, else ``python3.10`` on PATH; each is tried, a pyenv
    shim that has no 3.10 selected is passed over) and filled with :data:`PINS`; it is
    reused while its ``.marl-eval-pins`` file lists the same pins (first creation: about
    2 minutes; pip's log is ``<venv>/pip-install.log``). Nothing else is installed.

Inputs and outputs
    ``--json FILE`` uses that export; otherwise ``harness leaderboard --results DIR
    --format marl-eval --task TASK`` makes it. ``--make`` first records small runs in DIR
    (default: a new temporary directory): on ``key_to_door``/``door_opening`` ``random``
    and ``heuristic`` on seeds 0-2, ``ppo --steps 20000`` on seeds 0-1, each with
    ``run.eval_episodes=8``, ``run.progress=false`` and, for PPO, ``run.eval_every=4000``
    where the harness has that option; one after another, a few minutes in all. The
    export, the loader's result (``marl_eval_result.json``) and the PNGs go to ``--out``
    (default ``results/marl-eval-check``).

    Child processes (pip, harness, loader) run as ``taskset -c CPUS env
    OMP_NUM_THREADS=1 ...`` with ``--cpus`` (default 1; ``--cpus none``: no taskset).

The export marl-eval expects (see ``example_export``; ``--example`` writes one)::

    {env: {task: {algorithm: {"run_<seed>": {
        "step_<k>": {"step_count": int, "return": [floats], "success_rate": [floats], ...},
        "absolute_metrics": {"return": [floats], "success_rate": [floats], ...}}}}}}

What marl-eval 0.0.4 requires of it (read from its source; the loader's messages name
the line that raised):

- every step AND ``absolute_metrics`` holds every metric of ``metrics_to_normalize``
  (``return``), else ``data_process_pipeline`` prints "'return' : There is an issue ..."
  and returns the raw data, and ``create_matrices_for_rliable`` then raises
  ``KeyError: 'extra'``; every step holds every metric ``absolute_metrics`` holds
  (``KeyError: 'mean_<metric>'``); values are non-empty lists of numbers (an empty list
  of a normalised metric: ``ValueError`` from ``np.min``); some step has ``step_count``;
- one key per run containing "absolute" (``absolute_metrics``), else an Exception;
- runs, step keys and metrics are taken from the FIRST task, algorithm and run of the
  environment: every task of the environment must have the same algorithms, and every
  algorithm the same run names and step keys (``KeyError: 'run_2'``, ``KeyError:
  'step_1'``); where the first has FEWER, the others' extra runs and steps are dropped
  silently (``DiagnoseData`` flags it: it compares counts, not names);
- all keys are lower-cased; algorithm names hold no comma; steps are read in the JSON's
  key order, and ``sample_efficiency_curves`` ignores ``step_count`` itself: its x axis
  is ``0, d, 2d, ...`` with ``d`` the mean step interval of the environment;
- ``DiagnoseData`` also wants every step and ``absolute_metrics`` to hold the SAME
  metric set (besides ``step_count``).

Last run (2026-12-21, commit after 1940c50, ``--make``: random and heuristic on seeds 0-2,
PPO 20,000 agent-steps with ``run.eval_every=4000`` on seeds 0-1, door_opening): every
marl-eval step PASS (DiagnoseData all flags true; data_process_pipeline; 
create_matrices_for_rliable; sample_efficiency_curves, 5 points per algorithm); the export
kept seeds 0-1 of random and heuristic (said on stderr); rliable's IQMs of the export equal
the harness's wherever both hold the same runs (the leaderboard's heuristic row has three
seeds, the export two). 6 min on one core, the venv reused.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
LOADER = Path(__file__).resolve().parent / "marl_eval_loader.py"

# Found to work on 2026-12-21 (Python 3.10.13, Linux x86_64): marl-eval 0.0.4 imports,
# runs DiagnoseData, data_process_pipeline, create_matrices_for_rliable and
# sample_efficiency_curves, and rliable's bootstrap runs, with exactly these. Unpinned,
# pip picks numpy 2 (marl-eval needs numpy<2) and, one day, a param 3 that drops the
# param.version that colorcet 3.0.0 imports.
PINS = (
    "id-marl-eval==0.0.4",
    "numpy==1.26.4",
    "pandas==1.4.4",
    "matplotlib==3.10.9",
    "seaborn==0.13.2",
    "scipy==1.15.3",
    "rliable==1.2.0",
    "arch==7.2.0",
    "statsmodels==0.15.0",
    "colorcet==3.0.0",
    "param==2.4.2",
)
PIN_FILE = ".marl-eval-pins"

# Export metric name -> the harness's metric key (leaderboard JSON 'intervals').
HARNESS_KEY = {"return": "return_mean", "episode_return": "return_mean",
               "success_rate": "success", "episode_length": "length"}

MAKE_TASK, MAKE_VARIANT = "key_to_door", "door_opening"
MAKE_RUNS = ([("random", s, None) for s in (0, 1, 2)]
             + [("heuristic", s, None) for s in (0, 1, 2)]
             + [("ppo", s, 20_000) for s in (0, 1)])


def say(*parts) -> None:
    print(*parts, flush=True)


# --- child processes ----------------------------------------------------------------

def prefix(cpus: str | None) -> list[str]:
    """``taskset -c CPUS env OMP_NUM_THREADS=1`` (no taskset where it or the CPUs lack)."""
    pre = []
    if cpus and cpus != "none" and shutil.which("taskset"):
        try:
            allowed = os.sched_getaffinity(0)
            wanted = {int(c) for part in cpus.split(",") for c in
                      (range(int(part.split("-")[0]), int(part.split("-")[-1]) + 1))}
            if wanted & allowed:
                pre = ["taskset", "-c", cpus]
        except (ValueError, AttributeError):
            pass
    return pre + ["env", "OMP_NUM_THREADS=1", "MKL_NUM_THREADS=1", "OPENBLAS_NUM_THREADS=1"]


def harness_cmd(explicit: str | None) -> list[str]:
    if explicit:
        return [explicit]
    for cand in (REPO / ".venv" / "bin" / "harness", shutil.which("harness")):
        if cand and Path(cand).exists():
            return [str(cand)]
    return [sys.executable, "-m", "harness"]


# --- Python 3.10 and the venv --------------------------------------------------------

def find_python310(explicit: str | None) -> str | None:
    cands = [explicit] if explicit else []
    root = os.environ.get("PYENV_ROOT", os.path.expanduser("~/.pyenv"))
    cands += sorted(glob.glob(os.path.join(root, "versions", "3.10*", "bin", "python3.10")),
                    reverse=True)
    cands += [shutil.which("python3.10")]
    for cand in cands:
        if not cand:
            continue
        try:
            out = subprocess.run([cand, "-c", "import sys; print(sys.version_info[:2])"],
                                 capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if out.returncode == 0 and out.stdout.strip() == "(3, 10)":
            return cand
    return None


def ensure_venv(venv: Path, python: str, cpus: str | None) -> tuple[Path | None, str]:
    """The venv's python, made and filled with PINS unless already so; (None, why) on failure."""
    vpy = venv / "bin" / "python"
    pins = "\n".join(PINS) + "\n"
    marker = venv / PIN_FILE
    if vpy.exists() and marker.exists() and marker.read_text() == pins:
        ok = subprocess.run([str(vpy), "-c", "import marl_eval, rliable"],
                            capture_output=True, text=True)
        if ok.returncode == 0:
            return vpy, f"reused {venv}"
    t0 = time.monotonic()
    say(f"creating the marl-eval venv {venv} with {python} (a few minutes; "
        f"log {venv / 'pip-install.log'}) ...")
    if venv.exists():
        shutil.rmtree(venv)
    venv.parent.mkdir(parents=True, exist_ok=True)
    made = subprocess.run(prefix(cpus) + [python, "-m", "venv", str(venv)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        return None, f"python -m venv failed: {made.stderr.strip()[-500:]}"
    with open(venv / "pip-install.log", "w") as log:
        inst = subprocess.run(prefix(cpus) + [str(vpy), "-m", "pip", "install",
                                              "--disable-pip-version-check", *PINS],
                              stdout=log, stderr=subprocess.STDOUT)
    if inst.returncode != 0:
        tail = (venv / "pip-install.log").read_text().strip().splitlines()[-3:]
        return None, f"pip install failed (see {venv / 'pip-install.log'}): {' | '.join(tail)}"
    marker.write_text(pins)
    return vpy, f"created {venv} in {time.monotonic() - t0:.0f} s"


# --- the export ----------------------------------------------------------------------

def example_export(env: str = "key_to_door", task: str = "door_opening") -> dict:
    """A small export in the format the harness will write: 2 algorithms x 3 runs x
    3 evaluation steps of 8 episodes, plus absolute_metrics; fixed numbers (seeded)."""
    rng = random.Random(0)
    grid = [4000, 8000, 12000]
    out: dict = {}
    for algo, skill in (("random", [0.0, 0.0, 0.0]), ("ppo", [0.2, 0.5, 0.8])):
        for seed in range(3):
            run = {}
            for k, (step, p) in enumerate(zip(grid, skill)):
                p = min(1.0, max(0.0, p + 0.1 * (seed - 1)))
                success = [float(rng.random() < p) for _ in range(8)]
                length = [rng.uniform(40, 80) if s else 4000.0 for s in success]
                run[f"step_{k}"] = {"step_count": step,
                                    "return": [s - 0.0001 * n for s, n in zip(success, length)],
                                    "success_rate": success, "episode_length": length}
            run["absolute_metrics"] = {m: list(v) for m, v in run[f"step_{len(grid) - 1}"].items()
                                       if m != "step_count"}
            out.setdefault(env, {}).setdefault(task, {}).setdefault(algo, {})[f"run_{seed}"] = run
    return out


def make_runs(results: Path, harness: list[str], cpus: str | None) -> float:
    opts = subprocess.run(harness + ["options", "run"], capture_output=True, text=True)
    api = REPO / "harness" / "api.py"
    eval_every = ("run.eval_every" in opts.stdout
                  or (api.exists() and "eval_every" in api.read_text()))
    say(f"--make: {len(MAKE_RUNS)} runs into {results} (run.eval_every "
        f"{'set for PPO' if eval_every else 'not an option of this harness: not set'})")
    t0 = time.monotonic()
    for algo, seed, steps in MAKE_RUNS:
        cmd = harness + ["run", "--task", MAKE_TASK, "--variant", MAKE_VARIANT, "--algo", algo,
                         "--seed", str(seed), "--results", str(results),
                         "--set", "run.eval_episodes=8", "--set", "run.progress=false"]
        if steps:
            cmd += ["--steps", str(steps)]
            if eval_every:
                cmd += ["--set", "run.eval_every=4000"]
        t = time.monotonic()
        done = subprocess.run(prefix(cpus) + cmd, capture_output=True, text=True)
        say(f"  {algo} seed {seed}: rc {done.returncode}, {time.monotonic() - t:.0f} s")
        if done.returncode != 0:
            say("    " + "\n    ".join((done.stderr or done.stdout).strip().splitlines()[-5:]))
    return time.monotonic() - t0


def harness_export(results: Path, task: str, harness: list[str], cpus: str | None) -> dict:
    done = subprocess.run(prefix(cpus) + harness + ["leaderboard", "--results", str(results),
                                                    "--format", "marl-eval", "--task", task],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"harness leaderboard --format marl-eval failed (rc "
                         f"{done.returncode}): {done.stderr.strip()[-800:]}")
    return json.loads(done.stdout)


# --- the harness's estimates ---------------------------------------------------------

def setting_name(row: dict) -> str:
    """The export's task name of a leaderboard row (as leaderboard/export.py builds it)."""
    name = row.get("variant", "") + ("" if row.get("reward", "-") == "-" else f"_{row['reward']}")
    return name + (f"_{row['options'].replace(', ', '_')}" if row.get("options") else "")


def harness_rows(results: Path, task: str, harness: list[str], cpus: str | None) -> list[dict]:
    done = subprocess.run(prefix(cpus) + harness + ["leaderboard", "--results", str(results),
                                                    "--task", task, "--format", "json",
                                                    "--no-reference"],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"harness leaderboard --format json failed (rc {done.returncode}): "
                         f"{done.stderr.strip()[-800:]}")
    return [r for r in json.loads(done.stdout) if isinstance(r, dict) and r.get("intervals")]


def harness_estimate_from_rows(rows: list[dict], env_task: str, algo: str, metric: str):
    key = HARNESS_KEY.get(metric, metric)
    mine = [r for r in rows if r.get("algo") == algo and key in r["intervals"]]
    exact = [r for r in mine if env_task in (setting_name(r),
                                             f"{setting_name(r)}_{r.get('backend')}")]
    if not exact:
        exact = [r for r in mine if env_task.startswith(r.get("variant", "\0"))]
    if len(exact) != 1:
        if exact:
            return None, f"{len(exact)} leaderboard rows match"
        if any(r.get("algo") == algo for r in rows):
            return None, f"the leaderboard has no IQM of {key}"
        return None, "no leaderboard row"
    iv = exact[0]["intervals"][key]
    return {"iqm": iv["iqm"]["value"], "low": iv["iqm"]["low"], "high": iv["iqm"]["high"],
            "run_means": iv.get("run_scores"), "source": f"leaderboard json [{key}]"}, ""


def harness_estimate_from_export(export: dict, env: str, task: str, algo: str, metric: str,
                                 reps: int):
    try:
        sys.path.insert(0, str(REPO))
        from leaderboard import stats
    except Exception as exc:  # noqa: BLE001
        return None, f"leaderboard.stats not importable here ({type(exc).__name__})"
    per_run = []
    for run in export[env][task][algo].values():
        got = (run.get("absolute_metrics") or {}).get(metric)
        per_run.append(got if isinstance(got, list) else [got] if got is not None else [])
    agg = stats.aggregate(per_run, reps=reps)
    if agg is None:
        return None, "no finite scores"
    return {"iqm": agg.iqm.value, "low": agg.iqm.low, "high": agg.iqm.high,
            "run_means": list(agg.run_scores), "source": "leaderboard.stats.aggregate"}, ""


# --- comparison and report -----------------------------------------------------------

def close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def compare(r: dict, h: dict, tol: float) -> tuple[bool, bool]:
    point = close(r["iqm"], h["iqm"])
    span = max(r["high"] - r["low"], h["high"] - h["low"])
    if span <= 0:
        interval = close(r["low"], h["low"]) and close(r["high"], h["high"])
    else:
        interval = (abs(r["low"] - h["low"]) <= tol * span
                    and abs(r["high"] - h["high"]) <= tol * span)
    return point, interval


def fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", type=Path, help="harness results directory to export "
                   "(with --make: where the runs go; default a new temporary directory)")
    p.add_argument("--make", action="store_true", help="record the small key_to_door runs first")
    p.add_argument("--json", type=Path, help="use this marl-eval export instead of the harness's")
    p.add_argument("--example", action="store_true", help="use a small hand-made export")
    p.add_argument("--task", default=MAKE_TASK,
                   help="harness task to export (default key_to_door)")
    p.add_argument("--venv", type=Path, default=REPO / "results" / ".marl-eval-venv")
    p.add_argument("--python", help="the Python 3.10 to make the venv with")
    p.add_argument("--out", type=Path, default=REPO / "results" / "marl-eval-check")
    p.add_argument("--harness", help="harness executable (default .venv/bin/harness)")
    p.add_argument("--normalize", default="return", help="metrics_to_normalize (README: return)")
    p.add_argument("--plot", default="return,success_rate",
                   help="metrics for sample_efficiency_curves, comma-separated")
    p.add_argument("--reps", type=int, default=50_000, help="bootstrap resamples")
    p.add_argument("--interval-tol", type=float, default=0.05,
                   help="interval ends agree within this fraction of the range")
    p.add_argument("--strict", action="store_true",
                   help="also fail when an estimate differs from rliable's")
    p.add_argument("--cpus", default="1", help="taskset CPU list for child processes; 'none'")
    args = p.parse_args(argv)
    if sum(map(bool, (args.json, args.example, args.make))) > 1:
        p.error("use one of --json, --example, --make")
    cpus = None if args.cpus == "none" else args.cpus
    harness = harness_cmd(args.harness)

    python = find_python310(args.python)
    if python is None:
        say("SKIP: no Python 3.10 found (id-marl-eval 0.0.4 needs it: pandas 1.4.4 has no "
            "wheel for newer Pythons); install one, e.g. `pyenv install 3.10`, or pass "
            "--python /path/to/python3.10.")
        return 0
    t0 = time.monotonic()
    vpy, how = ensure_venv(args.venv.resolve(), python, cpus)
    if vpy is None:
        say(f"FAIL: could not make the marl-eval venv: {how}")
        return 1
    say(f"venv: {how} ({time.monotonic() - t0:.0f} s)")

    args.out.mkdir(parents=True, exist_ok=True)
    results = args.results
    if args.make:
        results = results or Path(tempfile.mkdtemp(prefix="marl-eval-runs-"))
        took = make_runs(results, harness, cpus)
        say(f"--make: runs took {took:.0f} s in all")
    if args.example:
        export, source = example_export(), "the built-in example (--example)"
    elif args.json:
        export, source = json.loads(args.json.read_text()), str(args.json)
    elif results:
        export, source = harness_export(results, args.task, harness, cpus), \
            f"harness leaderboard --results {results} --format marl-eval --task {args.task}"
    else:
        p.error("give --example, --json FILE, --results DIR or --make")
    export_path = args.out / "export.json"
    export_path.write_text(json.dumps(export, indent=2))
    say(f"export: {source} -> {export_path}")

    result_path = args.out / "marl_eval_result.json"
    done = subprocess.run(prefix(cpus) + [str(vpy), str(LOADER), str(export_path),
                                          str(result_path), "--png-dir", str(args.out),
                                          "--normalize", args.normalize, "--plot", args.plot,
                                          "--reps", str(args.reps)],
                          capture_output=True, text=True)
    (args.out / "loader.log").write_text(done.stdout + done.stderr)
    if done.returncode != 0 or not result_path.exists():
        say(f"FAIL: the loader crashed (rc {done.returncode}): {done.stderr.strip()[-1500:]}")
        return 1
    res = json.loads(result_path.read_text())

    say(f"\nmarl-eval {res['versions'].get('id-marl-eval')} on Python {res['python']} "
        f"(metrics_to_normalize={res['normalize']}; loader log {args.out / 'loader.log'})")
    failed = False
    for row in res["steps"]:
        status = "info" if row.get("probe") else {True: "PASS", False: "FAIL",
                                                   None: "skip"}[row["ok"]]
        failed |= row["ok"] is False and not row.get("probe")
        msg = row["message"]
        say(f"  {status:4}  {row['step']}: {msg if len(msg) <= 400 else msg[:397] + '...'}")

    # Estimates: rliable (in the venv) against the harness.
    rows = harness_rows(results, args.task, harness, cpus) if results else None
    differs = False
    say(f"\nIQM of per-run absolute_metrics means, rliable vs harness "
        f"({args.reps} resamples, 95 %); harness side: "
        + (f"harness leaderboard --results {results} --task {args.task} --format json "
           "--no-reference" if rows is not None else
           "leaderboard.stats.aggregate on the export's absolute_metrics episodes") + ":")
    say(f"  {'task':22} {'algo':10} {'metric':15} {'runs':>4}  {'rliable IQM [low, high]':30} "
        f"{'harness IQM [low, high]':30} point  interval")
    if res.get("rliable_error"):
        say(f"  rliable failed: {res['rliable_error']}")
        failed = True
    for r in res.get("rliable", []):
        if "iqm" not in r:
            say(f"  {r['task']:22} {r['algo']:10} {r['metric']:15} {0:>4}  no finite scores")
            continue
        if rows is not None:
            h, why = harness_estimate_from_rows(rows, r["task"], r["algo"], r["metric"])
        else:
            h, why = harness_estimate_from_export(export, r["env"], r["task"], r["algo"],
                                                  r["metric"], args.reps)
        rl = f"{fmt(r['iqm'])} [{fmt(r['low'])}, {fmt(r['high'])}]"
        if h is None:
            say(f"  {r['task']:22} {r['algo']:10} {r['metric']:15} {len(r['runs']):>4}  "
                f"{rl:30} ({why})")
            continue
        point, interval = compare(r, h, args.interval_tol)
        differs |= not (point and interval)
        hl = f"{fmt(h['iqm'])} [{fmt(h['low'])}, {fmt(h['high'])}]"
        note = ""
        hm, em = sorted(map(float, h.get("run_means") or [])), sorted(r["run_means"])
        if h.get("run_means") is not None and (len(hm) != len(em) or not all(
                close(a, b) for a, b in zip(hm, em))):
            note = (f"  (per-run means differ: harness {[fmt(v) for v in h['run_means']]}, "
                    f"export {[fmt(v) for v in r['run_means']]})")
        diff = "equal" if point else "DIFF %+.3g" % (h["iqm"] - r["iqm"])
        say(f"  {r['task']:22} {r['algo']:10} {r['metric']:15} {len(r['runs']):>4}  {rl:30} "
            f"{hl:30} {diff:6} {'noise' if interval else 'OUTSIDE'}{note}")
    if res.get("pngs"):
        say(f"\nplots: {', '.join(res['pngs'])}")
    verdict = ("FAIL: a marl-eval step failed" if failed else
               "FAIL (--strict): an estimate differs from rliable's" if differs and args.strict
               else "OK" + (" (estimates differ from rliable's; --strict fails on that)"
                            if differs else ""))
    say(f"\n{verdict}")
    return 1 if failed or (differs and args.strict) else 0


if __name__ == "__main__":
    sys.exit(main())
