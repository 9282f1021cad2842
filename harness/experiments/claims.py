"""Thesis claims: ``[[claim]]`` blocks of a suite, checked against any results store.

A claim is one statement of the thesis with a number (SPEC, "Experiments and results to
reproduce") and a machine check of its direction::

    [[claim]]
    id = "5.1-exp3"                              # unique in the suite
    text = "Exp. 3, HRL, fixed button: solves; the episode length falls to about 500"
    thesis = "≈500"                              # the thesis's number as printed
    check = "metric"                             # metric | compare | head_to_head
    select = {task = "key_to_door", algo = "hrl", where = {"task.button" = "fixed"}}
    metric = "length"
    op = "<="                                    # <  <=  >  >=  within
    value = 1000                                 # within: value = [low, high]

    [[claim]]                                    # A's number against B's
    check = "compare"
    a = {task = "key_to_door", algo = "hil", where = {"task.button" = "random"}}
    b = {task = "key_to_door", algo = "hrl", where = {"task.button" = "random"}}
    metric = "length"                            # or "rating" (competitive tasks)
    op = "<"

    [[claim]]                                    # A's share of the games against B
    check = "head_to_head"
    a = {task = "volleyball", algo = "ppo_gail"}
    b = {task = "volleyball", algo = "ppo", where = {"task.reward" = "dense"}}
    op = ">"
    value = 0.5

**Selections** pick runs from the store by what the runs *are*, never by a sweep's point
keys, so a claim can be checked on any results directory (runs made by ``harness run``,
by a benchmark script, by another suite). A selection has ``task`` (required), ``algo``
(a name or a list), ``variant``, ``steps`` (the budget asked for), ``where`` (stored
options: ``"section.option" = value`` or a list of accepted values, sections ``task``,
``backend``, ``run`` and the algorithm's own, matched against each run's ``config.json``)
and, for matches and ratings, ``player`` (a fixed player: ``random``, ``heuristic``)
instead of runs. Only finished top-level runs count (a hierarchical method's stage runs
never do). When several selected runs share a seed, the one with the largest budget
counts (the newest among equals); and the claim is checked at the **largest budget** its
selection holds: runs of the same selection at smaller budgets are left out, so one
number always comes with one budget.

**Checks.** ``metric``: the mean over the selected runs (seeds) of each run's latest
standard evaluation's episode mean of ``metric`` (``success``, ``length``,
``return_mean``, or one of the task's ranking metrics), against ``op value``.
``compare``: A's number ``op`` B's (``metric = "rating"``: each side's mean
Bradley-Terry rating, Elo scale, from every recorded match of the task, as the report's
ratings). ``head_to_head``: A's win share of the stored games between a player of A and
a player of B (draws count half) against ``op value``.

**Verdicts**: ``reproduced`` (the check holds), ``not reproduced`` (it does not),
``inconclusive`` (the games cannot tell: a head-to-head whose win share's 95 % Wilson
interval holds the bound, or two ratings whose 95 % bootstrap intervals overlap —
direction alone, from a coin toss, is not a reproduction), ``not measured`` (no
finished run with an evaluation, or no game, in a selection); every
verdict comes with the measured value, ``n`` (seeds and episodes, or games) and the
budget (agent-steps) of the runs used.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any

from harness.errors import UsageError
from leaderboard.report import number as fmt, reference_aliases

CLAIM_KEYS = {"id", "text", "thesis", "check", "select", "metric", "op", "value", "a", "b",
              "note"}
SELECT_KEYS = {"task", "algo", "variant", "steps", "where", "player"}
CHECKS = {
    "metric": ({"select", "metric", "op", "value"}, set()),
    "compare": ({"a", "b", "metric", "op"}, set()),
    "head_to_head": ({"a", "b", "op", "value"}, {"metric"}),
}
"""check -> (the keys it needs, the keys it refuses) besides id, text, thesis, note."""
OPS = ("<", "<=", ">", ">=", "within")
BASE_METRICS = ("success", "length", "return_mean")
RATING = "rating"
VERDICTS = ("reproduced", "not reproduced", "inconclusive", "not measured")
FIXED_SECTIONS = ("task", "backend", "run")


class ClaimError(UsageError):
    """A claim that cannot be checked (exit 2); the sweep raises it as a SuiteError."""


@dataclass
class Selection:
    task: str
    algo: tuple[str, ...] = ()
    variant: str | None = None
    steps: int | None = None
    where: dict[str, tuple] = field(default_factory=dict)
    player: str | None = None

    def describe(self) -> str:
        if self.player:
            return f"{self.task}: {self.player}"
        parts = [self.task + (f"/{self.variant}" if self.variant else ""),
                 "|".join(self.algo) or "any algo"]
        parts += [f"{k}={'|'.join(map(str, v))}" for k, v in self.where.items()]
        if self.steps:
            parts.append(f"steps={self.steps:,}")
        return " ".join(parts)


@dataclass
class Claim:
    id: str
    text: str
    thesis: str
    check: str
    op: str
    selections: dict[str, Selection]  # "select", or "a" and "b"
    metric: str | None = None
    value: Any = None
    note: str = ""


# --- reading ------------------------------------------------------------------------------

def _flatten(where: dict, prefix: str = "") -> dict:
    """``{"task": {"reward": "x"}}`` (TOML's unquoted dotted keys) -> ``{"task.reward": "x"}``."""
    out = {}
    for k, v in where.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _selection(where: str, raw) -> Selection:
    if not isinstance(raw, dict):
        raise ClaimError(f"{where}: a selection must be a table with task, algo, variant, "
                         f"steps, where, player; got {raw!r}")
    extra = sorted(set(raw) - SELECT_KEYS)
    if extra:
        raise ClaimError(f"{where}: unknown key(s) {', '.join(map(repr, extra))}; valid "
                         f"keys: {', '.join(sorted(SELECT_KEYS))}")
    if not isinstance(raw.get("task"), str):
        raise ClaimError(f"{where}: needs task = \"NAME\"")
    algo = raw.get("algo", [])
    algo = [algo] if isinstance(algo, str) else algo
    if not isinstance(algo, list) or not all(isinstance(a, str) for a in algo):
        raise ClaimError(f"{where}: algo must be a name or a list of names, got {algo!r}")
    steps = raw.get("steps")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ClaimError(f"{where}: steps must be a positive int, got {steps!r}")
    cond = raw.get("where", {})
    if not isinstance(cond, dict):
        raise ClaimError(f"{where}: where must be a table \"section.option\" = value")
    cond = {k: tuple(v) if isinstance(v, list) else (v,) for k, v in _flatten(cond).items()}
    for key in cond:
        if key.count(".") != 1:
            raise ClaimError(f"{where}: where key {key!r} must be \"section.option\" "
                             "(e.g. \"task.reward\")")
    player = raw.get("player")
    if player is not None and (algo or cond or steps or raw.get("variant")):
        raise ClaimError(f"{where}: player {player!r} is a fixed player; it takes no algo, "
                         "variant, steps or where")
    return Selection(task=raw["task"], algo=tuple(algo), variant=raw.get("variant"),
                     steps=steps, where=cond, player=player)


def parse_claims(source: str, raw: list) -> list[Claim]:
    """The ``[[claim]]`` blocks of a suite file (``source`` names it in errors)."""
    if not isinstance(raw, list):
        raise ClaimError(f"{source}: claim must be an array of tables ([[claim]])")
    claims, seen = [], set()
    for i, c in enumerate(raw):
        where = f"{source} [[claim]] #{i + 1}" + (f" ({c['id']})" if isinstance(c, dict)
                                                  and "id" in c else "")
        if not isinstance(c, dict):
            raise ClaimError(f"{where}: must be a table")
        extra = sorted(set(c) - CLAIM_KEYS)
        if extra:
            raise ClaimError(f"{where}: unknown key(s) {', '.join(map(repr, extra))}; valid "
                             f"keys: {', '.join(sorted(CLAIM_KEYS))}")
        for key in ("id", "text", "thesis"):
            if not isinstance(c.get(key), str) or not c[key]:
                raise ClaimError(f"{where}: needs {key} = \"...\" (a string)")
        if c["id"] in seen:
            raise ClaimError(f"{where}: id {c['id']!r} is used twice")
        seen.add(c["id"])
        check = c.get("check", "metric")
        if check not in CHECKS:
            raise ClaimError(f"{where}: unknown check {check!r}; valid: {', '.join(CHECKS)}")
        needs, refuses = CHECKS[check]
        missing = sorted(needs - set(c))
        if missing:
            raise ClaimError(f"{where}: check {check!r} needs {', '.join(missing)}")
        others = {"select", "a", "b", "metric", "value"} - needs - {"metric"} | refuses
        wrong = sorted(others & set(c))
        if wrong:
            raise ClaimError(f"{where}: check {check!r} takes no {', '.join(wrong)}")
        op = c["op"]
        if op not in OPS:
            raise ClaimError(f"{where}: unknown op {op!r}; valid: {', '.join(OPS)}")
        if check == "compare" and op == "within":
            raise ClaimError(f"{where}: check 'compare' takes op <, <=, > or >=, not within")
        value = c.get("value")
        if check != "compare":
            if op == "within":
                if (not isinstance(value, list) or len(value) != 2
                        or not all(_is_number(v) for v in value) or value[0] > value[1]):
                    raise ClaimError(f"{where}: op 'within' needs value = [low, high], got "
                                     f"{value!r}")
            elif not _is_number(value):
                raise ClaimError(f"{where}: op {op!r} needs a number value, got {value!r}")
        metric = c.get("metric")
        if metric is not None and not isinstance(metric, str):
            raise ClaimError(f"{where}: metric must be a name, got {metric!r}")
        if metric == RATING and check != "compare":
            raise ClaimError(f"{where}: metric 'rating' is for check 'compare' only")
        names = ["select"] if check == "metric" else ["a", "b"]
        sels = {n: _selection(f"{where} {n}", c[n]) for n in names}
        if check == "metric" and sels["select"].player:
            raise ClaimError(f"{where}: a metric check needs runs, not the fixed player "
                             f"{sels['select'].player!r}")
        if check == "compare" and metric != RATING and any(s.player for s in sels.values()):
            raise ClaimError(f"{where}: a fixed player has no evaluations; compare it by "
                             "metric = \"rating\"")
        if check != "metric" and sels["a"].task != sels["b"].task:
            raise ClaimError(f"{where}: a and b are of different tasks ({sels['a'].task}, "
                             f"{sels['b'].task})")
        claims.append(Claim(id=c["id"], text=c["text"], thesis=c["thesis"], check=check,
                            op=op, selections=sels, metric=metric, value=value,
                            note=str(c.get("note", ""))))
    return claims


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def validate_claims(source: str, claims: list[Claim], registry) -> None:
    """Check every name against the plugins: tasks, algorithms, variants, ``where``
    options, metrics and fixed players; ClaimError naming the claim and the valid values."""
    from harness.api import RunConfig
    from harness.registry import config_class
    from harness.run.matches import FIXED_PLAYERS

    def fields(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(config_class(cls))] \
            if dataclasses.is_dataclass(config_class(cls)) else []

    for claim in claims:
        where = f"{source} [[claim]] {claim.id}"
        for name, sel in claim.selections.items():
            w = f"{where} {name}"
            try:
                task_cls = registry.task(sel.task)
                for algo in sel.algo:
                    registry.algorithm(algo)
            except UsageError as exc:
                raise ClaimError(f"{w}: {exc}") from None
            variants = list(getattr(task_cls, "variants", {}) or {}) or ["default"]
            if sel.variant is not None and sel.variant not in variants:
                raise ClaimError(f"{w}: unknown variant {sel.variant!r} of task {sel.task!r}; "
                                 f"valid variants: {', '.join(variants)}")
            if sel.player is not None and sel.player not in FIXED_PLAYERS:
                raise ClaimError(f"{w}: unknown fixed player {sel.player!r}; valid: "
                                 f"{', '.join(FIXED_PLAYERS)}")
            if sel.player is not None and not task_cls.competitive:
                raise ClaimError(f"{w}: task {sel.task!r} is not competitive: no matches")
            sections = {"task": fields(task_cls), "run": [f.name for f in
                                                          dataclasses.fields(RunConfig)],
                        "backend": sorted({f for b in registry.backends.values()
                                           for f in fields(b)})}
            for algo in sel.algo:
                sections[algo] = fields(registry.algorithm(algo))
            for key in sel.where:
                section, option = key.split(".")
                if section not in sections:
                    raise ClaimError(f"{w}: where key {key!r}: unknown section {section!r}; "
                                     f"valid: {', '.join(sections)} (an algorithm's own "
                                     "section needs that algo in the selection)")
                if option not in sections[section]:
                    raise ClaimError(f"{w}: where key {key!r}: {section} has no option "
                                     f"{option!r}; valid: {', '.join(sections[section])}")
        if claim.check == "head_to_head" or claim.metric == RATING:
            task_cls = registry.task(next(iter(claim.selections.values())).task)
            if not task_cls.competitive:
                raise ClaimError(f"{where}: task {task_cls.name!r} is not competitive: it "
                                 "has no matches or ratings")
        if claim.metric is not None and claim.metric != RATING:
            valid = valid_metrics(registry.task(next(iter(claim.selections.values())).task))
            if claim.metric not in valid:
                raise ClaimError(f"{where}: unknown metric {claim.metric!r}; valid: "
                                 f"{', '.join(valid)}"
                                 + (f", {RATING} (compare only)"
                                    if claim.check == "compare" else ""))


def valid_metrics(task_cls) -> list[str]:
    """What a claim can read from an evaluation of ``task_cls``: every task's base
    metrics and the task's ranking metrics."""
    return list(dict.fromkeys([*BASE_METRICS, *(m.key for m in task_cls.ranking)]))


# --- checking -----------------------------------------------------------------------------

def _budget(run: dict) -> int:
    return int(run["config"].get("steps") or run.get("steps_done") or 0)


def _matches_where(run: dict, where: dict[str, tuple]) -> bool:
    sections = run["config"].get("sections", {})
    for key, accepted in where.items():
        section, option = key.split(".")
        if section == run["algo"] or section in FIXED_SECTIONS:
            values = sections.get(section, {})
        else:
            return False  # another algorithm's option: not this run's
        if option not in values or values[option] not in accepted:
            return False
    return True


def select_runs(store, sel: Selection) -> list[dict]:
    """The finished top-level runs of ``sel``: one per seed, at the selection's largest
    budget (see the module docstring)."""
    runs = [r for r in store.runs(task=sel.task, status="finished")
            if not r.get("parent_run")
            and (not sel.algo or r["algo"] in sel.algo)
            and (sel.variant is None or r["variant"] == sel.variant)
            and (sel.steps is None or _budget(r) == sel.steps)
            and _matches_where(r, sel.where)]
    if not runs:
        return []
    top = max(_budget(r) for r in runs)
    by_seed: dict[int, dict] = {}
    for r in runs:  # creation order: a later run of a seed replaces an earlier one
        if _budget(r) == top:
            by_seed[r["seed"]] = r
    return [by_seed[s] for s in sorted(by_seed)]


def _holds(value: float, op: str, bound) -> bool:
    if op == "within":
        return bound[0] <= value <= bound[1]
    return {"<": value < bound, "<=": value <= bound, ">": value > bound,
            ">=": value >= bound}[op]


def _budget_text(runs: list[dict]) -> str:
    budgets = sorted({_budget(r) for r in runs})
    return " / ".join(f"{b:,}" for b in budgets) if budgets else "-"


def _metric_of(store, sel: Selection, metric: str) -> dict:
    """Mean over the selection's runs of their latest standard evaluation's ``metric``."""
    runs = select_runs(store, sel)
    values, episodes, used = [], 0, []
    for r in runs:
        ev = store.latest_evaluation(r["run_id"])
        if ev is None:
            continue
        v = ev["summary"].get("mean", {}).get(metric)
        if v is None or not math.isfinite(v):
            continue
        values.append(float(v))
        episodes += int(ev["n_episodes"])
        used.append(r)
    return {"value": sum(values) / len(values) if values else None, "seeds": len(values),
            "episodes": episodes, "runs": [r["run_id"] for r in used],
            "budget": _budget_text(used), "selection": sel.describe()}


def _players(store, sel: Selection) -> tuple[list[str], list[dict]]:
    if sel.player:
        return [sel.player], []
    runs = select_runs(store, sel)
    return [r["run_id"] for r in runs], runs


def _rating_of(store, sel: Selection, ratings: dict) -> dict:
    players, runs = _players(store, sel)
    rated = [p for p in players if p in ratings]
    value = (sum(ratings[p]["rating"] for p in rated) / len(rated)) if rated else None

    def mean_of(key):
        vals = [ratings[p].get(key) for p in rated]
        vals = [v for v in vals if v is not None and math.isfinite(v)]
        return sum(vals) / len(vals) if vals and len(vals) == len(rated) else None

    return {"value": value, "ci": (mean_of("ci_low"), mean_of("ci_high")),
            "seeds": len(rated) if not sel.player else 0,
            "games": sum(ratings[p]["games"] for p in rated), "runs": rated,
            "budget": _budget_text([r for r in runs if r["run_id"] in rated]),
            "selection": sel.describe()}


INCONCLUSIVE = object()
RATING_BOOTSTRAP = 200
"""Resamples of the games for the ratings' 95 % intervals in rating comparisons."""


def _overlap(a: tuple, b: tuple) -> bool:
    """Whether two intervals overlap (unknown bounds: they do, nothing is shown)."""
    if None in a or None in b:
        return True
    return a[0] <= b[1] and b[0] <= a[1]


def check_claim(store, claim: Claim, *, _ratings: dict | None = None,
                reference: dict[str, str] | None = None) -> dict:
    """The verdict of one claim on ``store``: a dict with ``id``, ``text``, ``thesis``,
    ``check``, ``verdict``, ``value`` (the measured number), ``measured`` (in words),
    ``n`` (in words), ``budget``, and per selection what it used (``sides``).
    ``reference`` (run id -> entry name, of the reference runs in ``store``): a game a
    match recorded against ``ref:NAME`` counts as a game of that entry's run, in ratings
    and head to head alike."""
    alias = reference_aliases(reference)
    out = {"id": claim.id, "text": claim.text, "thesis": claim.thesis, "check": claim.check,
           "metric": claim.metric, "op": claim.op, "bound": claim.value, "note": claim.note}
    if claim.check == "metric":
        m = _metric_of(store, claim.selections["select"], claim.metric)
        value = m["value"]
        out.update(sides={"select": m}, value=value, budget=m["budget"],
                   n=f"{m['seeds']} seed{'s' * (m['seeds'] != 1)}, "
                          f"{m['episodes']} episode{'s' * (m['episodes'] != 1)}",
                   measured=f"{claim.metric} {fmt(value)}")
        holds = None if value is None else _holds(value, claim.op, claim.value)
    elif claim.check == "compare":
        if claim.metric == RATING:
            if _ratings is None:
                from leaderboard.report import rating_rows

                _ratings = {r["player"]: r for r in
                            rating_rows(store, claim.selections["a"].task,
                                        bootstrap=RATING_BOOTSTRAP, reference=reference)}
            a, b = (_rating_of(store, claim.selections[k], _ratings) for k in ("a", "b"))
            n = f"{a['games']} + {b['games']} games"
        else:
            a, b = (_metric_of(store, claim.selections[k], claim.metric) for k in ("a", "b"))
            n = (f"{a['seeds']} + {b['seeds']} seeds, "
                 f"{a['episodes']} + {b['episodes']} episodes")
        value = None if a["value"] is None or b["value"] is None else a["value"] - b["value"]
        out.update(sides={"a": a, "b": b}, value=value, n=n,
                   budget=f"{a['budget']} vs {b['budget']}",
                   measured=f"{claim.metric} {fmt(a['value'])} vs {fmt(b['value'])}")
        holds = None if value is None else _holds(a["value"], claim.op, b["value"])
        if holds is not None and claim.metric == RATING and _overlap(a["ci"], b["ci"]):
            holds = INCONCLUSIVE  # the two ratings' 95 % intervals overlap
            out["note"] = " ".join(x for x in (out["note"], "95 % rating intervals overlap.") if x)
    else:
        pa, ra = _players(store, claim.selections["a"])
        pb, rb = _players(store, claim.selections["b"])
        sa, sb = set(pa), set(pb)
        wins = draws = games = 0
        used_a, used_b = set(), set()
        for g in store.matches(claim.selections["a"].task):
            x, y = alias.get(g["player_a"], g["player_a"]), alias.get(g["player_b"],
                                                                       g["player_b"])
            if x in sa and y in sb:
                mine = "a"
            elif y in sa and x in sb:
                mine = "b"
            else:
                continue
            games += 1
            used_a.add(x if mine == "a" else y)
            used_b.add(y if mine == "a" else x)
            wins += g["winner"] == mine
            draws += g["winner"] == "draw"
        value = (wins + 0.5 * draws) / games if games else None
        sides = {"a": {"runs": sorted(used_a), "selection": claim.selections["a"].describe(),
                       "budget": _budget_text([r for r in ra if r["run_id"] in used_a])},
                 "b": {"runs": sorted(used_b), "selection": claim.selections["b"].describe(),
                       "budget": _budget_text([r for r in rb if r["run_id"] in used_b])}}
        out.update(sides=sides, value=value, n=f"{games} games",
                   budget=f"{sides['a']['budget']} vs {sides['b']['budget']}",
                   measured=(f"A won {wins}, drew {draws}, lost {games - wins - draws} "
                             f"({fmt(100 * value)} % share)" if games else "no game"))
        holds = None if value is None else _holds(value, claim.op, claim.value)
        if holds is not None and claim.op != "within":
            from leaderboard.ratings import wilson_interval

            lo, hi = wilson_interval(wins + 0.5 * draws, games)
            out["interval"] = (lo, hi)
            if lo <= claim.value <= hi:
                holds = INCONCLUSIVE  # the win share's 95 % interval holds the bound
    if holds is None:
        out["verdict"] = "not measured"
    elif holds is INCONCLUSIVE:
        out["verdict"] = "inconclusive"
    else:
        out["verdict"] = "reproduced" if holds else "not reproduced"
    out["expect"] = expectation(claim)
    return out


def expectation(claim: Claim) -> str:
    """The check in words, e.g. ``length <= 1,000`` or ``A's length < B's``."""
    bound = (f"[{fmt(claim.value[0])}, {fmt(claim.value[1])}]" if claim.op == "within"
             else None if claim.value is None else fmt(claim.value))
    if claim.check == "metric":
        return f"{claim.metric} {claim.op} {bound}"
    if claim.check == "compare":
        return f"A's {claim.metric} {claim.op} B's"
    return f"A's win share {claim.op} {bound}"


def check_claims(store, claims: list[Claim], *,
                 reference: dict[str, str] | None = None) -> list[dict]:
    """:func:`check_claim` for each claim (ratings computed once per task); ``reference``
    as there."""
    from leaderboard.report import rating_rows

    ratings: dict[str, dict] = {}
    out = []
    for claim in claims:
        extra = {}
        if claim.metric == RATING:
            task = claim.selections["a"].task
            if task not in ratings:
                ratings[task] = {r["player"]: r for r in rating_rows(store, task, bootstrap=0,
                                                                      reference=reference)}
            extra["_ratings"] = ratings[task]
        out.append(check_claim(store, claim, reference=reference, **extra))
    return out


# --- printing -----------------------------------------------------------------------------

def summary_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """One row per claim: the thesis's number next to the measured one and the verdict."""
    header = ["claim", "thesis says", "thesis", "check", "measured", "n", "budget (steps)",
              "verdict"]
    rows = [[r["id"], r["text"], r["thesis"], r["expect"], r["measured"], r["n"], r["budget"],
             r["verdict"]] for r in results]
    return header, rows


def runs_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """One row per selection the claims use: its runs, seeds, budget and the numbers the
    claims read, with the thesis's numbers of the claims that use it."""
    header = ["selection", "runs", "budget (steps)", "measured", "thesis (claim)"]
    rows: dict[str, list] = {}
    for r in results:
        for name, side in r["sides"].items():
            row = rows.setdefault(side["selection"], [side["selection"], set(), set(), {}, []])
            row[1].update(side["runs"])
            if side["budget"] != "-":
                row[2].add(side["budget"])
            if r["metric"] and side.get("value") is not None:
                row[3][r["metric"]] = fmt(side["value"])
            row[4].append(f"{r['thesis']} ({r['id']})")
    out = []
    for sel, runs, budgets, measured, thesis in rows.values():
        out.append([sel, f"{len(runs)}: " + ", ".join(sorted(runs)) if runs else "none",
                    " / ".join(sorted(budgets)) or "-",
                    ", ".join(f"{k} {v}" for k, v in measured.items()) or "-",
                    "; ".join(dict.fromkeys(thesis))])
    return header, out


def section(name: str, description: str, results: list[dict]) -> dict:
    """One suite's claims as data for a report (:func:`leaderboard.page.claims_blocks`)
    and for :func:`markdown`: ``suite``, ``description``, ``claims`` (the results of
    :func:`check_claims`), ``counts`` (verdict -> how many, every verdict in
    :data:`VERDICTS`' order), ``summary`` and ``runs`` (header and rows of
    :func:`summary_table` and :func:`runs_table`)."""
    summary, runs = summary_table(results), runs_table(results)
    return {"suite": name, "description": description, "claims": results,
            "counts": {v: sum(r["verdict"] == v for r in results) for v in VERDICTS},
            "summary": {"header": summary[0], "rows": summary[1]},
            "runs": {"header": runs[0], "rows": runs[1]}}


def _md(text) -> str:
    """A table cell's text for Markdown that stays readable as plain text: ``|``, ``\\``,
    backticks and ``*`` escaped, ``<`` escaped only where it could open an HTML tag."""
    text = re.sub(r"([|\\`*])", r"\\\1", str(text)).replace("\n", " ")
    return re.sub(r"<(?=[A-Za-z/!?])", "&lt;", text)


def markdown(sections: list[dict]) -> str:
    """The claims tables of each suite (:func:`section`) as Markdown (what ``harness report
    --claims ... --format md`` prints)."""
    out = []
    for sec in sections:
        out += [f"### Thesis claims: {sec['suite']}", ""]
        if sec["description"]:
            out += [_md(sec["description"]), ""]
        out += [", ".join(f"{n} {v}" for v, n in sec["counts"].items()), ""]
        for header, rows in ((sec[t]["header"], sec[t]["rows"]) for t in ("summary", "runs")):
            out.append("| " + " | ".join(_md(h) for h in header) + " |")
            out.append("|" + "|".join("---" for _ in header) + "|")
            out += ["| " + " | ".join(_md(c) for c in row) + " |" for row in rows]
            out.append("")
    return "\n".join(out)
