"""The ``harness`` command: list, options, run, eval, match, leaderboard, demo, conformance.

Only argument parsing and printing live here; the work is done by
:mod:`harness.run` and :mod:`leaderboard`. Exit codes: 0 ok, 1 a run
failed, 2 a usage or configuration error (message on stderr as
``harness: error: ...``), 130 a run was interrupted (resumable).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from harness import __version__
from harness.config import ConfigError, accepts, describe
from harness.errors import UsageError

LIST_KINDS = {"tasks": "tasks", "task": "tasks", "algos": "algos", "algo": "algos",
              "algorithms": "algos", "backends": "backends", "backend": "backends",
              "reference": "reference", "references": "reference"}
FORMATS = ("table", "csv", "json", "marl-eval")


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line like every other ``harness: error:`` (the
    whole usage text buried the reason); ``--help`` still prints it. Subcommand parsers
    are made of this class too."""

    def error(self, message: str):
        self.exit(2, f"harness: error: {message} (see `{self.prog} --help`)\n")


def _bounded(domain: str, what: str):
    """An argparse ``type``: an integer in harness.config's ``domain``; a value outside it
    is refused by argparse (exit 2) with the domain's bounds."""
    from harness.config import coerce

    def parse(text: str) -> int:
        try:
            return coerce(text, int, what, domain=domain)
        except ConfigError as exc:  # argparse names the argument already
            raise argparse.ArgumentTypeError(str(exc).replace(f"bad value for {what!r}: ", "")) \
                from None

    parse.__name__ = what
    return parse


_SEED = _bounded("seed", "seed")
_COUNT = _bounded("count", "count")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="harness",
        description="A benchmark for learning-based controllers of multi-agent systems.")
    parser.add_argument("--version", action="version", version=f"harness {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("list", help="tasks, algorithms and backends, and which fit together",
                       description="List registered tasks, algorithms and backends.")
    p.add_argument("what", nargs="?", choices=sorted(set(LIST_KINDS)), metavar="WHAT",
                   help="tasks, algos or backends (default: all three); reference: the "
                        "reference entries, each usable as ref:NAME where a run id is taken")

    p = sub.add_parser("options", help="the options of a task, algorithm or backend",
                       description="Print the options of a task, algorithm or backend "
                                   "(or of the run itself: `harness options run`), "
                                   "as set with --set SECTION.KEY=VALUE.")
    p.add_argument("name", help="a task, algorithm or backend name, or 'run'")
    p.add_argument("--task", help="for an algorithm: its effective defaults on this task "
                                  "(presets such as the thesis's Table 4.3 on volleyball)")

    p = sub.add_parser(
        "run", help="train and evaluate one algorithm on one task",
        description="Train an algorithm on a task, evaluate the result and record it "
                    "in the leaderboard. Options of the task, the backend, the run and "
                    "the algorithm are set with --set SECTION.KEY=VALUE or a TOML file; "
                    "`harness options NAME` lists them.",
        epilog="examples:\n"
               "  harness run --task key_to_door --algo heuristic\n"
               "  harness run --task key_to_door --algo ppo --variant door_opening "
               "--set task.reward=opendoor --steps 20000\n"
               "  harness run --resume RUN_ID\n"
               "  harness run --task pettingzoo:mpe2.simple_spread_v3:parallel_env --algo ppo "
               "(any PettingZoo ParallelEnv)\n\n"
               "sections: task, backend, run, and the algorithm's name (or 'algo');\n"
               "see `harness options run`, `harness options key_to_door`, ...",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", help="task name (see `harness list tasks`)")
    p.add_argument("--algo", help="algorithm name (see `harness list algos`)")
    p.add_argument("--backend", help="physics backend (default: the first that fits the task)")
    p.add_argument("--variant", help="task variant (default: the task's first)")
    p.add_argument("--seed", type=_SEED, help="training seed (default 0)")
    p.add_argument("--steps", type=int,
                   help="training budget in agent-steps, summed over learning agents")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one option; repeatable")
    p.add_argument("--config", metavar="FILE.toml",
                   help="TOML file with [task], [backend], [run], [ALGO] sections; "
                        "flags and --set override it")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")
    p.add_argument("--resume", metavar="RUN_ID",
                   help="continue an interrupted run from its latest checkpoint; or ARCHIVE, "
                        "a folder of `harness archive`: import it into --results, then continue")
    _add_render_flag(p)

    p = sub.add_parser(
        "match", help="play two policies against each other on a competitive task",
        description="Play head-to-head games between two players on a competitive task: "
                    "each is a run id (its trained policy), a reference entry ref:NAME "
                    "(`harness list reference`) or 'random' / 'heuristic'. "
                    "Player A takes the first team in even games and the second in odd "
                    "ones. Every game is recorded; `harness leaderboard` rates all "
                    "recorded games.")
    p.add_argument("player_a", metavar="RUN_A", help="a run id, ref:NAME, 'random' or 'heuristic'")
    p.add_argument("player_b", metavar="RUN_B", help="a run id, ref:NAME, 'random' or 'heuristic'")
    p.add_argument("--games", type=_COUNT, default=100, help="games to play (default 100)")
    p.add_argument("--seed", type=_SEED, default=0,
                   help="seed of the first game (then +1 each; default 0)")
    p.add_argument("--task", help="the task, needed only when neither player is a run")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")

    p = sub.add_parser("leaderboard", help="rank the recorded runs of each task",
                       description="Rank finished runs per task by the task's ranking "
                                   "metrics, aggregated over seeds; competitive tasks by "
                                   "Bradley-Terry ratings (Elo scale, random = 1200, "
                                   "bootstrap 95% intervals) from all recorded matches. "
                                   "Runs that differ in an algorithm option or budget are "
                                   "rows of their own; each row has a normalised score per "
                                   "metric (random = 0, heuristic = 1) where its setting has "
                                   "both. The reference runs (reference/) rank beside yours, "
                                   "marked, and the thesis's figures are quoted under them, "
                                   "never ranked; the runs not on the table (unfinished, "
                                   "failed, not evaluated) are named with the command that "
                                   "puts them there. The results store is only read.")
    p.add_argument("--task", help="only this task (default: every task with runs)")
    p.add_argument("--format", choices=FORMATS, default="table",
                   help="table (default); csv: the ranked rows of one task; json: every row "
                        "(kind ranked, rated, quoted or unranked); marl-eval: your runs' "
                        "data for marl-eval")
    p.add_argument("--seeds", metavar="S,S,...",
                   help="marl-eval: only these run seeds (each algorithm of a setting must "
                        "have them; default: the seeds every algorithm has)")
    p.add_argument("--metric-names", metavar="KEY=NAME,...",
                   help="marl-eval: metric names over the default ones (return_mean=return, "
                        "success=success_rate, length=episode_length)")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")
    p.add_argument("--report", metavar="DIR",
                   help="also write a report (tables and learning curves) into DIR")
    _add_no_reference(p)

    p = sub.add_parser("runs", help="every recorded run: status, progress, setting, resume",
                       description="List every recorded run, finished or not, with its "
                                   "status, agent-steps done of its budget, the options it "
                                   "set away from their defaults and, for an unfinished one, "
                                   "the command that resumes it.")
    p.add_argument("--status", choices=("running", "finished", "interrupted", "failed"),
                   help="only runs of this status")
    p.add_argument("--task", help="only runs of this task")
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")

    _demo_parser(sub)
    _add_archive_parser(sub)

    p = sub.add_parser("conformance", help="run the backend conformance suite (needs pytest)",
                       description="Check physics backends against the conformance suite "
                                   "(harness/sim/conformance/): the same checks every built-in "
                                   "backend passes.")
    p.add_argument("backends", nargs="*", metavar="BACKEND",
                   help="backends to check (default: every registered backend)")
    p.add_argument("-k", dest="select", metavar="EXPR", help="only checks matching EXPR (pytest -k)")
    _add_report_parsers(sub)
    _add_sweep_parser(sub)
    return parser


RENDER_MODES = ("human",)


def _add_no_reference(p) -> None:
    p.add_argument("--no-reference", dest="reference", action="store_false",
                   help="only your own runs: no reference runs (reference/, "
                        "$HARNESS_REFERENCE), no games against them, no thesis figures")


def _add_render_flag(p) -> None:
    """``--render human``: a live window of the evaluation (harness.sim.window)."""
    p.add_argument("--render", choices=RENDER_MODES, metavar="MODE",
                   help="'human': watch the evaluation episodes in a live window of the top "
                        "view (none without a display); training is not drawn")


def _demo_parser(sub) -> None:
    p = sub.add_parser("demo", help="record and inspect demonstrations (for GAIL)",
                       description="Demonstrations: episodes of a policy (a run's, or "
                                   "'heuristic' / 'random') recorded as a file that imitation "
                                   "learning (ppo_gail's gail.demos) trains from.")
    demo = p.add_subparsers(dest="demo_command", metavar="ACTION", required=True)
    q = demo.add_parser("record", help="roll out a policy and write a demonstration file")
    q.add_argument("source", metavar="SOURCE", help="a run id, ref:NAME, 'heuristic' or 'random'")
    q.add_argument("--task", help="the task (needed for 'heuristic' / 'random'; a run has its own)")
    q.add_argument("--episodes", type=_COUNT, default=20, help="episodes to record (default 20)")
    q.add_argument("--variant", help="task variant (default: the run's, else the task's first)")
    q.add_argument("--backend", help="physics backend (default: the run's, else the first that fits)")
    q.add_argument("--seed", type=_SEED, default=0, help="seed of the first episode (default 0)")
    q.add_argument("--set", dest="sets", action="append", default=[], metavar="task.KEY=VALUE",
                   help="a task or backend option over the source's; repeatable")
    q.add_argument("--out", metavar="FILE.npz", help="where to write (default: DIR/demos/...)")
    q.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")
    q = demo.add_parser("show", help="summarise a demonstration file (and check it)")
    q.add_argument("file", metavar="FILE")
    q.add_argument("--format", choices=("table", "json"), default="table")
    q = demo.add_parser("list", help="the demonstration files listed in the store")
    q.add_argument("--task", help="only this task")
    q.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")


def _cmd_demo(args, pm, registry) -> int:
    from harness import demos as hdemos
    from harness import run as runner

    if args.demo_command == "record":
        from harness.run.demonstrations import record_demos

        recorded = record_demos(args.source, episodes=args.episodes, task=args.task,
                                variant=args.variant, backend=args.backend, sets=args.sets,
                                seed=args.seed, out=args.out, results=args.results,
                                registry=registry, log=lambda m: _err(f"harness: {m}"))
        info = recorded.summary()
        print(f"{recorded.path}: {info['episodes']} episodes, {info['agent_steps']:,} agent-steps "
              f"of {args.source} on {info['task']} ({info['variant']}); mean return per agent "
              f"{info['mean_return_per_agent']:.4g}")
        return 0
    if args.demo_command == "show":
        info = hdemos.load(args.file).summary()
        if args.format == "json":
            print(json.dumps(info, indent=2))
        else:
            width = max(len(k) for k in info)
            for key, value in info.items():
                print(f"{key:<{width}}  {value}")
        return 0
    path = runner.store_path(args.results)
    if not path.exists():
        print(f"no results store at {path}; no demonstrations listed")
        return 0
    with runner.open_store(args.results) as store:
        rows = store.demos(task=args.task)
    if not rows:
        print("no demonstrations listed" + (f" for task {args.task}" if args.task else ""))
    for r in rows:
        print(f"{r['demo_id']:>4}  {r['task']:<14} {r['variant'] or '':<13} {r['source']:<9} "
              f"{r['source_run'] or '-':<40} {r['episodes']:>5} ep {r['agent_steps']:>9,} steps  "
              f"{r['path']}")
    return 0


def _err(message: str) -> None:
    print(message, file=sys.stderr)


def _report_plugin_errors(registry) -> None:
    for name, error in registry.plugin_errors().items():
        _err(f"harness: plugin {name!r} failed to load: {error}")
    for message in registry.warnings:  # the plugin author's contract, kept softly
        _err(f"harness: warning: {message}")


def _cmd_list(args, pm, registry) -> int:
    what = LIST_KINDS.get(args.what) if args.what else None
    if what == "reference":
        return _list_reference(registry)
    names = [*registry.tasks, *registry.algorithms, *registry.backends]
    w = max(map(len, names), default=0) + 2
    blocks = []
    if what in (None, "tasks"):
        lines = ["tasks:"]
        for name, cls in registry.tasks.items():
            lines.append(f"  {name:<{w}} {cls.description}")
            variants = list(getattr(cls, "variants", {}) or {})
            if variants:
                lines.append(f"  {'':<{w}} variants: {variants[0]} (default), "
                             f"{', '.join(variants[1:])}".rstrip(", "))
            backends = ", ".join(registry.fitting_backends(cls)) or "(none)"
            algorithms = ", ".join(registry.fitting_algorithms(cls)) or "(none)"
            lines.append(f"  {'':<{w}} backends: {backends}")
            lines.append(f"  {'':<{w}} algorithms: {algorithms}")
        lines += _scheme_lines(registry, w)
        blocks.append(lines)
    if what in (None, "algos"):
        lines = ["algorithms:"]
        for name, cls in registry.algorithms.items():
            kind = "trains" if cls.trains else "fixed policy"
            lines.append(f"  {name:<{w}} {cls.description} ({kind})")
            fits = [t for t, tc in registry.tasks.items() if cls.supports(tc) is None]
            lines.append(f"  {'':<{w}} tasks: {', '.join(fits) or '(none registered)'}")
        blocks.append(lines)
    if what in (None, "backends"):
        lines = ["backends:"]
        for name, cls in registry.backends.items():
            lines.append(f"  {name:<{w}} {cls.description}")
            fits = [t for t, tc in registry.tasks.items() if registry.backend_supports(cls, tc) is None]
            lines.append(f"  {'':<{w}} tasks: {', '.join(fits) or '(none registered)'}")
        blocks.append(lines)
    print("\n\n".join("\n".join(b) for b in blocks))
    _report_plugin_errors(registry)
    return 0


def _list_reference(registry) -> int:
    """``harness list reference``: one line per entry of reference/ (a broken one is named
    on stderr and skipped)."""
    import warnings

    from harness.run import reference

    folder = reference.reference_dir()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", reference.ReferenceWarning)
        found = reference.entries(registry=registry)
    for warning in caught:
        _err(f"harness: {warning.message}")
    if not found:
        print(f"no reference entries in {folder} (docs/guide/reference-results.md)")
        return 0
    rows = [("NAME", "TASK", "VARIANT/BACKEND", "ALGO", "SETTING", "BUDGET", "HEADLINE")]
    for e in found:
        if not e.steps_budget:
            budget = "fixed policy"
        else:
            budget = f"{e.steps_done or 0:,} of {e.steps_budget:,}"
        if e.status != "finished":
            budget += f" ({e.status})"
        setting = " ".join(f"{k}={v}" for k, v in e.setting.items()) or "-"
        rows.append((e.name, e.task, f"{e.variant}/{e.backend}", e.algo, setting, budget,
                     _headline_text(e.headline) + (" (quoted)" if e.quoted else "")))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    print(f"reference entries in {folder} (use as ref:NAME wherever a run id is taken):")
    for r in rows:
        print("  " + "  ".join(f"{c:<{w}}" for c, w in zip(r, widths)) + "  " + r[-1])
    return 0


def _headline_text(headline: dict) -> str:
    from harness.run.reference import WIN_RATE

    parts = [f"{k} {v:.1%}" if k == WIN_RATE else f"{k} {v:.4g}" for k, v in headline.items()
             if isinstance(v, (int, float))]
    return ", ".join(p.replace(WIN_RATE, "vs random") for p in parts) or "-"


def _scheme_lines(registry, w: int) -> list[str]:
    """`harness list tasks` names the plugins' task name schemes (the PettingZoo adapter's)
    after the registered tasks."""
    lines = []
    for t in registry.task_schemes:
        lines.append(f"  {t.pattern:<{w}} {t.what}" + (f", {t.note}" if t.note else ""))
        if t.example:
            lines.append(f"  {'':<{w}} e.g. {t.example}")
    return lines


def _cmd_options(args, pm, registry) -> int:
    from harness.api import RunConfig
    from harness.registry import config_class

    found = []
    if args.name == "run":
        found.append(("run", "run", RunConfig))
    for kind, section, table in (("task", "task", registry.tasks),
                                 ("algorithm", args.name, registry.algorithms),
                                 ("backend", "backend", registry.backends)):
        if args.name in table:
            found.append((f"{kind} {args.name}", section, config_class(table[args.name])))
    if not found:
        names = sorted({*registry.tasks, *registry.algorithms, *registry.backends, "run"})
        raise UsageError(f"no task, algorithm or backend named {args.name!r}; "
                         f"known: {', '.join(names)}")
    preset_source, preset = "", {}
    if args.task is not None:
        if args.name not in registry.algorithms:
            raise UsageError(f"--task applies to an algorithm's options; {args.name!r} is not "
                             f"an algorithm (known: {', '.join(sorted(registry.algorithms))})")
        preset_source, preset = registry.algorithm(args.name).preset_for(registry.task(args.task).name)
    for i, (title, section, cls) in enumerate(found):
        if i:
            print()
        heading = f"{title} (--set {section}.KEY=VALUE"
        if section == args.name and args.name in registry.algorithms:
            aliases = registry.algorithm(args.name).section_aliases
            heading += "".join(f"; --set {a}.KEY for {section}.{p}KEY" for a, p in aliases.items())
            if args.task is not None:
                heading += f"; defaults on task {args.task}: {preset_source or 'no preset'}"
        print(heading + "):")
        rows = describe(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if not rows:
            print("  (no options)")
        for key, type_name, default, help_text in rows:
            if section == args.name and key in preset:
                shown = f"default {preset[key]!r} from {preset_source}; built-in {default!r}"
            else:
                shown = f"default {default!r}"
            print(f"  {section}.{key} ({accepts(fields[key], type_name)}, {shown})")
            if help_text:
                print(f"      {help_text}")
    return 0


def _cmd_run(args, pm, registry) -> int:
    from harness import run as runner

    if args.resume:
        given = [f"--{k}" for k in ("task", "algo", "backend", "variant", "seed", "steps",
                                     "config") if getattr(args, k) is not None]
        given += ["--set"] if args.sets else []
        if given:
            raise UsageError(f"--resume takes its options from the run's config.json; "
                             f"drop {', '.join(given)}")
        from harness.run.archive import is_archive_path
        from harness.run.lifecycle import resume_archive

        resume = resume_archive if is_archive_path(args.resume) else runner.resume
        result = resume(args.resume, results=args.results, pm=pm, registry=registry,
                        render_mode=args.render)
    else:
        spec = runner.RunSpec.from_sources(
            config_file=args.config, sets=args.sets, task=args.task, algo=args.algo,
            backend=args.backend, variant=args.variant, seed=args.seed, steps=args.steps)
        result = runner.run(spec, results=args.results, pm=pm, registry=registry,
                            render_mode=args.render)
    return result.exit_code


def _cmd_match(args, pm, registry) -> int:
    from harness import run as runner
    from leaderboard.ratings import wilson_interval

    result = runner.match(args.player_a, args.player_b, games=args.games, seed=args.seed,
                          task=args.task, results=args.results, registry=registry)
    n = len(result.games)
    a, b, draws = result.count("a"), result.count("b"), result.count("draw")
    low, high = wilson_interval(a, n)
    sides = {}
    for g in result.games:
        sides[g["side_a"]] = sides.get(g["side_a"], 0) + 1
    print(f"{result.task}: {args.player_a} (A) vs {args.player_b} (B), {n} games, seeds "
          f"{args.seed} to {args.seed + max(n - 1, 0)}; A played "
          + ", ".join(f"{side} in {k}" for side, k in sides.items()))
    print(f"  A wins {a}, B wins {b}, draws {draws}")
    if n:
        print(f"  A win rate {a / n:.1%} (95% Wilson CI {low:.1%} to {high:.1%}); "
              f"score rate with draws as half {(a + draws / 2) / n:.1%}")
    print(f"  recorded in {runner.store_path(args.results)}")
    if not result.complete:
        _err(f"harness: interrupted after {n} of {args.games} games; those are recorded")
        return runner.EXIT_INTERRUPTED
    return 0


def _cmd_leaderboard(args, pm, registry) -> int:
    from harness import run as runner
    from harness.experiments.report import Reading, task_rows, write_report
    from leaderboard.thesis import figures

    path = runner.store_path(args.results)
    if args.task:
        registry.task(args.task)  # unknown name -> UsageError listing valid ones
    # marl-eval is the user's data for another tool: no reference runs mixed in.
    with Reading(args.results, reference=args.reference and args.format != "marl-eval",
                 curves=bool(args.report)) as reading:  # the tables read no curves
        store = reading.store
        tasks = [args.task] if args.task else reading.tasks()
        known = []
        for task in tasks:
            if task in registry.tasks:
                known.append(task)
            elif task in reading.mine:
                _err(f"harness: skipping task {task!r}: no plugin registers it now")
        has_rows = reading.mine or reading.reference or (
            reading.with_reference and any(figures(t) for t in known))
        if not known or not has_rows:
            print(f"no runs recorded in {path.parent} yet; start one with "
                  f"`harness run --task TASK --algo ALGO`")
            return 0
        if args.format == "marl-eval":
            return _print_marl_eval(store, registry, known, args.seeds, args.metric_names)
        if args.format == "csv" and len(known) > 1:
            raise UsageError(f"--format csv shows one task at a time; pick one with --task "
                             f"(tasks with runs: {', '.join(known)})")
        tables, documents = [], {}
        for task in known:
            rows, text = task_rows(reading, registry, task,
                                    "csv" if args.format == "csv" else "table",
                                    intervals=args.format == "json")
            if args.format == "json":
                documents[task] = json.loads(json.dumps(rows, default=str))
            elif args.format == "csv":
                tables.append(text.rstrip("\n"))
            else:
                tables.append(f"{task}\n{text.rstrip()}")
        if args.format == "json":
            from leaderboard.report import json_safe

            # One JSON document either way: the rows of --task, else task -> rows.
            print(json.dumps(json_safe(documents[args.task] if args.task else documents),
                             indent=2, allow_nan=False))
        else:
            print("\n\n".join(tables))
        if args.report:
            write_report(store, registry, known, args.report, reference=reading)
    return 0


def _cmd_runs(args, pm, registry) -> int:
    from harness import run as runner
    from harness.experiments.report import Reading, changed_options
    from leaderboard.runs import format_runs, run_rows

    path = runner.store_path(args.results)
    if args.task:
        registry.task(args.task)  # unknown name -> UsageError listing valid ones
    if not path.exists():
        if args.format == "json":
            print("[]")
        else:
            print(f"no runs recorded in {path.parent} yet; start one with "
                  f"`harness run --task TASK --algo ALGO`")
        return 0
    with Reading(args.results, reference=False) as reading:
        rows = run_rows(reading.store, status=args.status, task=args.task,
                        changed=changed_options(registry), command=reading.command)
    if not rows and args.format == "text":
        what = " ".join(p for p in (args.status, args.task and f"{args.task}") if p)
        print(f"no {what + ' ' if what else ''}runs recorded in {path.parent}")
        return 0
    print(format_runs(rows, args.format), end="")
    return 0


def _print_marl_eval(store, registry, tasks: list[str], seeds: str | None = None,
                     names: str | None = None) -> int:
    """``leaderboard --format marl-eval``: the raw-data JSON of marl-eval
    (:mod:`leaderboard.export`): the ranking metrics, episode length and return; what is
    left out (seeds not every algorithm has) on stderr."""
    from leaderboard.export import marl_eval

    wanted = None
    if seeds is not None:
        try:
            wanted = sorted({int(s) for s in seeds.split(",") if s.strip()})
        except ValueError:
            raise UsageError(f"--seeds takes run seeds separated by commas (0,1,2), "
                             f"not {seeds!r}") from None
    renamed = {}
    for pair in (names or "").split(","):
        if not pair.strip():
            continue
        key, sep, name = pair.partition("=")
        if not sep or not key.strip() or not name.strip():
            raise UsageError(f"--metric-names takes KEY=NAME pairs separated by commas "
                             f"(return_mean=return), not {pair!r}")
        renamed[key.strip()] = name.strip()
    known = [t for t in tasks if t in registry.tasks]
    metrics = {t: [*(m.key for m in registry.tasks[t].ranking), "success", "length",
                   "return_mean"] for t in known}
    doc, notes = marl_eval(store, known, metrics, seeds=wanted, names=renamed)
    for note in notes:
        _err(f"harness: marl-eval export: {note}")
    print(json.dumps(doc, indent=2, allow_nan=False))
    return 0


def _cmd_conformance(args, pm, registry) -> int:
    from harness.sim import conformance

    for name in args.backends:
        registry.backend(name)  # UsageError listing the valid names
    return conformance.run(args.backends, args.select)


# --- report -------------------------------------------------------------------------

def _add_report_parsers(sub) -> None:
    p = sub.add_parser(
        "report", help="write the HTML and Markdown report of the recorded results",
        description="Write a self-contained static HTML report (index.html), its Markdown "
                    "twin (report.md, pictures in img/) and its numbers (report.json), "
                    "built only from the results store and the run directories: per task "
                    "and setting the leaderboard with bootstrap 95% intervals of the mean "
                    "and IQM, learning curves, ratings and win rates of competitive tasks, "
                    "and the protocol evaluations of `harness eval`.")
    p.add_argument("--task", help="only this task (default: every task with runs or matches)")
    p.add_argument("--out", metavar="DIR", help="where to write it (default: RESULTS/report)")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")
    p.add_argument("--bootstrap", type=int, default=2000, metavar="N",
                   help="bootstrap resamples per interval (default 2000)")
    p.add_argument("--claims", action="append", metavar="SUITE.toml",
                   help="add a 'Thesis claims' section: the suite's [[claim]] blocks checked "
                        "on the results (repeatable, one table per suite)")
    p.add_argument("--format", choices=("html", "md"), default="html",
                   help="html (default): write the report; md: only print the claims tables "
                        "of --claims as Markdown to stdout, writing nothing")
    _add_no_reference(p)

    from harness.run.protocols import DEFAULT_TRIALS, PROTOCOLS

    p = sub.add_parser(
        "eval", help="evaluate a recorded run under a protocol (scalability, ...)",
        description="Play a recorded run's policy for --trials episodes in each setting of "
                    "a protocol and record every setting's episodes in the leaderboard "
                    "store (with the protocol and the options it changed); "
                    "`harness report` draws them. Protocols: "
                    + "; ".join(f"{k}: {v}" for k, v in PROTOCOLS.items()) + ".")
    p.add_argument("run_id", metavar="RUN_ID", help="a run id (see `harness leaderboard`), or "
                   "ref:NAME (`harness list reference`; its run is imported into --results)")
    p.add_argument("--protocol", default="standard", help="one of " + ", ".join(PROTOCOLS)
                   + " (default standard)")
    p.add_argument("--trials", "--episodes", dest="trials", type=_COUNT, default=None,
                   help=f"episodes per setting (default {DEFAULT_TRIALS}; with --render human, "
                        "the run's run.eval_episodes)")
    p.add_argument("--seed", type=_SEED, help="seed of the first episode of each setting "
                   "(default: the run's run.eval_seed)")
    p.add_argument("--setting", action="append", metavar="KEY=VALUE", default=None,
                   help="play only the protocol's settings that change KEY to VALUE "
                        "(repeatable; e.g. --setting n_food=8 --setting button=random)")
    p.add_argument("--render", nargs="?", const="gif", choices=("gif", *RENDER_MODES),
                   metavar="MODE", help="gif (the default when MODE is left out): also write "
                   "one episode of each setting as a GIF into RUN_DIR/eval_PROTOCOL/; human: "
                   "watch the episodes in a live window of the top view instead (none without "
                   "a display), standard protocol only, nothing recorded")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")
    _add_render_parser(sub)


def _cmd_report(args, pm, registry) -> int:
    from harness import run as runner
    from harness.experiments import claims
    from harness.experiments.report import Reading, suite_claims, write_report
    from harness.experiments.sweep import load_claim_suites

    if args.bootstrap < 1:
        raise UsageError(f"--bootstrap must be at least 1, got {args.bootstrap}")
    path = runner.store_path(args.results)
    if not path.exists() and not (args.claims and args.reference):
        raise UsageError(f"no results store at {path}: record runs first "
                         "(`harness run --task TASK --algo ALGO`) or pass --results DIR")
    if args.task:
        registry.task(args.task)  # unknown name -> UsageError listing the valid ones
    if args.format == "md" and not args.claims:
        raise UsageError("--format md prints the claims tables: pass --claims SUITE.toml")
    suites = load_claim_suites(args.claims or [], registry)
    out = args.out or runner.results_dir(args.results) / "report"
    # The claims are checked on the kept runs of reference/ (the reproduction's record,
    # docs/reproduction.md) beside your own; --no-reference: yours alone.
    with Reading(args.results, reference=args.reference) as reading:
        checked = suite_claims(reading.store, suites, reference=reading.reference)
        if args.format == "md":
            print(claims.markdown(checked), end="")
            return 0
        if args.task:
            tasks = [args.task]
        else:
            found = reading.tasks()
            for task in found:
                if task not in registry.tasks and task in reading.mine:
                    _err(f"harness: skipping task {task!r}: no plugin registers it now")
            tasks = [t for t in found if t in registry.tasks]
        write_report(reading.store, registry, tasks, out, reps=args.bootstrap,
                     claims=checked or None, reference=reading)
    return 0


def _add_render_parser(sub) -> None:
    p = sub.add_parser(
        "render", help="an animated GIF of a recorded run's policy (top view)",
        description="Play episodes of a recorded run's policy and write them as an animated "
                    "GIF of the task's top view. Without --out it goes to "
                    "RUN_DIR/episode.gif, which `harness report` embeds.")
    p.add_argument("run_id", metavar="RUN_ID", help="a run id (see `harness leaderboard`), or "
                   "ref:NAME (`harness list reference`)")
    p.add_argument("--out", metavar="FILE.gif", help="where to write the GIF")
    p.add_argument("--episodes", type=_COUNT, default=1, help="episodes to play (default 1)")
    p.add_argument("--every", type=int, metavar="K",
                   help="one frame every K env steps (default: the smallest power of two that keeps "
                        "every episode to 160 frames or fewer)")
    p.add_argument("--seed", type=_SEED, help="seed of the first episode (default: the run's "
                   "run.eval_seed)")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")


def _cmd_render(args, pm, registry) -> int:
    from harness.run.render import render_run

    done = render_run(args.run_id, out=args.out, episodes=args.episodes, every=args.every,
                      seed=args.seed, results=args.results, registry=registry)
    lengths = ", ".join(f"{e.get('length', float('nan')):.0f}" for e in done.summaries)
    print(f"{done.path}: {done.frames} frames (one every {done.every} steps) of "
          f"{done.episodes} episode(s), lengths {lengths}")
    return 0


def _cmd_watch(args, registry) -> int:
    """``harness eval RUN_ID --render human``: play the run's policy in a live window."""
    from harness.run.protocols import evaluate_run

    if args.protocol != "standard":
        raise UsageError(f"--render human plays the standard protocol only, not "
                         f"{args.protocol!r}; drop --protocol or use --render gif")
    if args.trials is not None and args.trials < 1:
        raise UsageError(f"--episodes must be at least 1, not {args.trials}")
    resolved, evaluation = evaluate_run(args.run_id, results=args.results, registry=registry,
                                        episodes=args.trials, seed=args.seed,
                                        render_mode="human")
    means = evaluation.mean()
    shown = [m.key for m in resolved.task_cls.ranking]
    shown += [k for k in ("success", "length", "return_mean") if k not in shown]
    parts = [f"{k} {means[k]:.4g}" for k in shown if k in means and means[k] == means[k]]
    print(f"{args.run_id}: {', '.join(parts)} (mean of {len(evaluation.episodes)} episodes, "
          f"seeds {evaluation.seeds[0]} to {evaluation.seeds[-1]}; not recorded)")
    return 0


def _cmd_eval(args, pm, registry) -> int:
    from harness import run as runner
    from harness.run.protocols import DEFAULT_TRIALS, run_protocol
    from leaderboard import stats

    if args.render == "human":
        return _cmd_watch(args, registry)
    trials = DEFAULT_TRIALS if args.trials is None else args.trials
    result = run_protocol(args.run_id, args.protocol, trials=trials, seed=args.seed,
                          results=args.results, registry=registry, render=args.render == "gif",
                          only=args.setting)
    ranking = registry.tasks[result.task].ranking if result.task in registry.tasks else ()
    keys = [m.key for m in ranking] or ["success", "length"]
    print(f"{result.task}: run {result.run_id}, protocol {result.protocol}, {result.trials} "
          f"trials per setting (mean [95% bootstrap CI])")
    for r in result.results:
        if r.skipped:
            print(f"  {r.setting.label}: skipped: {r.skipped}")
            continue
        if r.evaluation is None:
            continue
        parts = []
        for key in keys:
            m = stats.episode_interval([e[key] for e in r.evaluation.episodes if key in e])
            if m is not None:
                parts.append(f"{key} {m.value:.4g} [{m.low:.4g}, {m.high:.4g}]")
        print(f"  {r.setting.label}: {', '.join(parts) or 'no ranking metric'}"
              + (f"; GIF {r.gif}" if r.gif else ""))
    print(f"  recorded in {runner.store_path(args.results)}")
    if not result.complete:
        _err("harness: interrupted; the settings finished so far are recorded")
        return runner.EXIT_INTERRUPTED
    return 0


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run an experiment suite: a grid of runs, then evals, matches, a report",
        description="Run every point of SUITE.toml (tasks x variants x algorithms x seeds x "
                    "override sets; format in harness/experiments/sweep.py and docs/guide/sweeps.md), skipping "
                    "finished runs and resuming interrupted or failed ones, then its "
                    "follow-ups. Exit 0 all finished, 1 a run failed, 2 a bad suite, "
                    "3 points still being run by another process, 130 interrupted.")
    p.add_argument("suite", metavar="SUITE.toml")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="runs at a time, each in a process of its own (default 1; 0: all in "
                        "this process)")
    p.add_argument("--preset", help="a [preset.NAME] of the suite, e.g. full")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default $HARNESS_RESULTS or ./results); with --ray on a cluster, a path "
                   "every node sees")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="each run a Ray task: on a local Ray instance, or the cluster at "
                        "ADDRESS (needs the 'ray' extra)")
    p.add_argument("--no-follow-ups", dest="follow_ups", action="store_false",
                   help="only the grid of runs, no eval/match/report")
    p.add_argument("--progress-every", type=float, default=30.0, metavar="SECONDS",
                   help="seconds between progress lines (default 30)")
    p.add_argument("--trust-suite", action="store_true",
                   help="run a suite that names pettingzoo:MODULE:CALLABLE tasks: such a name "
                        "imports MODULE and calls CALLABLE, so pass it only for a suite you "
                        "wrote or trust (without it such a suite is refused, exit 2)")


def _cmd_sweep(args, pm, registry) -> int:
    from harness.experiments.sweep import sweep

    result = sweep(args.suite, workers=args.workers, results=args.results,
                   ray=args.ray is not None, ray_address=args.ray or None, preset=args.preset,
                   pm=pm, registry=registry, progress_every=args.progress_every,
                   follow_ups=args.follow_ups, trust_suite=args.trust_suite)
    return result.exit_code


def _add_archive_parser(sub) -> None:
    from harness.run.archive import DEFAULT_OUT

    p = sub.add_parser(
        "archive", help="write one run as a checked, self-describing folder; or import one",
        description="Write run RUN_ID (and its stage runs) as a folder: its store rows, "
                    "curves, evaluations, matches, config and the command that reproduces "
                    "it, final policy, the checkpoint an unfinished run resumes from, "
                    "provenance, and a sha256 manifest of every file (format in "
                    "harness/run/archive.py). `harness run --resume ARCHIVE` continues an "
                    "unfinished one elsewhere; --import adds one to a results store.")
    p.add_argument("run_id", nargs="?", metavar="RUN_ID", help="the run to archive")
    p.add_argument("--out", metavar="DIR",
                   help=f"where to write the archive (default: ./{DEFAULT_OUT}/RUN_ID)")
    p.add_argument("--import", dest="import_from", metavar="ARCHIVE",
                   help="instead: add the archived run to the results store (it shows on the "
                        "leaderboard; an unfinished one can then be resumed)")
    p.add_argument("--results", metavar="DIR", help="results directory "
                   "(default: $HARNESS_RESULTS, else ./results)")


def _cmd_archive(args, pm, registry) -> int:
    from harness.run import archive

    if (args.run_id is None) == (args.import_from is None):
        raise UsageError("name one run to archive (RUN_ID) or one archive to import "
                         "(--import ARCHIVE)")
    if args.import_from is not None:
        if args.out is not None:
            raise UsageError("--out is where an archive is written; --import reads one")
        done = archive.import_archive(args.import_from, args.results)
        run = done.archive.run
        added = (f"recorded {len(done.added)} run(s)" if done.added else
                 "already recorded there, as archived; nothing written")
        print(f"{done.archive.path}: run {run.run_id} ({run.status}, "
              f"{run.record['steps_done']:,} agent-steps) in {archive.store_path(done.root)}: "
              f"{added}")
        return 0
    out = archive.archive_run(args.run_id, out=args.out, results=args.results,
                              registry=registry)
    info = archive.load_archive(out).info
    files = sum(1 for p in out.rglob("*") if p.is_file())
    left = sorted({k for run in _archived_runs(info["runs"]) for k in run["left_out"]})
    print(f"{out}: run {args.run_id} ({info['status']}), {files} files, "
          f"{archive.archive_size(out) / 1e6:.2f} MB"
          + (f"; left out: {', '.join(left)}" if left else ""))
    if info["resume"]:
        print(f"  continue it anywhere with: harness run --resume {out}")
    return 0


def _archived_runs(summary: dict):
    yield summary
    for stage in summary["stages"]:
        yield from _archived_runs(stage)


COMMANDS = {"list": _cmd_list, "options": _cmd_options, "run": _cmd_run, "match": _cmd_match,
            "leaderboard": _cmd_leaderboard, "conformance": _cmd_conformance,
            "report": _cmd_report, "eval": _cmd_eval, "render": _cmd_render, "demo": _cmd_demo,
            "sweep": _cmd_sweep, "archive": _cmd_archive, "runs": _cmd_runs}


def main(argv: list[str] | None = None, *, plugins: tuple | None = None) -> int:
    """Run the command line; ``plugins`` = (plugin manager, registry) replaces the loaded ones."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) and argparse errors (2)
        return int(exc.code or 0)
    try:
        if plugins is None:
            from harness import plugins as plugin_manager

            plugins = plugin_manager.get()
        pm, registry = plugins
        from harness.run.allocator import tune_allocator

        tune_allocator()  # the arrays of a run, an evaluation or a match (its docstring)
        return COMMANDS[args.command](args, pm, registry)
    except (UsageError, ConfigError) as exc:
        _err(f"harness: error: {exc}")
        return 2


if __name__ == "__main__":
    sys.exit(main())
