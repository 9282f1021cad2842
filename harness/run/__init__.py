"""Running experiments: what a run is of, its life cycle, evaluation, matches, results.

One module per concern; this package re-exports what commands and tests use:

- :mod:`harness.run.spec` — :class:`RunSpec` (as asked), :func:`resolve` (the only
  gate: names looked up, options typed, unworkable combinations refused),
  :func:`make_task` (the same checks for a bare environment);
- :mod:`harness.run.lifecycle` — :func:`run` and :func:`resume`: train, checkpoint,
  evaluate, record; signals, the run's log and its :class:`~harness.api.RunContext`;
- :mod:`harness.run.evaluation` — :func:`evaluate`, :class:`Evaluation`;
- :mod:`harness.run.matches` — :func:`match`, :class:`MatchResult`;
- :mod:`harness.run.results` — the results layout and :func:`load_run`;
- :mod:`harness.run.reference` — the reference entries of ``reference/`` (``ref:NAME``);
  the :func:`load_run` exported here is its own, which reads those names too.

What must not live here: anything particular to a task or an algorithm, and
command-line parsing (that is :mod:`harness.cli`).
"""

from harness.run.evaluation import Evaluation, evaluate
from harness.run.lifecycle import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, RunResult, resume, run
from harness.run.matches import FIXED_PLAYERS, MatchResult, match
from harness.run.reference import load_run  # results.load_run, and ref:NAME (reference/)
from harness.run.results import (RESULTS_ENV, STORE_NAME, checkpoint_dir, open_store,
                                 results_dir, store_path)
from harness.run.spec import DEFAULT_STEPS, RUN_KEYS, Resolved, RunSpec, make_task, resolve

__all__ = [
    "DEFAULT_STEPS", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "FIXED_PLAYERS", "RESULTS_ENV",
    "RUN_KEYS", "STORE_NAME", "Evaluation", "MatchResult", "Resolved", "RunResult", "RunSpec",
    "checkpoint_dir", "evaluate", "load_run", "make_task", "match", "open_store", "resolve",
    "results_dir", "resume", "run", "store_path",
]
