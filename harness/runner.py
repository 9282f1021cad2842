"""Running one experiment: resolve what was asked, train, checkpoint, evaluate, record.

What lives here: :class:`RunSpec` (what the user asked for, from flags, a TOML
file and ``--set``), :func:`resolve` (names to classes, sections to typed
configs, refusing pairs that cannot work before anything is trained),
:func:`run` and :func:`resume` (the run life cycle), and :func:`evaluate`
(episodes of a policy, reusable by other commands), and :func:`match` (head-to-head
games of two policies on a competitive task, recorded in the store).

What must not: anything particular to a task or an algorithm, and command-line
parsing (that is :mod:`harness.cli`).

Results layout, under the results directory (``--results`` > ``$HARNESS_RESULTS``
> ``./results``)::

    leaderboard.sqlite            every run, metric row and evaluation
    runs/<run_id>/config.json     everything resolved, defaults included
    runs/<run_id>/log.txt         the run's log, tracebacks included
    runs/<run_id>/metrics.jsonl   one JSON object per report: step + metrics
    runs/<run_id>/checkpoints/latest/   what Algorithm.save wrote last while training
    runs/<run_id>/final/          the trained policy
    runs/<run_id>/eval.json       the final evaluation, one summary per episode
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import logging
import math
import os
import secrets
import signal
import sys
import threading
import tomllib
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

import harness
from harness import config as hconfig
from harness.api import Algorithm, RunConfig, RunContext, Task
from harness.config import ConfigError
from harness.errors import UsageError

RESULTS_ENV = "HARNESS_RESULTS"
STORE_NAME = "leaderboard.sqlite"
DEFAULT_STEPS = 100_000
"""Training budget in agent-steps when neither ``--steps`` nor ``Algorithm.default_steps`` says."""

RUN_KEYS = ("task", "algo", "backend", "variant", "seed", "steps")
"""What a run is of: flags, top-level TOML keys, or keys of the ``[run]`` section."""

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130


# --- where results go -------------------------------------------------------

def results_dir(path: str | os.PathLike | None = None) -> Path:
    """The results directory: ``path`` if given, else ``$HARNESS_RESULTS``, else ``./results``."""
    chosen = path if path else (os.environ.get(RESULTS_ENV) or "results")
    return Path(chosen).expanduser().resolve()


def store_path(results: str | os.PathLike | None = None) -> Path:
    return results_dir(results) / STORE_NAME


def open_store(results: str | os.PathLike | None = None):
    """The results store of a results directory (created when missing)."""
    from leaderboard.store import Store  # imported here: `harness list` needs no SQLite

    return Store(store_path(results))


def new_run_id(task: str, algo: str, backend: str, seed: int) -> str:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return f"{task}-{algo}-{backend}-s{seed}-{stamp}-{secrets.token_hex(2)}"


# --- what was asked ---------------------------------------------------------

@dataclass
class RunSpec:
    """A run as asked for: names may be missing (defaults come in :func:`resolve`);
    ``sections`` maps a config section to raw values (strings from ``--set`` are fine)."""

    task: str | None = None
    algo: str | None = None
    backend: str | None = None
    variant: str | None = None
    seed: int | str | None = None
    steps: int | str | None = None
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def from_sources(cls, *, config_file: str | os.PathLike | None = None,
                     sets: list[str] | None = None, **names: Any) -> RunSpec:
        """Combine a TOML file, ``--set`` pairs and flags; later ones win in that order.

        ``names`` are the flags (``task=``, ``algo=``, ...); None means "not given".
        """
        unknown = set(names) - set(RUN_KEYS)
        if unknown:
            raise TypeError(f"unknown run keys {sorted(unknown)}")
        spec = cls()
        if config_file is not None:
            top, sections = load_config_file(config_file)
            spec._take(top)
            spec.sections = sections
        spec.sections = hconfig.merge(spec.sections, hconfig.parse_sets(sets))
        # [run] may also name the run (TOML cannot hold both `task = "x"` and a [task] table).
        run_section = spec.sections.get("run", {})
        spec._take({k: run_section.pop(k) for k in RUN_KEYS if k in run_section})
        spec._take({k: v for k, v in names.items() if v is not None})
        return spec

    def _take(self, values: dict[str, Any]) -> None:
        for key, value in values.items():
            setattr(self, key, value)

    @classmethod
    def from_config(cls, config: dict) -> RunSpec:
        """The spec that a run's ``config.json`` (see :meth:`Resolved.to_config`) describes."""
        return cls(**{k: config[k] for k in RUN_KEYS},
                   sections={k: dict(v) for k, v in config["sections"].items()})


def load_config_file(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, dict]]:
    """Read a TOML run file into (top-level run keys, sections)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise UsageError(f"config file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from None
    top, sections = {}, {}
    for key, value in data.items():
        if isinstance(value, dict):
            sections[key] = value
        elif key in RUN_KEYS:
            top[key] = value
        else:
            raise ConfigError(
                f"config file {str(path)!r}: unknown top-level key {key!r}; top-level keys "
                f"are {', '.join(RUN_KEYS)}, options go in sections such as [task] or [run]")
    return top, sections


# --- resolving names and configs -------------------------------------------

@dataclass
class _NoOptions:
    """Stands in for a plugin class that declares no ``Config``."""


def config_class(cls: type) -> type:
    return getattr(cls, "Config", None) or _NoOptions


def plugin_errors(registry) -> dict[str, str]:
    """Plugins that failed to load or register: name -> one-line error."""
    return {k: v for k, v in registry.errors.items() if not k.endswith(".traceback")}


def _lookup(registry, kind: str, name: str) -> type:
    try:
        return getattr(registry, kind)(name)
    except UsageError as exc:
        failed = plugin_errors(registry)
        if failed:
            note = "; ".join(f"{n} ({e})" for n, e in failed.items())
            raise UsageError(f"{exc} (plugins that failed to load: {note})") from None
        raise


def backend_supports(backend_cls: type, task_cls: type) -> str | None:
    """None when the backend offers every feature the task needs, else why not."""
    missing = set(getattr(task_cls, "required_features", ())) - set(
        getattr(backend_cls, "features", ()))
    if missing:
        return (f"backend {backend_cls.name!r} lacks the feature(s) "
                f"{', '.join(sorted(missing))} that task {task_cls.name!r} needs")
    return None


def fitting_backends(registry, task_cls: type) -> list[str]:
    return [n for n, b in registry.backends.items() if backend_supports(b, task_cls) is None]


def fitting_algorithms(registry, task_cls: type) -> list[str]:
    return [n for n, a in registry.algorithms.items() if a.supports(task_cls) is None]


@dataclass
class Resolved:
    """A run with every name looked up and every option typed and defaulted."""

    task_cls: type[Task]
    algo_cls: type[Algorithm]
    backend_cls: type
    variant: str
    seed: int
    steps: int
    task_config: Any
    backend_config: Any
    run_config: RunConfig
    algo_config: Any

    @property
    def task(self) -> str:
        return self.task_cls.name

    @property
    def algo(self) -> str:
        return self.algo_cls.name

    @property
    def backend(self) -> str:
        return self.backend_cls.name

    def make_env(self, seed: int | None = None, render_mode: str | None = None) -> Task:
        """A fresh task instance with this run's options, its RNG seeded with ``seed``."""
        env = self.task_cls(backend=self.backend_cls, variant=self.variant,
                            config=self.task_config, backend_config=self.backend_config,
                            render_mode=render_mode)
        if seed is not None:
            env.reset(seed=seed)
        return env

    def to_config(self) -> dict:
        """What ``config.json`` holds: enough to rebuild this exact run."""
        return {
            "harness_version": harness.__version__,
            "task": self.task, "algo": self.algo, "backend": self.backend,
            "variant": self.variant, "seed": self.seed, "steps": self.steps,
            "sections": {
                "task": dataclasses.asdict(self.task_config),
                "backend": dataclasses.asdict(self.backend_config),
                "run": dataclasses.asdict(self.run_config),
                self.algo: dataclasses.asdict(self.algo_config),
            },
        }


def resolve(spec: RunSpec, registry) -> Resolved:
    """Look up names, apply defaults, type-check every option, refuse unworkable pairs.

    Raises UsageError (unknown name, a pair that cannot work) or ConfigError
    (bad option) before anything is built or trained.
    """
    if not spec.task:
        raise UsageError("no task given: use --task NAME (see `harness list tasks`)")
    if not spec.algo:
        raise UsageError("no algorithm given: use --algo NAME (see `harness list algos`)")
    task_cls = _lookup(registry, "task", spec.task)
    algo_cls = _lookup(registry, "algorithm", spec.algo)

    if spec.backend:
        backend_cls = _lookup(registry, "backend", spec.backend)
        why = backend_supports(backend_cls, task_cls)
        if why:
            raise UsageError(why)
    else:
        fitting = fitting_backends(registry, task_cls)
        if not fitting:
            raise UsageError(f"no registered backend can run task {task_cls.name!r} "
                             f"(registered: {', '.join(registry.backends) or 'none'})")
        backend_cls = registry.backends[fitting[0]]

    variants = list(getattr(task_cls, "variants", {}) or {})
    variant = spec.variant or (variants[0] if variants else "default")
    if variant not in (variants or ["default"]):
        raise UsageError(f"unknown variant {variant!r} of task {task_cls.name!r}; valid "
                         f"variants: {', '.join(variants) or '(none)'}")

    why = algo_cls.supports(task_cls)
    if why:
        raise UsageError(why)

    seed = hconfig.coerce(0 if spec.seed is None else spec.seed, int, "seed")
    if spec.steps is None:
        steps = getattr(algo_cls, "default_steps", DEFAULT_STEPS) if algo_cls.trains else 0
    else:
        steps = hconfig.coerce(spec.steps, int, "steps")
        if steps < 0:
            raise ConfigError(f"bad value for 'steps': {steps}; expected a number >= 0")

    sections = dict(spec.sections)
    if "algo" in sections:  # `--set algo.x=1` means the chosen algorithm's section
        sections.setdefault(algo_cls.name, {}).update(sections.pop("algo"))
    classes = {"task": config_class(task_cls), "backend": config_class(backend_cls),
               "run": RunConfig, algo_cls.name: config_class(algo_cls)}
    unknown = [s for s in sections if s not in classes]
    if unknown:
        raise ConfigError(f"unknown config section {unknown[0]!r}; valid sections for this "
                          f"run: {', '.join(classes)} (and 'algo' for {algo_cls.name!r})")
    built = {s: hconfig.build(cls, sections.get(s), s) for s, cls in classes.items()}
    return Resolved(task_cls=task_cls, algo_cls=algo_cls, backend_cls=backend_cls,
                    variant=variant, seed=seed, steps=steps, task_config=built["task"],
                    backend_config=built["backend"], run_config=built["run"],
                    algo_config=built[algo_cls.name])


# --- evaluation -------------------------------------------------------------

@dataclass
class Evaluation:
    """Episode summaries of one policy; ``complete`` is False if it was stopped early."""

    episodes: list[dict[str, Any]]
    seeds: list[int]
    complete: bool = True

    def mean(self) -> dict[str, float]:
        return _aggregate(self.episodes, np.mean)

    def std(self) -> dict[str, float]:
        return _aggregate(self.episodes, np.std)


def _aggregate(episodes: list[dict], fn) -> dict[str, float]:
    values: dict[str, list[float]] = {}
    for episode in episodes:
        for key, value in episode.items():
            if isinstance(value, (int, float, np.number, np.bool_)):
                values.setdefault(key, [])
                if math.isfinite(float(value)):
                    values[key].append(float(value))
    return {k: float(fn(v)) if v else math.nan for k, v in values.items()}


def evaluate(policy: Algorithm | Callable[[Task, dict], dict], make_env: Callable[[int], Task],
             *, episodes: int, seed: int,
             should_stop: Callable[[], bool] | None = None) -> Evaluation:
    """Play ``episodes`` episodes (seeds ``seed``, ``seed+1``, ...) with ``policy``.

    ``policy`` is an :class:`Algorithm` (its ``act``) or any ``act(env, observations)``.
    Each episode runs until ``env.agents`` is empty; its ``env.episode_summary()``
    is collected. ``should_stop`` is polled every step; when it turns true the
    episodes finished so far come back with ``complete=False``.
    """
    act = policy.act if hasattr(policy, "act") else policy
    env = make_env(seed)
    out = Evaluation([], [])
    try:
        for i in range(episodes):
            observations, _ = env.reset(seed=seed + i)
            while env.agents:
                if should_stop is not None and should_stop():
                    out.complete = False
                    return out
                observations, *_ = env.step(act(env, observations))
            out.episodes.append(dict(env.episode_summary()))
            out.seeds.append(seed + i)
    finally:
        env.close()
    return out


# --- the run life cycle -----------------------------------------------------

def _plain(value: Any) -> Any:
    """A JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_plain(data), indent=2, sort_keys=False) + "\n")
    tmp.replace(path)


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


@contextmanager
def _stop_on_signals(stop: threading.Event, logger: logging.Logger) -> Iterator[None]:
    """SIGINT/SIGTERM set ``stop`` (the run saves and exits); a second one aborts at once."""
    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
        logger.warning(f"{signal.Signals(signum).name}: stopping soon and saving a checkpoint "
                       "(send it again to abort without saving)")

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, handler)
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


class _Context(RunContext):
    """The :class:`RunContext` an algorithm trains with."""

    def __init__(self, *, run_id: str, run_dir: Path, resolved: Resolved, store,
                 logger: logging.Logger, stop: threading.Event, steps_done: int):
        self.run_id = run_id
        self.run_dir = str(run_dir)
        self.seed = resolved.seed
        self.total_steps = resolved.steps
        self.n_envs = resolved.run_config.n_envs
        self.steps_done = steps_done
        self._store = store
        self._logger = logger
        self._stop = stop
        self._every = max(1, resolved.run_config.checkpoint_every)
        self._next_checkpoint = (steps_done // self._every + 1) * self._every
        self._metrics = open(run_dir / "metrics.jsonl", "a", encoding="utf-8")
        self._bar = None
        if resolved.run_config.progress and resolved.steps > 0 and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=resolved.steps, initial=steps_done, unit="step",
                             unit_scale=True, dynamic_ncols=True, leave=False,
                             desc=f"{resolved.algo} on {resolved.task}")

    def report(self, step: int, metrics: dict[str, float]) -> None:
        row = _plain({"step": int(step), **metrics})
        self._metrics.write(json.dumps(row) + "\n")
        self._metrics.flush()
        self._store.add_metrics(self.run_id, int(step), metrics)
        self.progress(step)

    def progress(self, step: int) -> None:
        self.steps_done = max(self.steps_done, int(step))
        if self._bar is not None and self.steps_done > self._bar.n:
            self._bar.update(self.steps_done - self._bar.n)

    def should_stop(self) -> bool:
        return self._stop.is_set()

    def checkpoint_due(self, step: int) -> bool:
        if step < self._next_checkpoint:
            return False
        self._next_checkpoint = (int(step) // self._every + 1) * self._every
        return True

    def log(self, message: str) -> None:
        self._logger.info(message)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self._metrics.close()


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
        registry=None) -> RunResult:
    """Start a new run: train (unless the algorithm is a fixed policy), evaluate, record.

    UsageError/ConfigError come before anything is written. Failures after
    that do not raise: they are recorded, and ``exit_code`` says 1 (failed) or
    130 (interrupted, resumable with :func:`resume`).
    """
    pm, registry = _plugins(pm, registry)
    resolved = resolve(spec, registry)
    root = results_dir(results)
    run_id = new_run_id(resolved.task, resolved.algo, resolved.backend, resolved.seed)
    run_dir = root / "runs" / run_id
    run_dir.mkdir(parents=True)
    config = resolved.to_config()
    _write_json(run_dir / "config.json", config)
    with open_store(root) as store:
        store.create_run(run_id, task=resolved.task, algo=resolved.algo,
                         backend=resolved.backend, variant=resolved.variant,
                         seed=resolved.seed, config=config, run_dir=str(run_dir),
                         steps_budget=resolved.steps)
        return _execute(resolved, store=store, pm=pm, root=root, run_id=run_id,
                        run_dir=run_dir, resume_from=None)


def resume(run_id: str, *, results: str | os.PathLike | None = None, pm=None,
           registry=None) -> RunResult:
    """Continue an interrupted (or failed) run from its latest checkpoint to its budget.

    Everything already stored stays; new metric rows and the evaluation are added.
    """
    pm, registry = _plugins(pm, registry)
    root = results_dir(results)
    if not store_path(root).exists():
        raise UsageError(f"no results store at {store_path(root)}; nothing to resume "
                         "(pass --results DIR where the run was recorded)")
    with open_store(root) as store:
        try:
            record = store.get_run(run_id)
        except KeyError:
            known = [r["run_id"] for r in store.runs()][-5:]
            hint = f"; latest runs: {', '.join(known)}" if known else ""
            raise UsageError(f"no run {run_id!r} in {store_path(root)}{hint}") from None
        if record["status"] == "finished":
            raise UsageError(f"run {run_id!r} is already finished; start a new run instead")
        run_dir = Path(record["run_dir"] or "")
        if not run_dir.is_dir():
            run_dir = root / "runs" / run_id
        config_file = run_dir / "config.json"
        config = json.loads(config_file.read_text()) if config_file.exists() else record["config"]
        resolved = resolve(RunSpec.from_config(config), registry)
        return _execute(resolved, store=store, pm=pm, root=root, run_id=run_id,
                        run_dir=run_dir, resume_from=record)


def _resume_hint(run_id: str, root: Path) -> str:
    flag = "" if root == results_dir(None) else f" --results {root}"
    return f"harness run --resume {run_id}{flag}"


def _execute(resolved: Resolved, *, store, pm, root: Path, run_id: str, run_dir: Path,
             resume_from: dict | None) -> RunResult:
    logger = _open_log(run_dir, run_id)
    stop = threading.Event()
    checkpoint = run_dir / "checkpoints" / "latest"
    steps_done = 0
    ctx = None
    algorithm = None
    evaluation = None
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
            algorithm = resolved.algo_cls(resolved.algo_config, resolved.make_env,
                                          resolved.seed)
            if resume_from is not None and resolved.algo_cls.trains:
                if checkpoint.exists():
                    algorithm.load(str(checkpoint))
                    # Algorithm.load restores steps_done; the stored count covers
                    # algorithms that do not keep one.
                    steps_done = algorithm.steps_done or resume_from["steps_done"]
                    logger.info(f"loaded checkpoint {checkpoint} ({steps_done:,} agent-steps)")
                else:
                    logger.info("no checkpoint was saved; training starts from scratch")
            ctx = _Context(run_id=run_id, run_dir=run_dir, resolved=resolved, store=store,
                           logger=logger, stop=stop, steps_done=steps_done)
            if resolved.algo_cls.trains and ctx.steps_done < resolved.steps:
                algorithm.learn(ctx)
            steps_done = max(ctx.steps_done, algorithm.steps_done or 0)
            if not stop.is_set():
                algorithm.save(str(run_dir / "final"))
                logger.info(f"evaluating over {resolved.run_config.eval_episodes} episodes")
                evaluation = evaluate(algorithm, resolved.make_env,
                                      episodes=resolved.run_config.eval_episodes,
                                      seed=resolved.run_config.eval_seed,
                                      should_stop=stop.is_set)
            if stop.is_set():
                if resolved.algo_cls.trains:
                    algorithm.save(str(checkpoint))
                status = "interrupted"
            else:
                status = "finished"
    except KeyboardInterrupt:
        status, error = "interrupted", "aborted by a second signal; resumes from the last checkpoint"
        steps_done = max(steps_done, ctx.steps_done if ctx else 0)
    except Exception as exc:
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        steps_done = max(steps_done, ctx.steps_done if ctx else 0)
        logger.debug(traceback.format_exc())
    finally:
        if ctx is not None:
            ctx.close()

    try:
        if status == "finished":
            _write_json(run_dir / "eval.json", {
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
        means = evaluation.mean()
        shown = [m.key for m in resolved.task_cls.ranking]
        shown += [k for k in ("success", "length", "return_mean") if k not in shown]
        parts = [f"{k} {means[k]:.4g}" for k in shown if k in means]
        logger.debug(f"evaluation means: {means}")
        print(f"{run_id}: finished; {', '.join(parts)} (mean of {len(evaluation.episodes)} "
              f"evaluation episodes); results in {run_dir}", flush=True)
    elif status == "interrupted":
        exit_code = EXIT_INTERRUPTED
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


# --- head-to-head matches ---------------------------------------------------

FIXED_PLAYERS = ("random", "heuristic")
"""Players named by algorithm instead of by run id; they anchor competitive ratings."""


@dataclass
class MatchResult:
    """The games of one :func:`match`; ``complete`` is False if it was interrupted."""

    task: str
    player_a: str
    player_b: str
    games: list[dict]
    """Per game: ``side_a``, ``winner`` ('a', 'b' or 'draw'), ``score_a``, ``score_b``,
    ``length``, ``seed``, as recorded in the store's matches table."""
    complete: bool = True

    def count(self, winner: str) -> int:
        return sum(1 for g in self.games if g["winner"] == winner)


def _run_player(name: str, store, registry, root: Path) -> tuple[Algorithm, Resolved]:
    """The trained policy of a recorded run (its final policy, else its latest checkpoint)."""
    try:
        record = store.get_run(name)
    except KeyError:
        known = [r["run_id"] for r in store.runs()][-5:]
        hint = f"; latest runs: {', '.join(known)}" if known else ""
        raise UsageError(f"no run {name!r} in {store_path(root)}: a player is a run id or one "
                         f"of {', '.join(FIXED_PLAYERS)}{hint}") from None
    run_dir = Path(record["run_dir"] or "")
    if not run_dir.is_dir():
        run_dir = root / "runs" / name
    config_file = run_dir / "config.json"
    config = json.loads(config_file.read_text()) if config_file.exists() else record["config"]
    resolved = resolve(RunSpec.from_config(config), registry)
    algorithm = resolved.algo_cls(resolved.algo_config, resolved.make_env, resolved.seed)
    if resolved.algo_cls.trains:
        saved = [d for d in (run_dir / "final", run_dir / "checkpoints" / "latest") if d.is_dir()]
        if not saved:
            raise UsageError(f"run {name!r} saved no policy (neither final/ nor "
                             f"checkpoints/latest/ in {run_dir})")
        algorithm.load(str(saved[0]))
    return algorithm, resolved


def match(player_a: str, player_b: str, *, games: int, seed: int = 0, task: str | None = None,
          results: str | os.PathLike | None = None, registry=None) -> MatchResult:
    """Play ``games`` games of ``player_a`` against ``player_b`` and record each one.

    A player is a run id (its trained policy, on its run's task options) or
    ``random`` / ``heuristic``. The environment is that of the first run
    among the players (``task`` names it when both are fixed players). Player
    A takes the first team of ``teams()`` in even games and the second in odd
    ones; game ``g`` is reset with seed ``seed + g``. Each game goes into the
    store's matches table as it ends, so an interrupted match (Ctrl-C) keeps
    its games and comes back with ``complete=False``.
    """
    if games < 1:
        raise UsageError(f"--games must be at least 1, got {games}")
    if player_a == player_b:
        raise UsageError(f"a player cannot play itself ({player_a!r}); pick two players")
    if registry is None:
        registry = _plugins(None, None)[1]
    root = results_dir(results)
    from harness.selfplay import learner_score

    with open_store(root) as store:
        loaded = {}
        for name in (player_a, player_b):
            if name not in FIXED_PLAYERS:
                loaded[name] = _run_player(name, store, registry, root)
        tasks = {r.task for _, r in loaded.values()}
        if len(tasks) > 1:
            raise UsageError(f"the runs are of different tasks ({', '.join(sorted(tasks))}); "
                             "a match needs one task")
        if task is not None and tasks and task not in tasks:
            raise UsageError(f"--task {task} differs from the runs' task {tasks.pop()}")
        if loaded:
            resolved = next(iter(loaded.values()))[1]
        elif task is None:
            raise UsageError("neither player is a run: name the task with --task")
        else:
            resolved = resolve(RunSpec(task=task, algo=FIXED_PLAYERS[0]), registry)
        if not resolved.task_cls.competitive:
            raise UsageError(f"task {resolved.task!r} is not competitive: a match puts two "
                             "teams against each other")
        env = resolved.make_env(seed)
        try:
            if len(loaded) == 2:  # the second run must see what the first's task shows
                other = list(loaded.values())[1][1].make_env(seed)
                agent = env.possible_agents[0]
                if (other.observation_space(agent) != env.observation_space(agent)
                        or other.action_space(agent) != env.action_space(agent)):
                    raise UsageError(f"runs {player_a!r} and {player_b!r} were trained with task "
                                     "options that give different observation or action spaces")
                other.close()
            players = {}
            for k, name in enumerate((player_a, player_b)):
                if name in loaded:
                    players[name] = loaded[name][0]
                    continue
                cls = _lookup(registry, "algorithm", name)
                why = cls.supports(resolved.task_cls)
                if why:
                    raise UsageError(why)
                config = hconfig.build(config_class(cls), {}, name)
                players[name] = cls(config, resolved.make_env, seed + k)
            out = MatchResult(resolved.task, player_a, player_b, [])
            teams = env.teams()
            sides = list(teams)
            try:
                for g in range(games):
                    side_a, side_b = (sides[0], sides[1]) if g % 2 == 0 else (sides[1], sides[0])
                    observations, _ = env.reset(seed=seed + g)
                    while env.agents:
                        actions = {}
                        for name, side in ((player_a, side_a), (player_b, side_b)):
                            own = {a: observations[a] for a in teams[side] if a in env.agents}
                            if own:
                                actions.update(players[name].act(env, own))
                        observations, *_ = env.step(actions)
                    summary = env.episode_summary()
                    score = learner_score(summary, sides, side_a)
                    game = {"side_a": side_a,
                            "winner": {1.0: "a", 0.0: "b"}.get(score, "draw"),
                            "score_a": float(summary.get(f"score_{side_a}", score)),
                            "score_b": float(summary.get(f"score_{side_b}", 1.0 - score)),
                            "length": int(summary.get("length", 0)), "seed": seed + g}
                    store.add_match(task=resolved.task, player_a=player_a, player_b=player_b,
                                    **game)
                    out.games.append(game)
            except KeyboardInterrupt:
                out.complete = False
            return out
        finally:
            env.close()
