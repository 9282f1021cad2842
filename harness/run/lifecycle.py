"""The run life cycle: start or resume a run, train, checkpoint, evaluate, record.

:func:`run` and :func:`resume` are the entry points; both go through
:func:`_execute`, which owns the signals (SIGINT/SIGTERM save a checkpoint and
mark the run ``interrupted``), the run's log, and the :class:`RunContext` an
algorithm trains with. ``steps_done`` has one owner, the algorithm (it is part
of its checkpoint); the context reads it, and the store gets it at each
checkpoint and when the run is recorded. A run has one writer, the process
holding its lock file (:func:`harness.run.results.one_writer`); a resumed run continues from its
checkpoint as if it had never stopped (:func:`_continue_from`).
"""

from __future__ import annotations

import dataclasses
import datetime
import functools
import contextvars
import json
import logging
import os
import sys
import threading
import time
import traceback
import shutil
import signal
import sqlite3
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from harness.api import Algorithm, RunContext, StageResult
from harness.errors import UsageError
from harness.run import allocator
from harness.run.evaluation import IN_FLIGHT, Evaluation, eval_seed_of, evaluate
from harness.run.progress import Progress
from harness.run.results import (MANIFEST, NO_MANIFEST, check_writable, checkpoint_dir,
                                 drop_metrics_after, final_dir, load_run, metrics_path,
                                 new_run_id, one_writer, open_store, plain,
                                 previous_checkpoint_dir, reap_crashed, rejected_checkpoint_dir,
                                 results_dir, run_dir_of, store_path, verify_checkpoint,
                                 write_json, write_manifest)
from harness.run.spec import Resolved, RunSpec, check_render_mode, resolve

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def apply_threads(requested: int, workers: int) -> int:
    """Set this process's torch/BLAS thread count; returns it.

    ``requested`` 0 means automatic: the usable cores shared among twice the
    algorithm's worker processes, at least one. Half, because a training process
    also steps its environments in Python, and because torch's threads spin while
    they wait: two jobs whose threads add up to more than the cores slow each other
    down by up to 10x (a 21 s PPO run took 213-417 s beside another job; 28 s with
    one thread). The environment variables carry the count to child processes; a
    torch that is already imported (the algorithm plugins import it) is set directly.
    """
    threads = requested or max(1, usable_cores() // (2 * max(1, workers)))
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(threads)
    return threads


class _StderrHandler(logging.Handler):
    """Concise log lines on stderr that do not tear the progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # logging must never take a run down
            self.handleError(record)


def _open_log(run_dir: Path, run_id: str) -> logging.Logger:
    logger = logging.getLogger(f"harness.run.{run_id}")
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    to_file = logging.FileHandler(run_dir / "log.txt", encoding="utf-8")
    to_file.setLevel(logging.DEBUG)
    to_file.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    to_err = _StderrHandler(logging.INFO)
    to_err.setFormatter(logging.Formatter("harness: %(message)s"))
    logger.addHandler(to_file)
    logger.addHandler(to_err)
    return logger


def _close_log(logger: logging.Logger) -> None:
    for handler in list(logger.handlers):
        logger.removeHandler(handler)
        handler.close()


SETUP_GRACE_S = 2.0
"""Seconds a first SIGINT/SIGTERM waits for a run that has not yet polled its stop flag
(it is still setting up: building its environments, loading a checkpoint) before the
run is stopped where it is."""


class _StopFlag(threading.Event):
    """The run's stop flag; it remembers whether the run has ever polled it, that is,
    whether the run is past its set-up and in a phase that acts on a stop by itself,
    and when it was first set."""

    polled = False
    set_at: float | None = None

    def set(self) -> None:
        if self.set_at is None:
            self.set_at = time.time()
        super().set()

    def is_set(self) -> bool:
        self.polled = True
        return super().is_set()


class _SetupInterrupted(KeyboardInterrupt):
    """Raised in the main thread when a stop came during set-up, where nothing polls."""


@contextmanager
def _stop_on_signals(stop: _StopFlag, logger: logging.Logger) -> Iterator[None]:
    """SIGINT/SIGTERM set ``stop`` (the run saves and exits); a second one aborts at once.

    A run acts on ``stop`` where it polls it (between training steps, generations,
    evaluation episodes). Before its first poll (set-up: building thousands of env copies,
    say) nothing would: there, after :data:`SETUP_GRACE_S`, the main thread is interrupted,
    and the run ends ``interrupted`` at its last checkpoint, having saved nothing new (its
    set-up made nothing worth saving)."""
    timers: list[threading.Timer] = []
    active = threading.Event()
    active.set()
    main = threading.main_thread().ident
    handing_over = threading.Lock()  # the context does not end while a signal is being sent

    def in_setup() -> None:
        with handing_over:
            if active.is_set() and not stop.polled:
                logger.warning(f"still setting up {SETUP_GRACE_S:g} s after the signal: "
                               "stopping now, without a new checkpoint")
                # A real signal to the main thread, so a blocking call there (a sleep, a
                # wait) is interrupted too; delivered before that thread can take the lock
                # and restore SIGUSR1's default action.
                signal.pthread_kill(main, signal.SIGUSR1)

    def on_usr1(signum, frame):
        if active.is_set():
            raise _SetupInterrupted

    def handler(signum, frame):
        if threading.Event.is_set(stop):
            raise KeyboardInterrupt
        stop.set()
        logger.warning(f"{signal.Signals(signum).name}: stopping soon and saving a checkpoint "
                       "(send it again to abort without saving)")
        if not stop.polled and hasattr(signal, "pthread_kill"):
            timers.append(threading.Timer(SETUP_GRACE_S, in_setup))
            timers[-1].daemon = True
            timers[-1].start()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
        if hasattr(signal, "pthread_kill"):  # not on Windows: there a set-up runs to its end
            previous[signal.SIGUSR1] = signal.signal(signal.SIGUSR1, on_usr1)
    try:
        yield
    finally:
        with handing_over:
            active.clear()
        for timer in timers:
            timer.cancel()
        for signum, old in previous.items():
            signal.signal(signum, old)


def _means_text(resolved: Resolved, evaluation: Evaluation) -> str:
    """``success 0.5, length 33, return_mean 0``: an evaluation's means of the task's ranking
    metrics, then success, length and return, those the task reported."""
    means = evaluation.mean()
    shown = [m.key for m in resolved.task_cls.ranking]
    shown += [k for k in ("success", "length", "return_mean") if k not in shown]
    # NaN: a metric the task did not report (a PettingZoo env without a success flag)
    return ", ".join(f"{k} {means[k]:.4g}" for k in shown if k in means and means[k] == means[k])


@contextmanager
def _random_states_kept():
    """Put back the global random states (torch's CPU generator, numpy's, Python's) that
    the code inside may draw from: an evaluation during training leaves the training's
    streams where they were."""
    import random

    import numpy as np

    python_state, numpy_state = random.getstate(), np.random.get_state()
    torch = sys.modules.get("torch")  # an algorithm that draws from torch imported it
    torch_state = torch.random.get_rng_state() if torch is not None else None
    try:
        yield
    finally:
        random.setstate(python_state)
        np.random.set_state(numpy_state)
        if torch is not None:
            torch.random.set_rng_state(torch_state)


# The overall bar of the pipeline whose stage is running: (bar, the stage's offset, label).
_PIPELINE: contextvars.ContextVar[tuple[Progress, int, str] | None] = \
    contextvars.ContextVar("harness_pipeline", default=None)


class _Context(RunContext):
    """The :class:`RunContext` an algorithm trains with."""

    def __init__(self, *, run_id: str, run_dir: Path, resolved: Resolved, store,
                 logger: logging.Logger, stop: threading.Event, algorithm: Algorithm,
                 root: Path | None = None, pm=None, registry=None):
        self.run_id = run_id
        self._resolved, self._root, self._pm, self._registry = resolved, root, pm, registry
        self.registry = registry
        self.results_dir = str(root if root is not None else Path(run_dir).parent.parent)
        self.run_dir = str(run_dir)
        self.checkpoint_dir = str(checkpoint_dir(run_dir))
        self.seed = resolved.seed
        self.total_steps = resolved.steps
        self.n_envs = resolved.run_config.n_envs
        self._algorithm = algorithm
        self._store = store
        self._logger = logger
        self._stop = stop
        self._every = max(1, resolved.run_config.checkpoint_every)
        self._next_checkpoint = (self.steps_done // self._every + 1) * self._every
        self._metrics = open(metrics_path(run_dir), "a", encoding="utf-8")
        # A bar on a terminal, a status line every 30 s off one (harness.run.progress).
        self._bar = Progress(resolved.steps, f"{resolved.algo} on {resolved.task}",
                             unit="agent-step", initial=self.steps_done,
                             enabled=resolved.run_config.progress and resolved.steps > 0)
        self._eval_every = int(resolved.run_config.eval_every)
        self._next_eval = ((self.steps_done // self._eval_every + 1) * self._eval_every
                           if self._eval_every and algorithm.trains else None)
        # A stage run counts on its pipeline's overall bar (from the offset of its stage).
        self._overall = _PIPELINE.get()
        self._pipeline: Progress | None = None
        plan = self._plan()
        if plan and resolved.run_config.progress:
            # A pipeline: one bar over all its stages and its own training, with an ETA.
            total = sum(n for _, _, n in plan) + resolved.steps
            self._own_offset = sum(n for _, _, n in plan)
            finished = {r["stage"]: r for r in store.stages(run_id) if r["status"] == "finished"}
            initial = sum(n for s, _, n in plan if s in finished) + self.steps_done
            self._pipeline = Progress(total, f"{resolved.algo} pipeline, all stages",
                                      unit="agent-step", initial=initial)

    @property
    def steps_done(self) -> int:
        return self._algorithm.steps_done

    def report(self, step: int, metrics: dict[str, float]) -> None:
        row = plain({"step": int(step), **metrics})
        self._metrics.write(json.dumps(row) + "\n")
        self._metrics.flush()
        self._store.add_metrics(self.run_id, int(step), metrics)
        self.progress(step)

    def progress(self, step: int) -> None:
        self._algorithm.steps_done = max(self._algorithm.steps_done, int(step))
        self._bar.update(self.steps_done)  # clamped to the budget: never 20.5 k of 20 k
        if self._overall is not None:
            bar, offset, what = self._overall
            bar.update(offset + min(self.steps_done, self.total_steps), what)
        if self._pipeline is not None:
            self._pipeline.update(self._own_offset + self.steps_done, "own training")
        if self._next_eval is not None and self.steps_done >= self._next_eval:
            self._evaluate_during_training()

    def _evaluate_during_training(self) -> None:
        """``run.eval_every``: the current policy's evaluation on the run's evaluation seeds,
        recorded at the last grid step reached (one evaluation however many grid steps an
        update passed). Every random state the training uses is put back afterwards, so the
        training is the same with or without these evaluations."""
        from leaderboard.store import TRAINING_PROTOCOL

        grid = self.steps_done // self._eval_every * self._eval_every
        self._next_eval = grid + self._eval_every
        r = self._resolved
        with _random_states_kept():
            evaluation = evaluate(self._algorithm, r.make_env,
                                  episodes=r.run_config.eval_episodes, seed=eval_seed_of(r),
                                  should_stop=self._stop.is_set)
        if not evaluation.complete:
            return  # stopped meanwhile: the resumed run evaluates this grid step again
        try:
            self._store.add_evaluation(self.run_id, evaluation.episodes, evaluation.seeds,
                                       protocol=TRAINING_PROTOCOL,
                                       setting={"step": int(grid),
                                                "agent_steps": int(self.steps_done)})
        except sqlite3.Error as exc:  # a busy store must not stop the training
            self._logger.warning(f"could not record the evaluation at {grid:,} agent-steps: "
                                 f"{type(exc).__name__}: {exc}")
            return
        self.log(f"evaluation at {grid:,} agent-steps ({self.steps_done:,} done): "
                 f"{_means_text(r, evaluation)} ({len(evaluation.episodes)} episodes)")

    def _plan(self) -> list[tuple[str, str, int]]:
        try:
            return [(str(s), str(a), int(n)) for s, a, n in self._algorithm.planned_stages()]
        except Exception:  # a plan is for the reader: never a reason to fail
            return []

    def should_stop(self) -> bool:
        return self._stop.is_set()

    def checkpoint_due(self, step: int) -> bool:
        if step < self._next_checkpoint:
            return False
        self._next_checkpoint = (int(step) // self._every + 1) * self._every
        # The algorithm saves into latest once this returns; the one there now is complete.
        try:
            _rotate_checkpoints(Path(self.run_dir))
        except OSError as exc:  # a full disk, say: the training goes on, the save may fail
            self._logger.warning(f"could not keep the previous checkpoint: {exc}")
        # The store follows the checkpoints, so a run killed outright (kill -9, a
        # lost machine) is recorded near where it will resume from.
        try:
            self._store.set_steps_done(self.run_id, self.steps_done)
        except sqlite3.Error as exc:  # a busy store must not stop the training
            self._logger.warning(f"could not record the progress: {type(exc).__name__}: {exc}")
        return True

    def log(self, message: str) -> None:
        self._logger.info(message)

    def run_stage(self, stage: str, *, algo: str, steps: int, variant: str | None = None,
                  sections: dict | None = None) -> StageResult:
        done = [r for r in self._store.stages(self.run_id) if r["stage"] == stage]
        if done and done[-1]["status"] == "finished":
            record = done[-1]
            self.log(f"stage {stage}: run {record['run_id']} finished before; not run again")
        else:
            self._bar.clear()  # the stage shows its own progress
            token = None
            if self._pipeline is not None:
                plan = self._plan()
                names = [p[0] for p in plan]
                k = names.index(stage) if stage in names else len(plan)
                offset = sum(n for _, _, n in plan[:k])
                token = _PIPELINE.set((self._pipeline, offset,
                                       f"stage {k + 1} of {len(plan) + 1}: {stage}"))
            try:
                if done:
                    self.log(f"stage {stage}: resuming run {done[-1]['run_id']} "
                             f"({done[-1]['status']} at {done[-1]['steps_done']:,} agent-steps)")
                    result = resume(done[-1]["run_id"], results=self._root, pm=self._pm,
                                    registry=self._registry)
                else:
                    r = self._resolved
                    self.log(self.stage_line(stage, algo, steps))
                    given = {k: dict(v) for k, v in (sections or {}).items()}
                    # The run options (evaluation episodes, env copies, threads) are this run's.
                    given["run"] = {**dataclasses.asdict(r.run_config), **given.get("run", {})}
                    spec = RunSpec(task=r.task, algo=algo, backend=r.backend,
                                   variant=variant or r.variant, seed=r.seed, steps=steps,
                                   sections=given)
                    result = run(spec, results=self._root, pm=self._pm, registry=self._registry,
                                 parent=(self.run_id, stage))
            finally:
                if token is not None:
                    _PIPELINE.reset(token)
            record = result.record or self._store.get_run(result.run_id)
            if result.status == "interrupted":
                self._stop.set()
        return StageResult(stage=stage, run_id=record["run_id"], run_dir=record["run_dir"],
                           status=record["status"], error=record.get("error"))

    def stage_line(self, stage: str, algo: str, steps: int) -> str:
        """``stage 1 of 3: expert (ppo, 100,000 agent-steps); then ...``: where a pipeline
        is, from its :meth:`Algorithm.planned_stages` (without a plan: the stage alone)."""
        plan = self._plan()
        names = [p[0] for p in plan]
        r = self._resolved
        own = (r.algo, r.steps)
        if stage not in names:
            return f"stage {stage} ({algo}, {steps:,} agent-steps), then this run's own " \
                   f"training ({own[0]}, {own[1]:,} agent-steps)"
        k = names.index(stage)
        later = [f"{s} ({a}, {n:,})" for s, a, n in plan[k + 1:]] + \
                [f"this run's own training ({own[0]}, {own[1]:,})"]
        left = sum(n for _, _, n in plan[k + 1:]) + own[1]
        return (f"stage {k + 1} of {len(plan) + 1}: {stage} ({algo}, {steps:,} agent-steps); "
                f"then {', '.join(later)}: {left:,} agent-steps after this stage")

    def close(self) -> None:
        self._bar.close()
        if self._pipeline is not None:
            self._pipeline.close()
        self._metrics.close()


def _rotate_checkpoints(run_dir: Path) -> None:
    """Before a new checkpoint is saved: the complete ``latest`` gets its manifest (if it
    has none yet) and becomes ``previous``, replacing the older one. Two are kept, so a
    ``latest`` cut short by a kill mid-save leaves ``previous`` to resume from."""
    latest, previous = checkpoint_dir(run_dir), previous_checkpoint_dir(run_dir)
    if not latest.is_dir() or not any(latest.iterdir()):
        return
    if not (latest / MANIFEST).exists():
        write_manifest(latest)
    if previous.exists():
        shutil.rmtree(previous)
    latest.rename(previous)


@dataclass
class RunResult:
    run_id: str
    run_dir: Path
    status: str
    exit_code: int
    record: dict
    evaluation: Evaluation | None = None


def _plugins(pm, registry):
    if pm is None or registry is None:
        from harness import plugins

        pm, registry = plugins.get()
    return pm, registry


def run(spec: RunSpec, *, results: str | os.PathLike | None = None, pm=None,
        registry=None, render_mode: str | None = None,
        parent: tuple[str, str] | None = None) -> RunResult:
    """Start a new run: train (unless the algorithm is a fixed policy), evaluate, record.

    UsageError/ConfigError come before anything is written. Failures after
    that do not raise: they are recorded, and ``exit_code`` says 1 (failed) or
    130 (interrupted, resumable with :func:`resume`). ``render_mode="human"`` shows the
    final evaluation in a live window (training is not drawn: it would crawl).
    ``parent`` = (run id, stage) records the run as a stage of another
    (:meth:`RunContext.run_stage`).
    """
    pm, registry = _plugins(pm, registry)
    resolved = resolve(spec, registry)
    check_render_mode(resolved, render_mode)
    root = results_dir(results)
    check_writable(root)
    with open_store(root) as store:  # a file that is no results store: refused here
        reap_crashed(store, root)
        run_id = new_run_id(resolved.task, resolved.algo, resolved.backend, resolved.seed)
        run_dir = run_dir_of(root, run_id)
        run_dir.mkdir(parents=True)
        with one_writer(run_dir, run_id):
            config = resolved.to_config()
            try:
                write_json(run_dir / "config.json", config)
                store.create_run(run_id, task=resolved.task, algo=resolved.algo,
                                 backend=resolved.backend, variant=resolved.variant,
                                 seed=resolved.seed, config=config, run_dir=str(run_dir),
                                 steps_budget=resolved.steps,
                                 parent_run=parent[0] if parent else None,
                                 stage=parent[1] if parent else None)
            except BaseException:  # no directory without its store row
                shutil.rmtree(run_dir, ignore_errors=True)
                raise
            return _execute(resolved, store=store, pm=pm, root=root, run_id=run_id,
                            run_dir=run_dir, resume_from=None, render_mode=render_mode,
                            registry=registry)


def resume(run_id: str, *, results: str | os.PathLike | None = None, pm=None,
           registry=None, render_mode: str | None = None) -> RunResult:
    """Continue an interrupted (or failed) run from its latest checkpoint to its budget.

    Everything already stored stays; new metric rows and the evaluation are added.
    """
    pm, registry = _plugins(pm, registry)
    root = results_dir(results)
    if not store_path(root).exists():
        raise UsageError(f"no results store at {store_path(root)}; nothing to resume "
                         "(pass --results DIR where the run was recorded)")
    check_writable(root)
    with open_store(root) as store:
        stored = load_run(store, run_id, root)
        if not stored.run_dir.is_dir():
            raise UsageError(f"run {run_id!r} has no directory any more ({stored.run_dir}); "
                             "nothing to resume from")
        # The lock first: a run that another process is writing says "running" and may
        # finish meanwhile; its status is read once it is ours.
        reap_crashed(store, root)
        with one_writer(stored.run_dir, run_id):
            record = store.get_run(run_id)
            if record["status"] == "finished":
                raise UsageError(f"run {run_id!r} is already finished; start a new run instead")
            resolved = resolve(RunSpec.from_config(stored.config), registry)
            check_render_mode(resolved, render_mode)
            return _execute(resolved, store=store, pm=pm, root=root, run_id=run_id,
                            run_dir=stored.run_dir, resume_from=record, render_mode=render_mode,
                            registry=registry)


def _resume_hint(run_id: str, root: Path) -> str:
    flag = "" if root == results_dir(None) else f" --results {root}"
    return f"harness run --resume {run_id}{flag}"




def _evaluation_envs(resolved: Resolved, render_mode: str | None):
    """``make_env`` of the final evaluation: drawn in ``render_mode`` when one is asked for."""
    if render_mode is None:
        return resolved.make_env
    return functools.partial(resolved.make_env, render_mode=render_mode)


class CheckpointError(Exception):
    """A checkpoint that cannot be loaded; the message names it and what is wrong."""


def _load_checkpoint(algorithm: Algorithm, checkpoint: Path) -> None:
    """``algorithm.load(checkpoint)``; a failure names the checkpoint, and a file of it
    that is not valid JSON by name (an algorithm's own error would name neither)."""
    try:
        algorithm.load(str(checkpoint))
    except Exception as exc:
        if isinstance(exc, json.JSONDecodeError):
            for path in sorted(checkpoint.rglob("*.json")):
                try:
                    json.loads(path.read_text(encoding="utf-8"))
                except (ValueError, OSError):
                    raise CheckpointError(f"checkpoint {checkpoint}: "
                                          f"{path.relative_to(checkpoint)} is not valid JSON "
                                          f"({exc})") from exc
        raise CheckpointError(f"checkpoint {checkpoint} could not be loaded: "
                              f"{type(exc).__name__}: {exc}") from exc


def _load_good_checkpoint(algorithm: Algorithm, build, run_dir: Path,
                          logger) -> tuple[Algorithm, Path | None]:
    """Load ``checkpoints/latest`` when it matches its manifest (or, having none, when
    it loads), else ``checkpoints/previous``; returns the algorithm (a fresh one from
    ``build()`` after a failed load) and the checkpoint loaded, None when there is none.

    A ``latest`` that is not used is moved to ``checkpoints/rejected`` with a log line
    saying what was wrong; with no ``previous`` to fall back to, a CheckpointError."""
    latest, previous = checkpoint_dir(run_dir), previous_checkpoint_dir(run_dir)
    if not latest.exists() and not previous.exists():
        return algorithm, None
    if latest.exists():
        problem = verify_checkpoint(latest)
        if problem is None or problem == NO_MANIFEST:
            try:
                _load_checkpoint(algorithm, latest)
                return algorithm, latest
            except CheckpointError as exc:
                if not previous.exists():
                    raise
                problem = (f"{problem} and " if problem else "") + str(exc)
                algorithm = build()  # a load that failed may have left half a state
        elif not previous.exists():
            raise CheckpointError(f"checkpoint {latest} is corrupted: {problem}; there is no "
                                  "previous checkpoint to fall back to")
    else:
        problem = "it is missing"
    try:
        wrong = verify_checkpoint(previous)
        if wrong is not None and wrong != NO_MANIFEST:
            raise CheckpointError(f"checkpoint {previous} is corrupted: {wrong}")
        _load_checkpoint(algorithm, previous)
    except CheckpointError as exc:
        raise CheckpointError(f"checkpoint {latest} is not usable ({problem}), nor is the "
                              f"previous one: {exc}") from exc
    moved = ""
    if latest.exists():  # kept for a look, out of the way of the next checkpoint
        rejected = rejected_checkpoint_dir(run_dir)
        if rejected.exists():
            shutil.rmtree(rejected)
        latest.rename(rejected)
        moved = f"; it is now {rejected}"
    logger.warning(f"checkpoint {latest} is not usable ({problem}){moved}; resuming from the "
                   f"previous checkpoint {previous}")
    return algorithm, previous


def _continue_from(step: int, *, run_dir: Path, store, run_id: str, logger) -> None:
    """Make a resumed run a clean continuation of its checkpoint at agent-step ``step``.

    Training reports past the checkpoint were made by the process that died (or
    was stopped) after it; the resumed run makes them again, so they go, from
    ``metrics.jsonl`` and from the store, and the curves stay monotone with one
    row per (step, key).
    """
    dropped = drop_metrics_after(run_dir, step)
    dropped_rows = store.drop_metrics_after(run_id, step)
    from leaderboard.store import TRAINING_PROTOCOL

    evaluations = store.drop_evaluations_after(run_id, TRAINING_PROTOCOL, step)
    if evaluations:
        logger.info(f"dropped {evaluations} evaluation(s) during training past the "
                    f"checkpoint's {step:,} agent-steps; training makes them again")
    store.set_steps_done(run_id, step)
    if dropped or dropped_rows:
        logger.info(f"dropped {dropped} report(s) past the checkpoint's {step:,} agent-steps "
                    f"({dropped_rows} stored metric rows); training repeats them")


def rating_opponents(resolved: Resolved, registry) -> list[str]:
    """Who a finished run of a competitive task plays to be rated: the fixed players the task
    supports (``random``, ``heuristic``) and the reference players of its task, variant and
    backend (``ref:NAME``, where ``reference/`` holds any)."""
    from harness.run.matches import FIXED_PLAYERS

    out = []
    for name in FIXED_PLAYERS:
        cls = registry.algorithms.get(name)
        if cls is not None and not cls.supports(resolved.task_cls, resolved.task_config,
                                                None):
            out.append(name)
    try:
        from harness.run import reference
    except ImportError:  # a harness without reference results
        return out
    try:
        found = reference.entries()
    except Exception:  # reference results are an extra: never a reason to fail a run
        found = []
    for entry in found:
        if (entry.task == resolved.task and entry.variant == resolved.variant
                and entry.backend == resolved.backend and entry.algo not in FIXED_PLAYERS
                and entry.status == "finished" and not getattr(entry, "quoted", False)):
            out.append(f"ref:{entry.name}")
    return out


def _rate_finished(run_id: str, resolved: Resolved, root: Path, registry, logger) -> None:
    """``run.rating_games`` games against each of :func:`rating_opponents`, recorded as
    matches, then the run's rating among every player of the task in the store and its win
    rate against ``random``, printed. Runs after the run is recorded ``finished`` and outside
    its signal handling: Ctrl-C ends the rating (the games played so far stay), not the run.
    """
    games = resolved.run_config.rating_games
    if games <= 0:
        return
    from harness.run.matches import match
    from leaderboard.ratings import bradley_terry, games_from_matches, wilson_interval

    seed = eval_seed_of(resolved)
    results = {}
    try:
        for opponent in rating_opponents(resolved, registry):
            logger.info(f"rating: {games} games against {opponent}")
            try:
                played = match(run_id, opponent, games=games, seed=seed, results=root,
                               registry=registry)
            except Exception as exc:  # an opponent that cannot play: the others still do
                logger.warning(f"rating: could not play {opponent}: {type(exc).__name__}: {exc}")
                continue
            results[opponent] = played
            if not played.complete:
                logger.warning(f"rating stopped after {len(played.games)} games against "
                               f"{opponent}; rate it later with: harness match {run_id} "
                               f"{opponent} --games {games}")
                break
    except KeyboardInterrupt:
        logger.warning("rating stopped; the games played so far are recorded")
    if not results:
        return
    with open_store(root) as store:
        matches = store.matches(task=resolved.task)
    ratings = bradley_terry(games_from_matches(matches), anchor="random")
    parts = []
    for opponent, played in results.items():
        n = len(played.games)
        wins = sum(1 for g in played.games if g["winner"] == "a")
        draws = sum(1 for g in played.games if g["winner"] == "draw")
        low, high = wilson_interval(wins + 0.5 * draws, n) if n else (float("nan"),) * 2
        parts.append(f"against {opponent} {wins + 0.5 * draws:g} of {n} "
                     f"({100 * (wins + 0.5 * draws) / max(n, 1):.1f} %, Wilson 95 % "
                     f"{100 * low:.0f}–{100 * high:.0f} %)")
    rating = ratings.rating.get(run_id)
    print(f"{run_id}: rated {rating:.0f} ({ratings.anchor}; {ratings.games.get(run_id, 0)} "
          f"games in {store_path(root)}); {'; '.join(parts)}", flush=True)


PROVENANCE = "provenance.jsonl"
"""One line per process that wrote the run: when, which code (git commit, uncommitted
changes), which machine and software; an archive carries it with the run."""


def _record_provenance(run_dir: Path, event: str, logger) -> None:
    try:
        from harness.run.archive import _git, machine

        line = {"event": event, "time": datetime.datetime.now().astimezone()
                .isoformat(timespec="seconds"), "pid": os.getpid(),
                "git_commit": _git("rev-parse", "HEAD"),
                "uncommitted_changes": bool(_git("status", "--porcelain",
                                                 "--untracked-files=no")),
                **machine()}
        with open(run_dir / PROVENANCE, "a", encoding="utf-8") as f:
            f.write(json.dumps(plain(line)) + "\n")
    except Exception as exc:  # provenance is a record, never a reason to stop a run
        logger.warning(f"could not record the provenance: {type(exc).__name__}: {exc}")


def _execute(resolved: Resolved, *, store, pm, root: Path, run_id: str, run_dir: Path,
             resume_from: dict | None, render_mode: str | None = None,
             registry=None) -> RunResult:
    logger = _open_log(run_dir, run_id)
    _record_provenance(run_dir, "start" if resume_from is None else "resume", logger)
    stop = _StopFlag()
    checkpoint = checkpoint_dir(run_dir)
    ctx = None
    algorithm = None
    evaluation = None
    started = False  # the algorithm is built and its checkpoint (if any) loaded
    status, error = "running", None
    try:
        if resume_from is not None:
            logger.info(f"resuming {run_id} (was {resume_from['status']} at "
                        f"{resume_from['steps_done']:,} of {resolved.steps:,} agent-steps)")
            store.set_status(run_id, "running", steps_done=resume_from["steps_done"])
        else:
            budget = (f"{resolved.steps:,} agent-steps" if resolved.algo_cls.trains
                      else "a fixed policy, no training")
            logger.info(f"run {run_id}: {resolved.algo} on {resolved.task} "
                        f"(variant {resolved.variant}, backend {resolved.backend}, "
                        f"seed {resolved.seed}, {budget}); results in {run_dir}")
        with _stop_on_signals(stop, logger):
            def build() -> Algorithm:
                return resolved.algo_cls(resolved.algo_config, resolved.make_env, resolved.seed)

            allocator.tune_allocator()  # before the algorithm starts its worker processes
            algorithm = build()
            threads = apply_threads(resolved.run_config.threads, algorithm.worker_processes())
            logger.debug(f"torch/BLAS threads per process: {threads} "
                         f"({algorithm.worker_processes()} worker process(es), "
                         f"{usable_cores()} usable cores)")
            logger.debug(f"glibc malloc: {allocator.describe()}")
            if resume_from is not None and resolved.algo_cls.trains:
                algorithm, loaded = _load_good_checkpoint(algorithm, build, run_dir, logger)
                if loaded is not None:
                    # Algorithm.load restores steps_done; the stored count covers
                    # algorithms that do not keep one (not after a fall-back: it is newer).
                    if loaded == checkpoint:
                        algorithm.steps_done = algorithm.steps_done or resume_from["steps_done"]
                    logger.info(f"loaded checkpoint {loaded} "
                                f"({algorithm.steps_done:,} agent-steps)")
                else:
                    logger.info("no checkpoint was saved; training starts from scratch")
                _continue_from(algorithm.steps_done, run_dir=run_dir, store=store,
                               run_id=run_id, logger=logger)
            started = True
            ctx = _Context(run_id=run_id, run_dir=run_dir, resolved=resolved, store=store,
                           logger=logger, stop=stop, algorithm=algorithm, root=root, pm=pm,
                           registry=registry)
            if resolved.algo_cls.trains and algorithm.steps_done < resolved.steps:
                algorithm.learn(ctx)
            if not stop.is_set():
                algorithm.save(str(final_dir(run_dir)))
                logger.info(f"evaluating over {resolved.run_config.eval_episodes} episodes")
                with Progress(resolved.run_config.eval_episodes, "evaluation",
                              enabled=resolved.run_config.progress) as bar:
                    evaluation = evaluate(algorithm, _evaluation_envs(resolved, render_mode),
                                          episodes=resolved.run_config.eval_episodes,
                                          seed=eval_seed_of(resolved),
                                          should_stop=stop.is_set, on_episode=bar.update,
                                          # one window, not one per episode in flight
                                          in_flight=1 if render_mode == "human" else IN_FLIGHT)
            if stop.is_set():
                if resolved.algo_cls.trains:
                    _rotate_checkpoints(run_dir)
                    algorithm.save(str(checkpoint))
                    write_manifest(checkpoint)  # its save has ended: it is complete
                status = "interrupted"
            else:
                status = "finished"
    except _SetupInterrupted:
        status, error = "interrupted", "stopped during set-up; resumes from the last checkpoint"
    except KeyboardInterrupt:
        status, error = "interrupted", "aborted by a second signal; resumes from the last checkpoint"
    except Exception as exc:
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        logger.debug(traceback.format_exc())
    finally:
        if ctx is not None:
            ctx.close()
    if started or resume_from is None:
        steps_done = algorithm.steps_done if algorithm is not None else 0
    else:  # a resume that failed before training (say, a bad checkpoint): its progress stays
        steps_done = resume_from["steps_done"]

    try:
        if status == "finished":
            write_json(run_dir / "eval.json", {
                "run_id": run_id, "episodes": evaluation.episodes, "seeds": evaluation.seeds,
                "mean": evaluation.mean(), "std": evaluation.std()})
            store.add_evaluation(run_id, evaluation.episodes, seeds=evaluation.seeds)
        store.set_status(run_id, status, error=error, steps_done=steps_done)
        record = store.get_run(run_id)
    except Exception as exc:  # e.g. the disk filled up: say so, keep the exit code honest
        logger.error(f"could not record the run: {type(exc).__name__}: {exc}")
        logger.debug(traceback.format_exc())
        _close_log(logger)
        return RunResult(run_id, run_dir, "failed", EXIT_FAILED, {}, evaluation)

    if status == "finished":
        exit_code = EXIT_OK
        logger.debug(f"evaluation means: {evaluation.mean()}")
        print(f"{run_id}: finished; {_means_text(resolved, evaluation)} (mean of "
              f"{len(evaluation.episodes)} evaluation episodes); results in {run_dir}", flush=True)
        if (resolved.task_cls.competitive and resolved.algo_cls.trains
                and not record.get("parent_run")):
            _rate_finished(run_id, resolved, root, registry, logger)
    elif status == "interrupted":
        exit_code = EXIT_INTERRUPTED
        if record.get("parent_run"):  # one resume command: the pipeline's, which follows
            logger.warning(f"stage {record.get('stage')} interrupted at {steps_done:,} of "
                           f"{resolved.steps:,} agent-steps; resuming run "
                           f"{record['parent_run']} resumes it")
        else:
            logger.warning(f"interrupted at {steps_done:,} of {resolved.steps:,} agent-steps; "
                           f"resume with: {_resume_hint(run_id, root)}")
    else:
        exit_code = EXIT_FAILED
        logger.error(f"run {run_id} failed: {error} (traceback in {run_dir / 'log.txt'})")

    try:
        pm.hook.harness_run_finished(run_dir=str(run_dir), record=record)
    except Exception as exc:  # a reporting plugin must not change the run's outcome
        logger.warning(f"a harness_run_finished hook failed: {type(exc).__name__}: {exc}")
        logger.debug(traceback.format_exc())
    _close_log(logger)
    return RunResult(run_id, run_dir, status, exit_code, record, evaluation)


def resume_archive(path: str | os.PathLike, *, results: str | os.PathLike | None = None,
                   pm=None, registry=None, render_mode: str | None = None):
    """Import the archive of an unfinished run (:func:`import_archive`) and continue it from
    its checkpoint (:func:`resume`); a finished one is a UsageError."""
    from harness.run.archive import import_archive, load_archive

    archive = load_archive(path)
    if archive.run.status == "finished":
        raise UsageError(f"run {archive.run_id!r} of archive {archive.path} is finished: there "
                         f"is nothing to resume (`harness archive --import {archive.path}` adds "
                         "it to the leaderboard)")
    imported = import_archive(archive, results)
    return resume(archive.run_id, results=imported.root, pm=pm, registry=registry,
                  render_mode=render_mode)
