"""The marl-eval side of ``benchmarks/checks/marl_eval_check.py``: runs INSIDE the Python 3.10
venv that holds ``id-marl-eval==0.0.4`` (it imports nothing of the harness).

    python marl_eval_loader.py EXPORT.json RESULT.json --png-dir DIR
        [--normalize return] [--plot return,success_rate] [--reps 50000] [--seed 0]

It feeds the export, unedited, to marl-eval exactly as marl-eval's README and
``examples/simple_example.py`` do:

1. ``DiagnoseData(raw_data).check_data()`` (``marl_eval.utils.diagnose_data_errors``):
   passes when every flag it returns for every environment is true;
2. ``data_process_pipeline(raw_data=..., metrics_to_normalize=[...])``: marl-eval catches
   its own errors here, prints them and returns the raw data unprocessed, so this step
   passes only when the result carries marl-eval's ``"extra"`` entry;
3. ``create_matrices_for_rliable(data_dictionary=..., environment_name=ENV,
   metrics_to_normalize=[...])`` for each environment (top-level key) of the export;
4. ``sample_efficiency_curves(dictionary=<its second matrix>, metric_name=M,
   metrics_to_normalize=[...])`` (``marl_eval.plotting_tools.plotting``) for each plotted
   metric, each saved as a PNG with matplotlib's Agg backend (``fig.figure.savefig``, as
   the example does: the function returns rliable's Axes, not the Figure it annotates).

Each step is reported as pass/fail with the exception's (or marl-eval's printed) message;
a step runs on what the step before returned, as a user's script would, and is skipped
only when what it needs does not exist. When step 2 fails, a probe (reported, never
counted) reruns steps 2 and 3 with ``metrics_to_normalize=[]``, so that a missing
normalised metric does not hide the next problem (a run or step one algorithm lacks).

Independently of marl-eval's pipeline it computes, with rliable, for every environment,
task, algorithm and ``absolute_metrics`` metric of the export: the per-run means,
``rliable.metrics.aggregate_iqm`` of them as a (runs x 1) matrix, and
``rliable.library.get_interval_estimates``' 95 % percentile interval of that IQM.

Everything goes into RESULT.json; marl-eval's own printing goes to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import re
import sys
import traceback

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import numpy as np  # noqa: E402

ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _clean(text: str) -> str:
    return " ".join(ANSI.sub("", text).split())


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _where(exc: BaseException) -> str:
    """The innermost marl-eval frame that raised, e.g. 'data_processing_utils.py:512'."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "/marl_eval/" in f.filename]
    if not frames:
        return ""
    f = frames[-1]
    return f" (at marl_eval/{f.filename.split('marl_eval/')[-1]}:{f.lineno}: {f.line})"


class Steps:
    def __init__(self) -> None:
        self.rows: list[dict] = []

    def add(self, name: str, ok: bool | None, message: str, probe: bool = False) -> None:
        self.rows.append({"step": name, "ok": ok, "message": _clean(message), "probe": probe})
        status = "INFO" if probe else {True: "PASS", False: "FAIL", None: "SKIP"}[ok]
        print(f"[loader] {status} {name}: {message}", flush=True)


def run_marl_eval(raw: dict, normalize: list[str], plot: list[str], png_dir: str,
                  steps: Steps) -> list[str]:
    from marl_eval.plotting_tools.plotting import sample_efficiency_curves
    from marl_eval.utils.data_processing_utils import (create_matrices_for_rliable,
                                                       data_process_pipeline)
    from marl_eval.utils.diagnose_data_errors import DiagnoseData

    # 1. DiagnoseData: prints its findings, raises only on a broken structure.
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            result = DiagnoseData(raw_data=copy.deepcopy(raw)).check_data()
        bad = {env: [k for k, v in flags.items() if not v] for env, flags in result.items()}
        bad = {env: keys for env, keys in bad.items() if keys}
        steps.add("DiagnoseData.check_data", not bad,
                  ("all flags true " + json.dumps(result) if not bad else
                   "false flags " + json.dumps(bad)) + (" | printed: " + _clean(out.getvalue())
                                                        if out.getvalue().strip() else ""))
    except Exception as exc:  # noqa: BLE001
        steps.add("DiagnoseData.check_data", False,
                  _error(exc) + _where(exc) + " | printed: " + _clean(out.getvalue()))
    sys.stdout.write(out.getvalue())

    # 2. data_process_pipeline: catches its own exceptions and returns the raw data.
    out = io.StringIO()
    processed = None
    try:
        with contextlib.redirect_stdout(out):
            processed = data_process_pipeline(raw_data=copy.deepcopy(raw),
                                              metrics_to_normalize=list(normalize))
        if isinstance(processed, dict) and "extra" in processed:
            steps.add("data_process_pipeline", True,
                      f"processed; extra = {json.dumps(processed['extra'], default=str)}")
        else:
            steps.add("data_process_pipeline", False,
                      "returned the raw data unprocessed (no 'extra' entry); marl-eval printed: "
                      + (_clean(out.getvalue()) or "nothing"))
    except Exception as exc:  # noqa: BLE001
        steps.add("data_process_pipeline", False, _error(exc) + _where(exc))
    sys.stdout.write(out.getvalue())

    processed_ok = isinstance(processed, dict) and "extra" in processed  # step 3 pops it

    # 3. create_matrices_for_rliable, per environment, on what step 2 returned.
    sample_eff: dict[str, dict] = {}
    for env in raw:
        name = f"create_matrices_for_rliable[{env}]"
        if processed is None:
            steps.add(name, None, "skipped: data_process_pipeline raised")
            continue
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                comparison, sample = create_matrices_for_rliable(
                    data_dictionary=processed, environment_name=env,
                    metrics_to_normalize=list(normalize))
            shapes = {m: {a: list(np.shape(x)) for a, x in algos.items()}
                      for m, algos in comparison.items()}
            steps.add(name, True, f"metrics {sorted(comparison)}; (runs x tasks) {shapes}")
            sample_eff[env] = sample
        except Exception as exc:  # noqa: BLE001
            steps.add(name, False, _error(exc) + _where(exc))
        sys.stdout.write(out.getvalue())

    # A probe, not counted: when step 2 failed, what would break next without any
    # normalisation (so that a missing 'return' does not hide a run/step mismatch)?
    if normalize and not processed_ok:
        out = io.StringIO()
        name = ("probe: data_process_pipeline + create_matrices_for_rliable, "
                "metrics_to_normalize=[]")
        try:
            with contextlib.redirect_stdout(out):
                again = data_process_pipeline(raw_data=copy.deepcopy(raw), metrics_to_normalize=[])
                if "extra" not in again:
                    raise RuntimeError("data_process_pipeline failed again: " + out.getvalue())
                for env in raw:
                    create_matrices_for_rliable(data_dictionary=again, environment_name=env,
                                                metrics_to_normalize=[])
            steps.add(name, None, "both pass without normalisation: what breaks is in the "
                      "normalised metrics (missing from a step, or an empty list)",
                      probe=True)
        except Exception as exc:  # noqa: BLE001
            steps.add(name, None, _error(exc) + _where(exc), probe=True)

    # 4. sample_efficiency_curves, per environment and plotted metric.
    import matplotlib.pyplot as plt

    pngs = []
    for env in raw:
        for metric in plot:
            name = f"sample_efficiency_curves[{env}, {metric}]"
            if env not in sample_eff:
                steps.add(name, None, "skipped: create_matrices_for_rliable failed")
                continue
            try:
                fig, iqm_scores, _ = sample_efficiency_curves(
                    dictionary=sample_eff[env], metric_name=metric,
                    metrics_to_normalize=list(normalize))
                # It returns rliable's Axes, not a Figure (despite its annotation): save
                # as marl-eval's examples/simple_example.py does, fig.figure.savefig.
                path = os.path.join(png_dir, f"sample_efficiency_{env}_{metric}.png")
                fig.figure.savefig(path, bbox_inches="tight")
                plt.close(fig.figure)
                pngs.append(path)
                steps.add(name, True, f"wrote {path}; curve points per algorithm "
                          f"{ {a: int(np.size(v)) for a, v in iqm_scores.items()} }")
            except Exception as exc:  # noqa: BLE001
                steps.add(name, False, _error(exc) + _where(exc))
    return pngs


def rliable_estimates(raw: dict, reps: int, seed: int) -> list[dict]:
    """rliable's IQM and 95 % interval of each algorithm's per-run absolute_metrics means."""
    from rliable import library as rly
    from rliable import metrics

    rows = []
    for env, tasks in raw.items():
        for task, algos in tasks.items():
            for algo, runs in algos.items():
                if not isinstance(runs, dict):
                    continue
                names = sorted({m for run in runs.values() if isinstance(run, dict)
                                for m in (run.get("absolute_metrics") or {})})
                for metric in names:
                    per_run, used = [], []
                    for run_name, run in runs.items():
                        got = (run.get("absolute_metrics") or {}).get(metric)
                        got = got if isinstance(got, list) else [got]
                        values = [v for v in got
                                  if isinstance(v, (int, float)) and np.isfinite(v)]
                        if values:
                            per_run.append(float(np.mean(values)))
                            used.append(run_name)
                    row = {"env": env, "task": task, "algo": algo, "metric": metric,
                           "runs": used, "run_means": per_run}
                    if per_run:
                        scores = np.array(per_run, dtype=float).reshape(-1, 1)
                        row["iqm"] = float(metrics.aggregate_iqm(scores))
                        point, interval = rly.get_interval_estimates(
                            {algo: scores}, lambda x: np.array([metrics.aggregate_iqm(x)]),
                            reps=reps, confidence_interval_size=0.95,
                            random_state=np.random.RandomState(seed))
                        row["point"] = float(np.ravel(point[algo])[0])
                        row["low"], row["high"] = (float(v) for v in np.ravel(interval[algo]))
                    rows.append(row)
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("export")
    p.add_argument("result")
    p.add_argument("--png-dir", required=True)
    p.add_argument("--normalize", default="return",
                   help="comma-separated metrics_to_normalize (README: return)")
    p.add_argument("--plot", default="return,success_rate",
                   help="comma-separated metrics for sample_efficiency_curves")
    p.add_argument("--reps", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    normalize = [m for m in args.normalize.split(",") if m]
    plot = [m for m in args.plot.split(",") if m]
    os.makedirs(args.png_dir, exist_ok=True)

    from importlib.metadata import version

    versions = {}
    for dist in ("id-marl-eval", "numpy", "pandas", "matplotlib", "seaborn", "scipy",
                 "rliable", "arch", "colorcet", "param"):
        try:
            versions[dist] = version(dist)
        except Exception:  # noqa: BLE001
            versions[dist] = None
    steps = Steps()
    result = {"python": sys.version.split()[0], "versions": versions,
              "normalize": normalize, "plot": plot, "steps": steps.rows}
    try:
        with open(args.export) as f:
            raw = json.load(f)
    except Exception as exc:  # noqa: BLE001
        steps.add("load export", False, _error(exc))
        raw = None
    if raw is not None and (not isinstance(raw, dict) or not raw):
        steps.add("load export", False, "the export is not a non-empty JSON object")
        raw = None
    if raw is not None:
        steps.add("load export", True, f"environments {sorted(raw)}")
        result["pngs"] = run_marl_eval(raw, normalize, plot, args.png_dir, steps)
        try:
            result["rliable"] = rliable_estimates(raw, args.reps, args.seed)
        except Exception as exc:  # noqa: BLE001
            result["rliable_error"] = _error(exc)
    with open(args.result, "w") as f:
        json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
